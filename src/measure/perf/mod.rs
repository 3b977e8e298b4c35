//! `strahl perf`: the performance regression suite.
//!
//! A suite file (TOML, `perf/suite.toml`; `perf/quick.toml` for CI) lists
//! **cases** — a mesh, one of the four standard ray sets, an accelerator, a
//! triangle test, a query mode and a thread count — and a **growth** ladder of
//! meshes of rising size. `strahl perf` times them, prints tables, writes the
//! results as JSON lines (`results/latest.jsonl`, and `results/NAME.jsonl`
//! with `--save NAME`), regenerates `REPORT.md` and the growth plot
//! `growth.png`, and with `--against NAME` compares with a saved run, exiting
//! with status 1 when a case regressed.
//!
//! # Method: ratios against a reference timed in the same run
//!
//! Absolute Mrays/s on a shared machine move by tens of percent with the
//! neighbours' load, so no verdict is taken on them. Every case is timed
//! together with a **reference** on the same rays, in the same process:
//!
//! - with the `embree` feature, Embree in all four of its modes (single,
//!   packet8, packet16, stream); the reference is the mode with the best
//!   median on that set;
//! - without it, strahl's own binary BVH (`bvh2`) with the case's triangle
//!   test, in `single` mode.
//!
//! After one untimed warm-up each, the case and the reference contenders run
//! **interleaved**, one pass each per round, for `passes` rounds
//! ([`crate::measure::bench::run_interleaved_refs`]), so that a slow stretch of the machine
//! slows all of them alike. Each round `i` gives a ratio
//! `r_i = (case Mrays/s) / (reference Mrays/s) = t_ref,i / t_case,i`; a case's
//! figure is the median, minimum and maximum of the `r_i` (and of its Mrays/s,
//! reported but never judged). A ratio above 1 means faster than the
//! reference.
//!
//! # The verdict rule
//!
//! A case's *spread* is twice the interquartile range over the median of its
//! per-round ratios (with fewer than 4 rounds, `(max - min) / median`): one
//! slow round on a shared machine does not widen the band, as the range did
//! (measured: a kernel made 2x slower went unreported under a ±73% range
//! band, and is reported under the quartile band). When a
//! run is compared with a baseline, the **noise band** of a case is
//!
//! ```text
//! band = max(spread(baseline), spread(current), min_band)     (min_band = 2% unless set)
//! change = median(current) / median(baseline) - 1
//! ```
//!
//! and the verdict is *regression* when `change < -band`, *faster* when
//! `change > band`, and *same* otherwise ([`judge`]). Where the reference
//! is strahl's own bvh2 kernel (either run made without Embree), that
//! reference is code under test, so the figures judged are the case's
//! absolute Mrays/s instead of its ratio, only between runs of one CPU model
//! and core count (else *not comparable*), with the reference's own change
//! shown beside each verdict ([`verdict`]). A case whose mesh, set,
//! accelerator, triangle test, mode, threads, ray count or reference engine
//! differ from the baseline's is *changed* and not judged; cases only in one
//! of the two runs are *new* or *missing*. Only regressions fail the command.
//!
//! # A/B runs
//!
//! `--baseline-bin OLD` / `--baseline-rev REV` ([`ab`]): each case runs in
//! two worker processes, one per build (`strahl perf-worker`, the protocol
//! of [`worker`]), kept warm for the case; the parent interleaves their
//! passes and judges the per-pass ratio new/old of absolute Mrays/s
//! ([`judge_ab`]), so no shared code is the yardstick and machine drift hits
//! both sides of a pair. [`baseline`] builds a revision in a scratch
//! worktree. A binary without the worker (built before it) is refused with
//! that reason.
//!
//! # History
//!
//! `--history DIR` ([`history`]): the saved runs of a folder in commit order,
//! as a plot of Mrays/s per case and a table of each run's verdicts against
//! the one before.
//!
//! # Growth
//!
//! The growth ladder builds each mesh `build_passes` times with strahl's bvh4
//! and bvh2 (and Embree, where built) and keeps the median build time and the
//! structure's bytes per triangle; then it traces the sets with every strahl
//! mode of both structures and every Embree mode, interleaved as above, and
//! keeps each structure's best mode per set. Per family of meshes (one
//! procedural generator, or the real meshes together) it fits, by least
//! squares, `ln(build ms) = a + k ln N` (the growth exponent `k`; 1 is linear)
//! and `Mrays/s = b + s ln N` per set (the slope `s`, Mrays/s lost or gained
//! per factor e of triangles). Growth figures are reported, never judged.
//!
//! # Modules
//!
//! [`suite`] reads the suite file, [`run`](mod@run) runs its cases, [`growth`] the
//! ladder and its fits and plot, [`results`] holds the JSON lines,
//! [`verdict`] judges a run against a baseline, [`report`] prints the tables
//! and writes `REPORT.md`; [`worker`], [`ab`] and [`baseline`] make A/B runs,
//! [`history`] draws the saved runs of a folder.
//!
//! # Files
//!
//! The JSON lines format, the suite format and the mesh names
//! (`builtin:NAME`, `builtin:icosphere:S`, `builtin:terrain:N`,
//! `builtin:soup:N`, or an OBJ path relative to the current directory; a
//! missing file is skipped with the reason printed) are described in
//! `perf/README.md`.

pub mod ab;
pub mod baseline;
pub mod growth;
pub mod history;
pub mod report;
pub mod results;
pub mod run;
pub mod suite;
pub mod verdict;
pub mod worker;

pub use ab::{AbCase, AbRun, Clock, ab_header, ab_markdown, ab_table, judge_ab, run_ab, save_ab};
pub use baseline::{build_rev, resolve_rev};
pub use growth::{fits, plot_growth, slope};
pub use history::{history_table, load_history, plot_history, write_history};
pub use report::{
    Against, ReportFiles, cases_table, fits_table, growth_build_table, growth_trace_table,
    skipped_table, text_report, verdict_table, write_report,
};
pub use results::{
    Figure, Fit, Machine, Measure, Output, Record, Reference, Results, SetSlope, Skipped,
    load_results, save_results,
};
pub use run::{RunOptions, reference_description, run_suite};
pub use suite::{Case, Growth, Settings, Suite};
pub use verdict::{
    Judged, Status, Verdict, compare, judge, judged_on, machine_note, noise_band, reference_note,
};

use crate::{Error, Result};
use results::check_name;
use std::path::{Path, PathBuf};

/// The suite `strahl perf` runs with no `--suite`.
pub const DEFAULT_SUITE: &str = "perf/suite.toml";
/// The suite `strahl perf --quick` runs.
pub const QUICK_SUITE: &str = "perf/quick.toml";
/// Where results, the report and the plot go with no `--out`.
pub const DEFAULT_OUT: &str = "perf";
/// The results file every run writes (under `results/`).
pub const LATEST: &str = "latest";
/// The smallest noise band, as a fraction, when the suite sets none.
pub const DEFAULT_MIN_BAND: f64 = 0.02;
/// Rows of the history table with no `--last`.
pub const DEFAULT_LAST: usize = 10;

/// The old build of an A/B run.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Baseline {
    /// A strahl binary.
    Bin(PathBuf),
    /// A git revision, built into a scratch worktree ([`build_rev`]).
    Rev(String),
}

/// What `strahl perf` runs, saves and compares (the command line builds it).
#[derive(Clone, Debug)]
pub struct PerfOptions {
    /// The suite file.
    pub suite: PathBuf,
    /// Also save the results as `OUT/results/NAME.jsonl`.
    pub save: Option<String>,
    /// Compare with this saved run (a name or a `.jsonl` path); a regression
    /// makes the exit status 1.
    pub against: Option<String>,
    /// Take the results of this saved run instead of running the suite.
    pub from: Option<String>,
    /// The folder for `results/`, `REPORT.md` and `growth.png`.
    pub out: PathBuf,
    /// Run the growth ladder.
    pub growth: bool,
    /// An A/B run against this build instead of a timed suite with references.
    pub baseline: Option<Baseline>,
    /// The new side of an A/B run (`None`: this process's executable).
    pub new_bin: Option<PathBuf>,
    /// The clock an A/B run judges by.
    pub clock: Clock,
    /// Draw the history of the saved runs in this folder instead of running.
    pub history: Option<PathBuf>,
    /// Rows (latest runs) of the history table.
    pub last: usize,
}

impl PerfOptions {
    /// The options of a plain `strahl perf --out OUT`.
    pub fn new(out: impl Into<PathBuf>) -> Self {
        PerfOptions {
            suite: DEFAULT_SUITE.into(),
            save: None,
            against: None,
            from: None,
            out: out.into(),
            growth: true,
            baseline: None,
            new_bin: None,
            clock: Clock::Cpu,
            history: None,
            last: DEFAULT_LAST,
        }
    }
}

/// `strahl perf --history DIR`: the plot and table of the saved runs.
fn run_history(dir: &Path, a: &PerfOptions) -> Result<i32> {
    let f = write_history(dir, &a.out, a.last)?;
    println!(
        "history: {}, plot: {}{}",
        f.table.display(),
        f.plot.display(),
        if f.labelled {
            ""
        } else {
            " (no font found: unlabelled)"
        }
    );
    Ok(0)
}

/// `strahl perf --baseline-bin OLD` / `--baseline-rev REV`: the A/B run;
/// exit status 1 on a regression.
fn run_ab_cmd(b: &Baseline, a: &PerfOptions) -> Result<i32> {
    let suite = Suite::load(&a.suite)?;
    let old = match b {
        Baseline::Bin(p) => p.clone(),
        Baseline::Rev(r) => build_rev(Path::new("."), r, true)?,
    };
    let new = match &a.new_bin {
        Some(p) => p.clone(),
        None => std::env::current_exe()
            .map_err(|e| Error::invalid(format!("cannot find this strahl binary: {e}")))?,
    };
    let r = run_ab(&suite, &old, &new, a.clock, true)?;
    println!("{}", ab_header(&r));
    println!("{}", ab_table(&r).markdown());
    let bad = r.regressions();
    let status = if bad.is_empty() {
        println!(
            "no regression beyond the noise band ({} cases)",
            r.cases.len()
        );
        0
    } else {
        println!("REGRESSION in {} case(s): {}", bad.len(), bad.join(", "));
        1
    };
    std::fs::create_dir_all(&a.out).map_err(|e| Error::io(&a.out, e))?;
    let jl = a.out.join("ab.jsonl");
    save_ab(&jl, &r)?;
    let md = a.out.join("AB.md");
    let text = ab_markdown(&r);
    crate::io::atomic::write_file_atomic(&md, |w| w.write_all(text.as_bytes()))?;
    println!(
        "results: {}
report: {}",
        jl.display(),
        md.display()
    );
    Ok(status)
}

/// Run `strahl perf`; the exit status (1 when a case regressed).
pub fn run(a: PerfOptions) -> Result<i32> {
    if let Some(dir) = &a.history {
        return run_history(dir, &a);
    }
    if let Some(b) = &a.baseline {
        return run_ab_cmd(b, &a);
    }
    let out = Output::new(&a.out);
    if let Some(n) = &a.save {
        check_name(n)?;
    }
    // Read the baseline first: `--save X --against X` compares with the old X.
    let baseline = match &a.against {
        Some(n) => Some((n.clone(), load_results(&out.resolve(n)?)?)),
        None => None,
    };
    let ran = a.from.is_none();
    let results = match &a.from {
        Some(n) => load_results(&out.resolve(n)?)?,
        None => {
            let suite = Suite::load(&a.suite)?;
            let opts = RunOptions {
                growth: a.growth,
                progress: true,
            };
            run_suite(&suite, &opts)?
        }
    };
    let m = &results.machine;
    println!(
        "strahl perf: {} on {} ({}, {} cores), commit {}, {} threads, {} passes, res {}, reference: {}",
        m.suite, m.cpu, m.isa, m.cores, m.commit, m.threads, m.passes, m.res, m.reference
    );
    print!("{}", text_report(&results));
    if ran {
        let p = out.result(LATEST);
        save_results(&p, &results)?;
        println!("results: {}", p.display());
    }
    if let Some(n) = &a.save {
        let p = out.result(n);
        save_results(&p, &results)?;
        println!("saved: {}", p.display());
    }
    let verdicts = baseline.as_ref().map(|(n, b)| {
        let note: Vec<String> = [machine_note(b, &results), reference_note(b, &results)]
            .into_iter()
            .flatten()
            .collect();
        (
            n.as_str(),
            compare(&results, b),
            (!note.is_empty()).then(|| note.join("\n\n")),
        )
    });
    let mut status = 0;
    if let Some((name, vs, note)) = &verdicts {
        println!("\nagainst {name}:");
        if let Some(note) = note {
            println!("{note}");
        }
        println!("{}", verdict_table(vs).markdown());
        let bad: Vec<&str> = vs
            .iter()
            .filter(|v| v.status == Status::Regression)
            .map(|v| v.case.as_str())
            .collect();
        if bad.is_empty() {
            println!(
                "no regression beyond the noise band ({} cases compared)",
                vs.len()
            );
        } else {
            println!("REGRESSION in {} case(s): {}", bad.len(), bad.join(", "));
            status = 1;
        }
    }
    let against = verdicts.as_ref().map(|(n, v, note)| Against {
        name: n,
        verdicts: v,
        note: note.as_deref(),
    });
    let files = write_report(&out, &results, against.as_ref())?;
    println!("report: {}", files.report.display());
    if let Some(p) = &files.plot {
        println!(
            "plot: {}{}",
            p.display(),
            if files.labelled {
                ""
            } else {
                " (no font found: unlabelled)"
            }
        );
    }
    Ok(status)
}
