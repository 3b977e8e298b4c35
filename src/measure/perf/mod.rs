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
//! ([`bench::run_interleaved_refs`]), so that a slow stretch of the machine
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
//! `change > band`, and *same* otherwise ([`judge`]). A case whose mesh, set,
//! accelerator, triangle test, mode, threads, ray count or reference engine
//! differ from the baseline's is *changed* and not judged; cases only in one
//! of the two runs are *new* or *missing*. Only regressions fail the command.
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
//! # Files
//!
//! The JSON lines format, the suite format and the mesh names
//! (`builtin:NAME`, `builtin:icosphere:S`, `builtin:terrain:N`,
//! `builtin:soup:N`, or an OBJ path relative to the current directory; a
//! missing file is skipped with the reason printed) are described in
//! `perf/README.md`.

use crate::accel::BuildOptions;
use crate::accel::registry::{AccelKind, Engine, TriKind};
use crate::io::rays::{RaySet, write_file_atomic};
use crate::io::raysets::{SET_NAMES, StandardSets, View};
use crate::measure::bench::{self, Contender, MeshSpec, STRAHL_MODES};
use crate::measure::{Stats, Table, cpu_model, isa, time};
use crate::trace::driver::{default_threads, with_threads};
use crate::{Error, Result};
use serde::{Deserialize, Serialize};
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

// ---------------------------------------------------------------------------
// Command line
// ---------------------------------------------------------------------------

/// `strahl perf`: run the regression suite, save or compare its results.
#[derive(clap::Args, Debug, Clone)]
pub struct PerfArgs {
    /// Suite file: settings, cases and the growth ladder (TOML, see perf/README.md).
    #[arg(long, default_value = DEFAULT_SUITE)]
    pub suite: PathBuf,
    /// Run the quick suite (perf/quick.toml): small meshes and few passes, as CI does.
    #[arg(long, conflicts_with = "suite")]
    pub quick: bool,
    /// Also save the results as OUT/results/NAME.jsonl, a baseline for --against.
    #[arg(long, value_name = "NAME")]
    pub save: Option<String>,
    /// Compare with the saved run OUT/results/NAME.jsonl (or a path to a .jsonl file);
    /// the exit status is 1 when a case regressed beyond its noise band.
    #[arg(long, value_name = "NAME")]
    pub against: Option<String>,
    /// Do not run the suite: take the results of the saved run NAME (or a .jsonl path),
    /// e.g. to compare two saved runs or to regenerate the report.
    #[arg(long, value_name = "NAME")]
    pub from: Option<String>,
    /// Folder for results/, REPORT.md and growth.png.
    #[arg(long, default_value = DEFAULT_OUT)]
    pub out: PathBuf,
    /// Skip the growth ladder (run the cases only).
    #[arg(long)]
    pub no_growth: bool,
}

impl PerfArgs {
    /// The arguments of a plain `strahl perf --out OUT`.
    pub fn new(out: impl Into<PathBuf>) -> Self {
        PerfArgs {
            suite: DEFAULT_SUITE.into(),
            quick: false,
            save: None,
            against: None,
            from: None,
            out: out.into(),
            no_growth: false,
        }
    }

    /// The suite file these arguments name.
    pub fn suite_path(&self) -> PathBuf {
        if self.quick {
            QUICK_SUITE.into()
        } else {
            self.suite.clone()
        }
    }
}

/// Run `strahl perf`; the exit status (1 when a case regressed).
pub fn run(a: PerfArgs) -> Result<i32> {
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
            let suite = Suite::load(&a.suite_path())?;
            let opts = RunOptions {
                growth: !a.no_growth,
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
    let verdicts = baseline
        .as_ref()
        .map(|(n, b)| (n.as_str(), compare(&results, b), machine_note(b, &results)));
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

// ---------------------------------------------------------------------------
// The suite file
// ---------------------------------------------------------------------------

/// A suite: settings, cases and an optional growth ladder.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Suite {
    /// The file it was read from (for messages).
    #[serde(skip)]
    pub path: PathBuf,
    #[serde(default)]
    pub settings: Settings,
    #[serde(default, rename = "case")]
    pub cases: Vec<Case>,
    #[serde(default)]
    pub growth: Option<Growth>,
}

/// `[settings]`: what every case shares unless it says otherwise.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Settings {
    /// Timed, interleaved passes per case (after one warm-up).
    #[serde(default = "default_passes")]
    pub passes: usize,
    /// Resolution of the primary set (`res` x `res` rays; the random set has as many).
    #[serde(default = "default_res")]
    pub res: usize,
    /// Worker threads (0: one per core).
    #[serde(default = "default_threads_setting")]
    pub threads: usize,
    /// The smallest noise band, a fraction (0.02 = 2%).
    #[serde(default = "default_min_band")]
    pub min_band: f64,
    /// Builds per mesh in the growth ladder (the median is kept).
    #[serde(default = "default_build_passes")]
    pub build_passes: usize,
}

fn default_passes() -> usize {
    7
}
fn default_res() -> usize {
    512
}
fn default_threads_setting() -> usize {
    2
}
fn default_min_band() -> f64 {
    DEFAULT_MIN_BAND
}
fn default_build_passes() -> usize {
    3
}
fn default_accel() -> String {
    "bvh4".into()
}
fn default_triangle() -> String {
    "watertight".into()
}
fn default_mode() -> String {
    "single".into()
}
fn default_sets() -> Vec<String> {
    SET_NAMES.iter().map(|s| s.to_string()).collect()
}

impl Default for Settings {
    fn default() -> Self {
        Settings {
            passes: default_passes(),
            res: default_res(),
            threads: default_threads_setting(),
            min_band: default_min_band(),
            build_passes: default_build_passes(),
        }
    }
}

/// `[[case]]`: one timed configuration.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Case {
    /// A unique name: the key by which runs are compared.
    pub name: String,
    /// `builtin:NAME`, `builtin:FAMILY:SIZE` or an OBJ path.
    pub mesh: String,
    /// One of the standard sets: primary, shadow, diffuse, random.
    pub set: String,
    /// bvh4, bvh2 or brute.
    #[serde(default = "default_accel")]
    pub accel: String,
    /// fast or watertight.
    #[serde(default = "default_triangle")]
    pub triangle: String,
    /// One of strahl's query modes ([`STRAHL_MODES`]).
    #[serde(default = "default_mode")]
    pub mode: String,
    /// Worker threads; the settings' when absent (0: one per core).
    #[serde(default)]
    pub threads: Option<usize>,
}

/// `[growth]`: a ladder of meshes of rising size.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Growth {
    /// Mesh names, as in a case; missing files are skipped.
    pub meshes: Vec<String>,
    /// The sets traced (all four when absent).
    #[serde(default = "default_sets")]
    pub sets: Vec<String>,
    /// strahl's triangle test.
    #[serde(default = "default_triangle")]
    pub triangle: String,
    /// Overrides of the settings for the ladder.
    #[serde(default)]
    pub threads: Option<usize>,
    #[serde(default)]
    pub passes: Option<usize>,
    #[serde(default)]
    pub res: Option<usize>,
}

fn parse_accel(s: &str) -> Option<AccelKind> {
    AccelKind::parse(s)
}

fn parse_tri(s: &str) -> Option<TriKind> {
    TriKind::parse(s)
}

fn resolve_threads(t: usize) -> usize {
    if t == 0 { default_threads() } else { t }
}

impl Suite {
    /// Read and check a suite file.
    pub fn load(path: &Path) -> Result<Suite> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        Suite::parse(&text, path)
    }

    /// Parse and check a suite; `path` names it in errors.
    pub fn parse(text: &str, path: &Path) -> Result<Suite> {
        let mut s: Suite = toml::from_str(text)
            .map_err(|e| Error::format(path, e.to_string().trim_end().to_string()))?;
        s.path = path.to_path_buf();
        s.check()?;
        Ok(s)
    }

    fn err(&self, msg: impl Into<String>) -> Error {
        Error::format(&self.path, msg)
    }

    fn check(&self) -> Result<()> {
        let st = &self.settings;
        if !(1..=1000).contains(&st.passes) {
            return Err(self.err(format!(
                "settings.passes = {} is not in 1..=1000",
                st.passes
            )));
        }
        if !(1..=16384).contains(&st.res) {
            return Err(self.err(format!("settings.res = {} is not in 1..=16384", st.res)));
        }
        if st.threads > 4096 {
            return Err(self.err(format!(
                "settings.threads = {} is more than 4096",
                st.threads
            )));
        }
        if !(0.0..1.0).contains(&st.min_band) {
            return Err(self.err(format!(
                "settings.min_band = {} is not in 0..1 (a fraction)",
                st.min_band
            )));
        }
        if !(1..=100).contains(&st.build_passes) {
            return Err(self.err(format!(
                "settings.build_passes = {} is not in 1..=100",
                st.build_passes
            )));
        }
        if self.cases.is_empty() && self.growth.is_none() {
            return Err(self.err("the suite has no [[case]] and no [growth]"));
        }
        for (i, c) in self.cases.iter().enumerate() {
            let what = format!("case '{}'", c.name);
            if c.name.trim().is_empty() {
                return Err(self.err(format!("case {} has an empty name", i + 1)));
            }
            if self.cases[..i].iter().any(|d| d.name == c.name) {
                return Err(self.err(format!(
                    "{what} is named twice (names are the keys of comparisons)"
                )));
            }
            MeshSource::parse(&c.mesh).map_err(|m| self.err(format!("{what}: {m}")))?;
            if !SET_NAMES.contains(&c.set.as_str()) {
                return Err(self.err(format!(
                    "{what}: unknown set '{}' (known: {})",
                    c.set,
                    SET_NAMES.join(", ")
                )));
            }
            if parse_accel(&c.accel).is_none() {
                return Err(self.err(format!(
                    "{what}: unknown accel '{}' (bvh4, bvh2, brute)",
                    c.accel
                )));
            }
            if parse_tri(&c.triangle).is_none() {
                return Err(self.err(format!(
                    "{what}: unknown triangle '{}' (fast, watertight)",
                    c.triangle
                )));
            }
            if !STRAHL_MODES.contains(&c.mode.as_str()) {
                return Err(self.err(format!(
                    "{what}: unknown mode '{}' (known: {})",
                    c.mode,
                    STRAHL_MODES.join(", ")
                )));
            }
            if c.threads.is_some_and(|t| t > 4096) {
                return Err(self.err(format!("{what}: threads is more than 4096")));
            }
        }
        if let Some(g) = &self.growth {
            if g.meshes.is_empty() {
                return Err(self.err("growth.meshes is empty"));
            }
            for m in &g.meshes {
                MeshSource::parse(m).map_err(|e| self.err(format!("growth.meshes: {e}")))?;
            }
            if g.sets.is_empty() {
                return Err(self.err("growth.sets is empty"));
            }
            for s in &g.sets {
                if !SET_NAMES.contains(&s.as_str()) {
                    return Err(self.err(format!(
                        "growth.sets: unknown set '{s}' (known: {})",
                        SET_NAMES.join(", ")
                    )));
                }
            }
            if parse_tri(&g.triangle).is_none() {
                return Err(self.err(format!(
                    "growth.triangle: unknown '{}' (fast, watertight)",
                    g.triangle
                )));
            }
            if g.passes.is_some_and(|p| !(1..=1000).contains(&p)) {
                return Err(self.err("growth.passes is not in 1..=1000"));
            }
            if g.res.is_some_and(|r| !(1..=16384).contains(&r)) {
                return Err(self.err("growth.res is not in 1..=16384"));
            }
            if g.threads.is_some_and(|t| t > 4096) {
                return Err(self.err("growth.threads is more than 4096"));
            }
        }
        Ok(())
    }
}

// ---------------------------------------------------------------------------
// Meshes
// ---------------------------------------------------------------------------

/// Where a mesh comes from.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum MeshSource {
    /// `builtin:NAME`: a built-in mesh of `strahl bench`.
    Builtin(String),
    /// `builtin:FAMILY:SIZE`: a procedural mesh of a chosen size:
    /// `icosphere:S` (S subdivisions, 20·4^S triangles), `terrain:N`
    /// (N x N vertices, 2(N-1)² triangles), `soup:N` (N triangles).
    Sized { family: String, size: usize },
    /// An OBJ file, relative to the current directory.
    File(PathBuf),
}

/// The procedural families of `builtin:FAMILY:SIZE`.
pub const SIZED_FAMILIES: &[&str] = &["icosphere", "terrain", "soup"];

impl MeshSource {
    /// Parse a mesh name; the message says what is wrong.
    pub fn parse(spec: &str) -> std::result::Result<MeshSource, String> {
        let Some(rest) = spec.strip_prefix("builtin:") else {
            if spec.trim().is_empty() {
                return Err("empty mesh name".into());
            }
            return Ok(MeshSource::File(spec.into()));
        };
        let Some((family, size)) = rest.split_once(':') else {
            if !crate::geometry::procedural::NAMES.contains(&rest) {
                return Err(format!(
                    "unknown built-in mesh '{rest}' (known: {})",
                    crate::geometry::procedural::NAMES.join(", ")
                ));
            }
            return Ok(MeshSource::Builtin(rest.into()));
        };
        let size: usize = size
            .parse()
            .map_err(|_| format!("'{spec}': size '{size}' is not a whole number"))?;
        use crate::geometry::procedural as p;
        let (lo, hi) = match family {
            "icosphere" => (0, p::MAX_ICOSPHERE_SUBDIVISIONS as usize),
            "terrain" => (2, p::MAX_TERRAIN),
            "soup" => (1, p::MAX_SOUP),
            _ => {
                return Err(format!(
                    "'{spec}': sized built-in meshes are {} (e.g. builtin:icosphere:5)",
                    SIZED_FAMILIES.join(", ")
                ));
            }
        };
        if !(lo..=hi).contains(&size) {
            return Err(format!("'{spec}': size {size} is not in {lo}..={hi}"));
        }
        Ok(MeshSource::Sized {
            family: family.into(),
            size,
        })
    }

    /// The family a growth line belongs to: the generator's name, or `real`
    /// for OBJ files.
    pub fn family(&self) -> String {
        match self {
            MeshSource::Builtin(n) => n.clone(),
            MeshSource::Sized { family, .. } => family.clone(),
            MeshSource::File(_) => "real".into(),
        }
    }
}

/// A mesh, or why it was skipped.
pub enum Loaded {
    Mesh(Box<MeshSpec>),
    Missing(String),
}

/// Load a mesh by name; a missing OBJ file is [`Loaded::Missing`], not an error.
pub fn load_mesh(spec: &str) -> Result<Loaded> {
    let src = MeshSource::parse(spec).map_err(Error::invalid)?;
    match src {
        MeshSource::Builtin(_) => Ok(Loaded::Mesh(Box::new(bench::load_mesh(spec)?))),
        MeshSource::Sized { family, size } => {
            use crate::geometry::procedural as p;
            let (mesh, secs) = time(|| match family.as_str() {
                "icosphere" => p::icosphere(size as u32, 1.0),
                "terrain" => p::terrain(size, 1),
                _ => p::triangle_soup(size, 1),
            });
            Ok(Loaded::Mesh(Box::new(MeshSpec {
                name: format!("{family}:{size}"),
                mesh,
                view: View::default(),
                load_secs: secs,
            })))
        }
        MeshSource::File(path) => {
            if !path.exists() {
                return Ok(Loaded::Missing(format!("{} is not there", path.display())));
            }
            Ok(Loaded::Mesh(Box::new(bench::load_mesh(spec)?)))
        }
    }
}

// ---------------------------------------------------------------------------
// Results: the JSON lines
// ---------------------------------------------------------------------------

/// Median, minimum and maximum of a figure.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Figure {
    pub median: f64,
    pub min: f64,
    pub max: f64,
    /// The interquartile range `(q3 - q1) / median` of the series, where it
    /// had at least 4 values: the noise band's robust measure (one slow pass
    /// on a shared machine does not widen it).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub iqr: Option<f64>,
}

impl Figure {
    /// The figure of a non-empty series.
    pub fn of(xs: &[f64]) -> Figure {
        let s = Stats::of(xs);
        let iqr = (xs.len() >= 4 && s.median > 0.0).then(|| {
            let mut v = xs.to_vec();
            v.sort_by(f64::total_cmp);
            let q = |p: f64| {
                let x = p * (v.len() - 1) as f64;
                let (i, f) = (x.floor() as usize, x.fract());
                v[i] + (v[(i + 1).min(v.len() - 1)] - v[i]) * f
            };
            (q(0.75) - q(0.25)) / s.median
        });
        Figure {
            median: s.median,
            min: s.min,
            max: s.max,
            iqr,
        }
    }

    /// The relative spread: twice the interquartile range over the median
    /// where there were at least 4 passes, else `(max - min) / median`
    /// (infinite for a median of 0).
    pub fn spread(&self) -> f64 {
        if self.median.is_nan() || self.median <= 0.0 {
            return f64::INFINITY;
        }
        match self.iqr {
            Some(iqr) => 2.0 * iqr,
            None => (self.max - self.min) / self.median,
        }
    }
}

/// What a case was timed against.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Reference {
    pub engine: String,
    pub accel: String,
    pub mode: String,
    pub mrays_per_s: Figure,
}

/// One timed trace: a case, or one structure on one mesh and set of the
/// growth ladder.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Measure {
    /// The case's name (growth: the mesh's).
    pub case: String,
    pub mesh: String,
    /// Growth only: the ladder the mesh belongs to.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub family: Option<String>,
    pub triangles: usize,
    pub set: String,
    pub engine: String,
    pub accel: String,
    pub triangle: String,
    pub mode: String,
    pub threads: usize,
    pub rays: usize,
    pub passes: usize,
    pub mrays_per_s: Figure,
    pub reference: Reference,
    /// This trace's Mrays/s over the reference's, per interleaved pass.
    pub ratio: Figure,
    /// The per-pass ratios behind `ratio`.
    pub pass_ratios: Vec<f64>,
    /// Growth only: the structure's median build time.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub build_ms: Option<f64>,
    /// Growth only: the structure's bytes per triangle (mesh buffers excluded).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub bytes_per_tri: Option<f64>,
}

/// The machine and the run (the first line of a results file).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Machine {
    pub cpu: String,
    /// The SIMD instruction sets the build was compiled for.
    pub isa: String,
    pub cores: usize,
    /// `git rev-parse --short HEAD`, "unknown" without git.
    pub commit: String,
    /// UTC, ISO 8601.
    pub date: String,
    pub suite: String,
    pub embree: bool,
    /// How cases are referenced (e.g. "embree best mode").
    pub reference: String,
    pub strahl_modes: Vec<String>,
    pub threads: usize,
    pub passes: usize,
    pub res: usize,
    pub min_band: f64,
}

/// A case or growth mesh that did not run, and why.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Skipped {
    pub case: String,
    pub mesh: String,
    pub reason: String,
}

/// The growth fits of one structure on one family of meshes.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Fit {
    pub family: String,
    pub engine: String,
    pub accel: String,
    /// Meshes in the fit.
    pub points: usize,
    pub min_triangles: usize,
    pub max_triangles: usize,
    /// `k` of `build_ms ~ N^k` (least squares on logs); none under two sizes.
    pub build_exponent: Option<f64>,
    /// Per set: the slope of Mrays/s against ln N.
    pub slopes: Vec<SetSlope>,
}

/// The slope of Mrays/s against ln N on one set.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SetSlope {
    pub set: String,
    pub mrays_per_s_per_ln_n: Option<f64>,
}

/// One line of a results file, tagged by `kind`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase")]
pub enum Record {
    Machine(Machine),
    Case(Measure),
    Growth(Measure),
    Fit(Fit),
    Skipped(Skipped),
}

/// A whole run.
#[derive(Clone, Debug, PartialEq)]
pub struct Results {
    pub machine: Machine,
    pub cases: Vec<Measure>,
    pub growth: Vec<Measure>,
    pub fits: Vec<Fit>,
    pub skipped: Vec<Skipped>,
}

impl Results {
    /// The records in file order: machine, cases, skipped, growth, fits.
    pub fn records(&self) -> Vec<Record> {
        let mut v = vec![Record::Machine(self.machine.clone())];
        v.extend(self.cases.iter().cloned().map(Record::Case));
        v.extend(self.skipped.iter().cloned().map(Record::Skipped));
        v.extend(self.growth.iter().cloned().map(Record::Growth));
        v.extend(self.fits.iter().cloned().map(Record::Fit));
        v
    }

    /// As JSON lines.
    pub fn to_jsonl(&self) -> String {
        let mut s = String::new();
        for r in self.records() {
            s.push_str(&serde_json::to_string(&r).expect("results serialise"));
            s.push('\n');
        }
        s
    }

    /// Parse JSON lines; `path` names the file in errors.
    pub fn from_jsonl(text: &str, path: &Path) -> Result<Results> {
        let mut machine = None;
        let (mut cases, mut growth, mut fits, mut skipped) =
            (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        for (i, line) in text.lines().enumerate() {
            if line.trim().is_empty() {
                continue;
            }
            let r: Record =
                serde_json::from_str(line).map_err(|e| Error::parse(path, i + 1, e.to_string()))?;
            match r {
                Record::Machine(m) => {
                    if machine.replace(m).is_some() {
                        return Err(Error::parse(path, i + 1, "a second machine line"));
                    }
                }
                Record::Case(m) => cases.push(m),
                Record::Growth(m) => growth.push(m),
                Record::Fit(f) => fits.push(f),
                Record::Skipped(s) => skipped.push(s),
            }
        }
        let machine = machine.ok_or_else(|| {
            Error::format(
                path,
                "no machine line (is this a strahl perf results file?)",
            )
        })?;
        Ok(Results {
            machine,
            cases,
            growth,
            fits,
            skipped,
        })
    }
}

/// Write results atomically (a temporary file, then a rename).
pub fn save_results(path: &Path, results: &Results) -> Result<()> {
    if let Some(d) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(d).map_err(|e| Error::io(d, e))?;
    }
    let text = results.to_jsonl();
    write_file_atomic(path, |w| w.write_all(text.as_bytes()))
}

/// Read a results file.
pub fn load_results(path: &Path) -> Result<Results> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    Results::from_jsonl(&text, path)
}

fn check_name(name: &str) -> Result<()> {
    let ok = !name.is_empty()
        && !name.starts_with('.')
        && name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.'));
    if ok {
        Ok(())
    } else {
        Err(Error::invalid(format!(
            "'{name}' is not a results name (letters, digits, '-', '_', '.'; not starting with '.')"
        )))
    }
}

/// The files of one output folder.
#[derive(Clone, Debug)]
pub struct Output {
    pub dir: PathBuf,
}

impl Output {
    pub fn new(dir: impl Into<PathBuf>) -> Self {
        Output { dir: dir.into() }
    }
    pub fn results_dir(&self) -> PathBuf {
        self.dir.join("results")
    }
    /// `results/NAME.jsonl`.
    pub fn result(&self, name: &str) -> PathBuf {
        self.results_dir().join(format!("{name}.jsonl"))
    }
    pub fn report(&self) -> PathBuf {
        self.dir.join("REPORT.md")
    }
    pub fn plot(&self) -> PathBuf {
        self.dir.join("growth.png")
    }
    /// A saved run by name, or a path to a `.jsonl` file.
    pub fn resolve(&self, name_or_path: &str) -> Result<PathBuf> {
        if name_or_path.ends_with(".jsonl")
            || name_or_path.contains('/')
            || name_or_path.contains('\\')
        {
            return Ok(name_or_path.into());
        }
        check_name(name_or_path)?;
        Ok(self.result(name_or_path))
    }
}

// ---------------------------------------------------------------------------
// Running
// ---------------------------------------------------------------------------

/// What [`run_suite`] runs and prints.
#[derive(Clone, Copy, Debug)]
pub struct RunOptions {
    /// Run the growth ladder.
    pub growth: bool,
    /// A line on stderr per case and mesh.
    pub progress: bool,
}

impl Default for RunOptions {
    fn default() -> Self {
        RunOptions {
            growth: true,
            progress: false,
        }
    }
}

/// How this build references cases.
pub fn reference_description() -> &'static str {
    if cfg!(embree) {
        "embree best mode (single, packet8, packet16, stream)"
    } else {
        "strahl bvh2 single (same triangle test)"
    }
}

/// `git rev-parse --short HEAD`, or "unknown".
pub fn commit() -> String {
    std::process::Command::new("git")
        .args(["rev-parse", "--short", "HEAD"])
        .output()
        .ok()
        .filter(|o| o.status.success())
        .and_then(|o| String::from_utf8(o.stdout).ok())
        .map(|s| s.trim().to_string())
        .filter(|s| !s.is_empty())
        .unwrap_or_else(|| "unknown".into())
}

/// The current time, UTC, as `YYYY-MM-DDTHH:MM:SSZ`.
pub fn utc_now() -> String {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs() as i64)
        .unwrap_or(0);
    let (days, sod) = (secs.div_euclid(86_400), secs.rem_euclid(86_400));
    // Civil date from days since 1970-01-01 (H. Hinnant, "chrono-compatible
    // low-level date algorithms").
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!(
        "{y:04}-{m:02}-{d:02}T{:02}:{:02}:{:02}Z",
        sod / 3600,
        sod % 3600 / 60,
        sod % 60
    )
}

impl Machine {
    /// This machine, for `suite`.
    pub fn here(suite: &Suite) -> Machine {
        Machine {
            cpu: cpu_model(),
            isa: isa(),
            cores: default_threads(),
            commit: commit(),
            date: utc_now(),
            suite: suite.path.display().to_string(),
            embree: cfg!(embree),
            reference: reference_description().into(),
            strahl_modes: STRAHL_MODES.iter().map(|s| s.to_string()).collect(),
            threads: resolve_threads(suite.settings.threads),
            passes: suite.settings.passes,
            res: suite.settings.res,
            min_band: suite.settings.min_band,
        }
    }
}

/// Per-pass Mrays/s of a series of pass seconds.
fn mrays(rays: usize, secs: &[f64]) -> Vec<f64> {
    secs.iter()
        .map(|&s| rays as f64 / s.max(1e-12) / 1e6)
        .collect()
}

/// The contender (index into `idx`) with the best median Mrays/s.
fn best_of(idx: &[usize], secs: &[Vec<f64>], rays: usize) -> usize {
    *idx.iter()
        .max_by(|&&a, &&b| {
            Figure::of(&mrays(rays, &secs[a]))
                .median
                .total_cmp(&Figure::of(&mrays(rays, &secs[b])).median)
        })
        .expect("a non-empty group")
}

/// The timed figures of one contender against one reference contender.
struct Against1 {
    mrays: Figure,
    reference: Reference,
    ratio: Figure,
    pass_ratios: Vec<f64>,
}

fn against(rays: usize, me: &[f64], reference: &Contender, ref_secs: &[f64]) -> Against1 {
    let pass_ratios: Vec<f64> = me
        .iter()
        .zip(ref_secs)
        .map(|(&m, &r)| r / m.max(1e-12))
        .collect();
    Against1 {
        mrays: Figure::of(&mrays(rays, me)),
        reference: Reference {
            engine: reference.engine.clone(),
            accel: reference.accel.clone(),
            mode: reference.mode.clone(),
            mrays_per_s: Figure::of(&mrays(rays, ref_secs)),
        },
        ratio: Figure::of(&pass_ratios),
        pass_ratios,
    }
}

/// Run a suite: the cases, then (with `opts.growth`) the growth ladder.
pub fn run_suite(suite: &Suite, opts: &RunOptions) -> Result<Results> {
    let mut r = Results {
        machine: Machine::here(suite),
        cases: Vec::new(),
        growth: Vec::new(),
        fits: Vec::new(),
        skipped: Vec::new(),
    };
    let st = &suite.settings;
    // Cases, grouped by mesh (loaded once) and by thread count.
    let mut meshes: Vec<&str> = Vec::new();
    for c in &suite.cases {
        if !meshes.contains(&c.mesh.as_str()) {
            meshes.push(&c.mesh);
        }
    }
    let mut measured: Vec<(usize, Measure)> = Vec::new();
    for m in meshes {
        let group: Vec<(usize, &Case)> = suite
            .cases
            .iter()
            .enumerate()
            .filter(|(_, c)| c.mesh == m)
            .collect();
        let spec = match load_mesh(m)? {
            Loaded::Mesh(s) => s,
            Loaded::Missing(reason) => {
                for (_, c) in &group {
                    eprintln!("perf: skipping case '{}': {reason}", c.name);
                    r.skipped.push(Skipped {
                        case: c.name.clone(),
                        mesh: m.into(),
                        reason: reason.clone(),
                    });
                }
                continue;
            }
        };
        let mut threads: Vec<usize> = Vec::new();
        for (_, c) in &group {
            let t = resolve_threads(c.threads.unwrap_or(st.threads));
            if !threads.contains(&t) {
                threads.push(t);
            }
        }
        for t in threads {
            let sub: Vec<(usize, &Case)> = group
                .iter()
                .filter(|(_, c)| resolve_threads(c.threads.unwrap_or(st.threads)) == t)
                .copied()
                .collect();
            let (ms, sk) = with_threads(t, || mesh_cases(st, &spec, &sub, t, opts.progress))??;
            measured.extend(ms);
            r.skipped.extend(sk);
        }
    }
    measured.sort_by_key(|(i, _)| *i);
    r.cases = measured.into_iter().map(|(_, m)| m).collect();
    if let (Some(g), true) = (&suite.growth, opts.growth) {
        let plan = GrowthPlan {
            threads: resolve_threads(g.threads.unwrap_or(st.threads)),
            passes: g.passes.unwrap_or(st.passes),
            res: g.res.unwrap_or(st.res),
            build_passes: st.build_passes,
            tri: parse_tri(&g.triangle).expect("checked"),
            sets: g.sets.clone(),
            progress: opts.progress,
        };
        for m in &g.meshes {
            let spec = match load_mesh(m)? {
                Loaded::Mesh(s) => s,
                Loaded::Missing(reason) => {
                    eprintln!("perf: skipping growth mesh {m}: {reason}");
                    r.skipped.push(Skipped {
                        case: "growth".into(),
                        mesh: m.clone(),
                        reason,
                    });
                    continue;
                }
            };
            let family = MeshSource::parse(m).map_err(Error::invalid)?.family();
            let (lines, sk) = with_threads(plan.threads, || growth_mesh(&plan, &spec, &family))??;
            r.growth.extend(lines);
            r.skipped.extend(sk);
        }
        r.fits = fits(&r.growth);
    }
    Ok(r)
}

/// The cases of one mesh at one thread count (run on a pool of `threads`).
#[allow(clippy::type_complexity)]
fn mesh_cases(
    st: &Settings,
    spec: &MeshSpec,
    cases: &[(usize, &Case)],
    threads: usize,
    progress: bool,
) -> Result<(Vec<(usize, Measure)>, Vec<Skipped>)> {
    let opts = BuildOptions::default();
    // Every structure the cases and the reference need, built once. The sets
    // are made with bvh4 + watertight, as `strahl rays` makes them.
    let mut keys = vec![(AccelKind::Bvh4, TriKind::Watertight)];
    for (_, c) in cases {
        let tri = parse_tri(&c.triangle).expect("checked");
        let mut need = vec![(parse_accel(&c.accel).expect("checked"), tri)];
        if !cfg!(embree) {
            need.push((AccelKind::Bvh2, tri));
        }
        for k in need {
            if !keys.contains(&k) {
                keys.push(k);
            }
        }
    }
    let engines = keys
        .iter()
        .map(|&(a, t)| Engine::build(&spec.mesh, a, t, &opts))
        .collect::<Result<Vec<_>>>()?;
    let find = |a: AccelKind, t: TriKind| {
        engines
            .iter()
            .find(|e| e.accel == a && e.tri() == t)
            .expect("built above")
    };
    let sets: StandardSets = bench::make_sets(
        find(AccelKind::Bvh4, TriKind::Watertight),
        &spec.view,
        st.res,
    );
    #[cfg(embree)]
    let scene = crate::embree::EmbreeScene::new(
        &spec.mesh,
        crate::embree::EmbreeOptions {
            threads: Some(threads),
            ..Default::default()
        },
    )?;
    #[cfg(embree)]
    let embree = bench::vs_embree::contenders(&scene);
    let mut out = Vec::new();
    let mut skipped = Vec::new();
    for &(i, c) in cases {
        let set: &RaySet = sets.get(&c.set).expect("checked");
        if set.is_empty() {
            skipped.push(Skipped {
                case: c.name.clone(),
                mesh: c.mesh.clone(),
                reason: format!("the {} set of this mesh is empty", c.set),
            });
            continue;
        }
        let tri = parse_tri(&c.triangle).expect("checked");
        let e = find(parse_accel(&c.accel).expect("checked"), tri);
        let me = Contender::strahl(e, &c.mode)?;
        #[cfg(embree)]
        let refs: Vec<&Contender> = embree.iter().collect();
        #[cfg(not(embree))]
        let own = Contender::strahl(find(AccelKind::Bvh2, tri), "single")?;
        #[cfg(not(embree))]
        let refs: Vec<&Contender> = vec![&own];
        let mut cs: Vec<&Contender> = vec![&me];
        cs.extend(refs.iter().copied());
        let (timed, wall) = time(|| bench::run_interleaved_refs(&cs, &c.set, set, st.passes));
        let secs: Vec<Vec<f64>> = timed.into_iter().map(|(_, s)| s).collect();
        let idx: Vec<usize> = (1..cs.len()).collect();
        let b = best_of(&idx, &secs, set.len());
        let a = against(set.len(), &secs[0], cs[b], &secs[b]);
        if progress {
            eprintln!(
                "perf: case {}: {:.2} Mrays/s, ratio {:.3} to {} {} {} ({:.1} s)",
                c.name,
                a.mrays.median,
                a.ratio.median,
                a.reference.engine,
                a.reference.accel,
                a.reference.mode,
                wall
            );
        }
        out.push((
            i,
            Measure {
                case: c.name.clone(),
                mesh: c.mesh.clone(),
                family: None,
                triangles: spec.mesh.len(),
                set: c.set.clone(),
                engine: me.engine.clone(),
                accel: me.accel.clone(),
                triangle: me.triangle.clone(),
                mode: me.mode.clone(),
                threads,
                rays: set.len(),
                passes: st.passes,
                mrays_per_s: a.mrays,
                reference: a.reference,
                ratio: a.ratio,
                pass_ratios: a.pass_ratios,
                build_ms: None,
                bytes_per_tri: None,
            },
        ));
    }
    Ok((out, skipped))
}

/// How the growth ladder runs.
struct GrowthPlan {
    threads: usize,
    passes: usize,
    res: usize,
    build_passes: usize,
    tri: TriKind,
    sets: Vec<String>,
    progress: bool,
}

/// Build `reps` times (dropping each result before the next build); the last
/// result and the median milliseconds.
fn build_timed<T>(reps: usize, f: impl Fn() -> Result<T>) -> Result<(T, f64)> {
    let mut last = None;
    let mut ms = Vec::new();
    for _ in 0..reps.max(1) {
        drop(last.take());
        let (v, s) = time(&f);
        last = Some(v?);
        ms.push(s * 1e3);
    }
    Ok((last.expect("at least one build"), Stats::of(&ms).median))
}

/// One structure of the growth ladder: its build and its contenders (modes).
struct Entrant<'a> {
    engine: String,
    accel: String,
    triangle: String,
    build_ms: f64,
    bytes_per_tri: f64,
    contenders: Vec<Contender<'a>>,
}

fn strahl_entrant<'a>(e: &'a Engine<'a>, build_ms: f64) -> Result<Entrant<'a>> {
    Ok(Entrant {
        engine: "strahl".into(),
        accel: e.accel.name().into(),
        triangle: e.tri().name().into(),
        build_ms,
        bytes_per_tri: e.info.bytes_per_tri(e.mesh.len()),
        contenders: STRAHL_MODES
            .iter()
            .map(|m| Contender::strahl(e, m))
            .collect::<Result<_>>()?,
    })
}

/// One mesh of the growth ladder (run on a pool of `plan.threads`).
fn growth_mesh(
    plan: &GrowthPlan,
    spec: &MeshSpec,
    family: &str,
) -> Result<(Vec<Measure>, Vec<Skipped>)> {
    let opts = BuildOptions::default();
    let mesh = &spec.mesh;
    let t0 = std::time::Instant::now();
    let (bvh4, ms4) = build_timed(plan.build_passes, || {
        Engine::build(mesh, AccelKind::Bvh4, plan.tri, &opts)
    })?;
    let (bvh2, ms2) = build_timed(plan.build_passes, || {
        Engine::build(mesh, AccelKind::Bvh2, plan.tri, &opts)
    })?;
    let maker_own;
    let maker = if plan.tri == TriKind::Watertight {
        &bvh4
    } else {
        maker_own = Engine::build(mesh, AccelKind::Bvh4, TriKind::Watertight, &opts)?;
        &maker_own
    };
    let sets = bench::make_sets(maker, &spec.view, plan.res);
    #[cfg(embree)]
    let (scene, ms_embree) = build_timed(plan.build_passes, || {
        crate::embree::EmbreeScene::new(
            mesh,
            crate::embree::EmbreeOptions {
                threads: Some(plan.threads),
                ..Default::default()
            },
        )
    })?;
    #[cfg(embree)]
    let embree = Some(Entrant {
        engine: "embree".into(),
        accel: "bvh".into(),
        triangle: "default".into(),
        build_ms: ms_embree,
        bytes_per_tri: scene.memory_bytes() as f64 / mesh.len().max(1) as f64,
        contenders: bench::vs_embree::contenders(&scene),
    });
    #[cfg(not(embree))]
    let embree: Option<Entrant> = None;
    // strahl bvh4, strahl bvh2, then Embree (the reference) where built.
    let entrants: Vec<Entrant> = [strahl_entrant(&bvh4, ms4)?, strahl_entrant(&bvh2, ms2)?]
        .into_iter()
        .chain(embree)
        .collect();
    // All contenders in one list, with each one's entrant.
    let mut all: Vec<&Contender> = Vec::new();
    let mut owner: Vec<usize> = Vec::new();
    for (k, en) in entrants.iter().enumerate() {
        for c in &en.contenders {
            all.push(c);
            owner.push(k);
        }
    }
    let reference_group = if cfg!(embree) { entrants.len() - 1 } else { 1 };
    let mut out = Vec::new();
    let mut skipped = Vec::new();
    for name in &plan.sets {
        let set = sets.get(name).expect("checked");
        if set.is_empty() {
            skipped.push(Skipped {
                case: "growth".into(),
                mesh: spec.name.clone(),
                reason: format!("the {name} set of this mesh is empty"),
            });
            continue;
        }
        let secs: Vec<Vec<f64>> = bench::run_interleaved_refs(&all, name, set, plan.passes)
            .into_iter()
            .map(|(_, s)| s)
            .collect();
        let group =
            |k: usize| -> Vec<usize> { (0..all.len()).filter(|&i| owner[i] == k).collect() };
        let ref_idx = if cfg!(embree) {
            best_of(&group(reference_group), &secs, set.len())
        } else {
            *group(reference_group)
                .iter()
                .find(|&&i| all[i].mode == "single")
                .unwrap_or(&group(reference_group)[0])
        };
        for (k, en) in entrants.iter().enumerate() {
            let b = best_of(&group(k), &secs, set.len());
            let a = against(set.len(), &secs[b], all[ref_idx], &secs[ref_idx]);
            out.push(Measure {
                case: spec.name.clone(),
                mesh: spec.name.clone(),
                family: Some(family.into()),
                triangles: mesh.len(),
                set: name.clone(),
                engine: en.engine.clone(),
                accel: en.accel.clone(),
                triangle: en.triangle.clone(),
                mode: all[b].mode.clone(),
                threads: plan.threads,
                rays: set.len(),
                passes: plan.passes,
                mrays_per_s: a.mrays,
                reference: a.reference,
                ratio: a.ratio,
                pass_ratios: a.pass_ratios,
                build_ms: Some(en.build_ms),
                bytes_per_tri: Some(en.bytes_per_tri),
            });
        }
    }
    if plan.progress {
        eprintln!(
            "perf: growth {} ({} triangles): bvh4 build {:.1} ms ({:.1} s in all)",
            spec.name,
            mesh.len(),
            ms4,
            t0.elapsed().as_secs_f64()
        );
    }
    Ok((out, skipped))
}

/// Least-squares slope of `y` on `x`; none under two distinct `x`.
pub fn slope(points: &[(f64, f64)]) -> Option<f64> {
    crate::measure::plot::fit_line(points).map(|(b, _)| b)
}

/// The growth fits: per family and structure, the build-time exponent and
/// the slope of Mrays/s against ln N per set.
pub fn fits(growth: &[Measure]) -> Vec<Fit> {
    let mut keys: Vec<(String, String, String)> = Vec::new();
    for g in growth {
        let k = (
            g.family.clone().unwrap_or_default(),
            g.engine.clone(),
            g.accel.clone(),
        );
        if !keys.contains(&k) {
            keys.push(k);
        }
    }
    keys.into_iter()
        .map(|(family, engine, accel)| {
            let lines: Vec<&Measure> = growth
                .iter()
                .filter(|g| {
                    g.family.as_deref().unwrap_or("") == family
                        && g.engine == engine
                        && g.accel == accel
                })
                .collect();
            let mut meshes: Vec<(&str, usize, f64)> = Vec::new();
            for l in &lines {
                if !meshes.iter().any(|m| m.0 == l.mesh) {
                    meshes.push((&l.mesh, l.triangles, l.build_ms.unwrap_or(f64::NAN)));
                }
            }
            let build: Vec<(f64, f64)> = meshes
                .iter()
                .filter(|m| m.1 > 0 && m.2 > 0.0)
                .map(|m| ((m.1 as f64).ln(), m.2.ln()))
                .collect();
            let mut sets: Vec<&str> = Vec::new();
            for l in &lines {
                if !sets.contains(&l.set.as_str()) {
                    sets.push(&l.set);
                }
            }
            let slopes = sets
                .into_iter()
                .map(|s| {
                    let pts: Vec<(f64, f64)> = lines
                        .iter()
                        .filter(|l| l.set == s && l.triangles > 0)
                        .map(|l| ((l.triangles as f64).ln(), l.mrays_per_s.median))
                        .collect();
                    SetSlope {
                        set: s.into(),
                        mrays_per_s_per_ln_n: slope(&pts),
                    }
                })
                .collect();
            Fit {
                points: meshes.len(),
                min_triangles: meshes.iter().map(|m| m.1).min().unwrap_or(0),
                max_triangles: meshes.iter().map(|m| m.1).max().unwrap_or(0),
                build_exponent: slope(&build),
                slopes,
                family,
                engine,
                accel,
            }
        })
        .collect()
}

// ---------------------------------------------------------------------------
// Verdicts
// ---------------------------------------------------------------------------

/// The verdict on one case.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Status {
    /// Within the noise band.
    Same,
    /// The ratio rose beyond the noise band.
    Faster,
    /// The ratio dropped beyond the noise band.
    Regression,
    /// Only in the current run.
    New,
    /// Only in the baseline (and not skipped in the current run).
    Missing,
    /// In the baseline, skipped in the current run.
    Skipped,
    /// Measured differently (mesh, set, structure, mode, threads, rays or
    /// reference differ): not judged.
    Changed,
}

impl Status {
    pub fn as_str(self) -> &'static str {
        match self {
            Status::Same => "same",
            Status::Faster => "faster",
            Status::Regression => "REGRESSION",
            Status::New => "new",
            Status::Missing => "missing",
            Status::Skipped => "skipped",
            Status::Changed => "changed",
        }
    }
}

/// The verdict on one case of a comparison.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Verdict {
    pub case: String,
    pub status: Status,
    /// The baseline's and the current ratio.
    pub baseline: Option<Figure>,
    pub current: Option<Figure>,
    /// `current.median / baseline.median - 1`.
    pub change: Option<f64>,
    /// The noise band the change was judged against.
    pub band: Option<f64>,
    pub note: String,
}

/// The noise band of a comparison: the larger relative spread of the two
/// ratio figures, and at least `min_band`.
pub fn noise_band(baseline: &Figure, current: &Figure, min_band: f64) -> f64 {
    baseline.spread().max(current.spread()).max(min_band)
}

/// Judge a current ratio against a baseline ratio: `(status, change, band)`
/// with `status` one of same, faster, regression.
pub fn judge(baseline: &Figure, current: &Figure, min_band: f64) -> (Status, f64, f64) {
    let band = noise_band(baseline, current, min_band);
    let change = if baseline.median > 0.0 {
        current.median / baseline.median - 1.0
    } else {
        f64::NAN
    };
    let status = if change < -band {
        Status::Regression
    } else if change > band {
        Status::Faster
    } else {
        Status::Same
    };
    (status, change, band)
}

/// Compare the cases of `current` with those of `baseline`, by case name,
/// with the current run's smallest band.
pub fn compare(current: &Results, baseline: &Results) -> Vec<Verdict> {
    let min_band = current.machine.min_band;
    let mut v = Vec::new();
    for c in &current.cases {
        let Some(b) = baseline.cases.iter().find(|b| b.case == c.case) else {
            v.push(Verdict {
                case: c.case.clone(),
                status: Status::New,
                baseline: None,
                current: Some(c.ratio),
                change: None,
                band: None,
                note: "not in the baseline".into(),
            });
            continue;
        };
        let diffs: Vec<String> = [
            ("mesh", &b.mesh, &c.mesh),
            ("set", &b.set, &c.set),
            ("accel", &b.accel, &c.accel),
            ("triangle", &b.triangle, &c.triangle),
            ("mode", &b.mode, &c.mode),
            ("reference", &b.reference.engine, &c.reference.engine),
        ]
        .iter()
        .filter(|(_, x, y)| x != y)
        .map(|(k, x, y)| format!("{k} {x} -> {y}"))
        .chain(
            [
                ("threads", b.threads, c.threads),
                ("triangles", b.triangles, c.triangles),
                ("rays", b.rays, c.rays),
            ]
            .iter()
            .filter(|(_, x, y)| x != y)
            .map(|(k, x, y)| format!("{k} {x} -> {y}")),
        )
        .collect();
        if !diffs.is_empty() {
            v.push(Verdict {
                case: c.case.clone(),
                status: Status::Changed,
                baseline: Some(b.ratio),
                current: Some(c.ratio),
                change: None,
                band: None,
                note: diffs.join(", "),
            });
            continue;
        }
        let (status, change, band) = judge(&b.ratio, &c.ratio, min_band);
        v.push(Verdict {
            case: c.case.clone(),
            status,
            baseline: Some(b.ratio),
            current: Some(c.ratio),
            change: Some(change),
            band: Some(band),
            note: String::new(),
        });
    }
    for b in &baseline.cases {
        if current.cases.iter().any(|c| c.case == b.case) {
            continue;
        }
        let skipped = current.skipped.iter().find(|s| s.case == b.case);
        v.push(Verdict {
            case: b.case.clone(),
            status: if skipped.is_some() {
                Status::Skipped
            } else {
                Status::Missing
            },
            baseline: Some(b.ratio),
            current: None,
            change: None,
            band: None,
            note: skipped
                .map(|s| s.reason.clone())
                .unwrap_or_else(|| "not in this run".into()),
        });
    }
    v
}

/// A note when two runs come from different machines or builds.
pub fn machine_note(baseline: &Results, current: &Results) -> Option<String> {
    let (b, c) = (&baseline.machine, &current.machine);
    let mut d = Vec::new();
    if b.cpu != c.cpu {
        d.push(format!("CPU '{}' vs '{}'", b.cpu, c.cpu));
    }
    if b.isa != c.isa {
        d.push(format!("ISA {} vs {}", b.isa, c.isa));
    }
    if b.cores != c.cores {
        d.push(format!("{} vs {} cores", b.cores, c.cores));
    }
    if b.embree != c.embree {
        d.push("one run has Embree as the reference, the other not".into());
    }
    (!d.is_empty()).then(|| {
        format!(
            "note: the baseline was measured elsewhere: {}",
            d.join("; ")
        )
    })
}

// ---------------------------------------------------------------------------
// Tables and the report
// ---------------------------------------------------------------------------

fn pct(x: f64) -> String {
    format!("{:+.1}%", x * 100.0)
}

/// The cases.
pub fn cases_table(r: &Results) -> Table {
    let mut t = Table::new(&[
        "case",
        "mesh",
        "tris",
        "set",
        "rays",
        "accel",
        "triangle",
        "mode",
        "thr",
        "Mrays/s",
        "min",
        "max",
        "reference",
        "ref Mrays/s",
        "ratio",
        "spread",
    ]);
    for m in &r.cases {
        t.row(vec![
            m.case.clone(),
            m.mesh.clone(),
            m.triangles.to_string(),
            m.set.clone(),
            m.rays.to_string(),
            m.accel.clone(),
            m.triangle.clone(),
            m.mode.clone(),
            m.threads.to_string(),
            format!("{:.2}", m.mrays_per_s.median),
            format!("{:.2}", m.mrays_per_s.min),
            format!("{:.2}", m.mrays_per_s.max),
            format!(
                "{} {} {}",
                m.reference.engine, m.reference.accel, m.reference.mode
            ),
            format!("{:.2}", m.reference.mrays_per_s.median),
            format!("{:.3}", m.ratio.median),
            format!("{:.1}%", m.ratio.spread() * 100.0),
        ]);
    }
    t
}

/// The growth builds: one row per mesh and structure.
pub fn growth_build_table(r: &Results) -> Table {
    let mut t = Table::new(&[
        "family", "mesh", "tris", "engine", "accel", "build ms", "Mtris/s", "B/tri",
    ]);
    let mut seen: Vec<(&str, &str, &str)> = Vec::new();
    for g in &r.growth {
        let k = (g.mesh.as_str(), g.engine.as_str(), g.accel.as_str());
        if seen.contains(&k) {
            continue;
        }
        seen.push(k);
        let ms = g.build_ms.unwrap_or(f64::NAN);
        t.row(vec![
            g.family.clone().unwrap_or_default(),
            g.mesh.clone(),
            g.triangles.to_string(),
            g.engine.clone(),
            g.accel.clone(),
            format!("{ms:.2}"),
            format!("{:.2}", g.triangles as f64 / ms / 1e3),
            format!("{:.1}", g.bytes_per_tri.unwrap_or(f64::NAN)),
        ]);
    }
    t
}

/// The structures of the growth ladder, as `engine accel` labels, in order.
fn growth_labels(r: &Results) -> Vec<String> {
    let mut v: Vec<String> = Vec::new();
    for g in &r.growth {
        let l = format!("{} {}", g.engine, g.accel);
        if !v.contains(&l) {
            v.push(l);
        }
    }
    v
}

/// The growth throughput: one row per mesh and set, a column per structure
/// (best mode's median Mrays/s, the mode in brackets).
pub fn growth_trace_table(r: &Results) -> Table {
    let labels = growth_labels(r);
    let mut header = vec![
        "mesh".to_string(),
        "tris".into(),
        "set".into(),
        "rays".into(),
    ];
    header.extend(labels.iter().map(|l| format!("{l} Mrays/s")));
    let h: Vec<&str> = header.iter().map(String::as_str).collect();
    let mut t = Table::new(&h);
    let mut seen: Vec<(&str, &str)> = Vec::new();
    for g in &r.growth {
        let k = (g.mesh.as_str(), g.set.as_str());
        if seen.contains(&k) {
            continue;
        }
        seen.push(k);
        let mut row = vec![
            g.mesh.clone(),
            g.triangles.to_string(),
            g.set.clone(),
            g.rays.to_string(),
        ];
        for l in &labels {
            let cell = r
                .growth
                .iter()
                .find(|x| {
                    x.mesh == g.mesh && x.set == g.set && format!("{} {}", x.engine, x.accel) == *l
                })
                .map(|x| format!("{:.2} ({})", x.mrays_per_s.median, x.mode))
                .unwrap_or_else(|| "-".into());
            row.push(cell);
        }
        t.row(row);
    }
    t
}

/// The growth fits.
pub fn fits_table(r: &Results) -> Table {
    let mut sets: Vec<String> = Vec::new();
    for f in &r.fits {
        for s in &f.slopes {
            if !sets.contains(&s.set) {
                sets.push(s.set.clone());
            }
        }
    }
    let mut header = vec![
        "family".to_string(),
        "engine".into(),
        "accel".into(),
        "meshes".into(),
        "tris".into(),
        "build exponent".into(),
    ];
    header.extend(sets.iter().map(|s| format!("{s} dMrays/s/dlnN")));
    let h: Vec<&str> = header.iter().map(String::as_str).collect();
    let mut t = Table::new(&h);
    let opt =
        |x: Option<f64>, p: usize| x.map(|v| format!("{v:.p$}")).unwrap_or_else(|| "-".into());
    for f in &r.fits {
        let mut row = vec![
            f.family.clone(),
            f.engine.clone(),
            f.accel.clone(),
            f.points.to_string(),
            format!("{}..{}", f.min_triangles, f.max_triangles),
            opt(f.build_exponent, 3),
        ];
        for s in &sets {
            row.push(opt(
                f.slopes
                    .iter()
                    .find(|x| &x.set == s)
                    .and_then(|x| x.mrays_per_s_per_ln_n),
                3,
            ));
        }
        t.row(row);
    }
    t
}

/// The skipped cases and meshes.
pub fn skipped_table(r: &Results) -> Table {
    let mut t = Table::new(&["case", "mesh", "reason"]);
    for s in &r.skipped {
        t.row(vec![s.case.clone(), s.mesh.clone(), s.reason.clone()]);
    }
    t
}

/// The verdicts of a comparison.
pub fn verdict_table(vs: &[Verdict]) -> Table {
    let mut t = Table::new(&[
        "case",
        "baseline ratio",
        "ratio",
        "change",
        "band",
        "verdict",
        "note",
    ]);
    let f = |x: &Option<Figure>| {
        x.map(|f| format!("{:.3}", f.median))
            .unwrap_or_else(|| "-".into())
    };
    for v in vs {
        t.row(vec![
            v.case.clone(),
            f(&v.baseline),
            f(&v.current),
            v.change.map(pct).unwrap_or_else(|| "-".into()),
            v.band
                .map(|b| format!("±{:.1}%", b * 100.0))
                .unwrap_or_else(|| "-".into()),
            v.status.as_str().into(),
            v.note.clone(),
        ]);
    }
    t
}

/// The tables a run prints.
pub fn text_report(r: &Results) -> String {
    let mut s = String::new();
    if !r.cases.is_empty() {
        s.push_str(&format!(
            "\ncases (ratio = Mrays/s over the reference's, per interleaved pass):\n{}",
            cases_table(r).markdown()
        ));
    }
    if !r.growth.is_empty() {
        s.push_str(&format!(
            "\ngrowth: builds\n{}",
            growth_build_table(r).markdown()
        ));
        s.push_str(&format!(
            "\ngrowth: Mrays/s (best mode)\n{}",
            growth_trace_table(r).markdown()
        ));
        s.push_str(&format!(
            "\ngrowth: fits (build ms ~ N^k; Mrays/s = b + s ln N)\n{}",
            fits_table(r).markdown()
        ));
    }
    if !r.skipped.is_empty() {
        s.push_str(&format!("\nskipped:\n{}", skipped_table(r).markdown()));
    }
    s
}

/// A comparison for the report.
pub struct Against<'a> {
    pub name: &'a str,
    pub verdicts: &'a [Verdict],
    pub note: Option<&'a str>,
}

/// What [`write_report`] wrote.
#[derive(Clone, Debug)]
pub struct ReportFiles {
    pub report: PathBuf,
    /// The plot, when there was growth to plot.
    pub plot: Option<PathBuf>,
    /// Whether the plot has text (a font was found).
    pub labelled: bool,
}

/// Write `REPORT.md` (and `growth.png` when there is growth) into `out`.
pub fn write_report(out: &Output, r: &Results, against: Option<&Against>) -> Result<ReportFiles> {
    std::fs::create_dir_all(&out.dir).map_err(|e| Error::io(&out.dir, e))?;
    let (plot, labelled) = if r.growth.is_empty() {
        (None, false)
    } else {
        let p = out.plot();
        let labelled = plot_growth(&p, &r.growth)?;
        (Some(p), labelled)
    };
    let m = &r.machine;
    let mut s = String::new();
    s.push_str("# strahl performance report\n\n");
    s.push_str("Regenerated by `strahl perf` on every run; do not edit by hand. ");
    s.push_str("How the figures are made and judged: `perf/README.md`.\n\n");
    s.push_str(&format!("- suite: `{}`\n", m.suite));
    s.push_str(&format!(
        "- machine: {} ({} cores), SIMD {}\n",
        m.cpu, m.cores, m.isa
    ));
    s.push_str(&format!("- commit: {}, run at {}\n", m.commit, m.date));
    s.push_str(&format!(
        "- settings: {} threads, {} interleaved passes after a warm-up, primary set {}x{}, smallest noise band {:.1}%\n",
        m.threads,
        m.passes,
        m.res,
        m.res,
        m.min_band * 100.0
    ));
    s.push_str(&format!(
        "- reference: {}; strahl modes: {}\n",
        m.reference,
        m.strahl_modes.join(", ")
    ));
    s.push_str(&format!(
        "- rerun: `cargo build --release{}` then `./target/release/strahl perf --suite {}`\n",
        if m.embree { " --features embree" } else { "" },
        m.suite
    ));
    if !r.cases.is_empty() {
        s.push_str("\n## Cases\n\nratio = the case's Mrays/s over the reference's, per interleaved pass (median); ");
        s.push_str("spread = 2 (q3 - q1) / median of the per-pass ratios ((max - min) / median below 4 passes).\n\n");
        s.push_str(&cases_table(r).markdown());
    }
    if let Some(a) = against {
        s.push_str(&format!("\n## Against `{}`\n\n", a.name));
        if let Some(n) = a.note {
            s.push_str(&format!("{n}\n\n"));
        }
        let bad = a
            .verdicts
            .iter()
            .filter(|v| v.status == Status::Regression)
            .count();
        if bad == 0 {
            s.push_str("No regression beyond the noise band.\n\n");
        } else {
            s.push_str(&format!(
                "**{bad} regression(s) beyond the noise band.**\n\n"
            ));
        }
        s.push_str(&verdict_table(a.verdicts).markdown());
    }
    if !r.growth.is_empty() {
        s.push_str("\n## Growth\n\n### Builds\n\n");
        s.push_str(&growth_build_table(r).markdown());
        s.push_str("\n### Mrays/s (best mode of each structure)\n\n");
        s.push_str(&growth_trace_table(r).markdown());
        s.push_str("\n### Fits\n\nbuild exponent k: least squares of ln(build ms) on ln N; ");
        s.push_str("dMrays/s/dlnN: least squares slope of Mrays/s on ln N, per set.\n\n");
        s.push_str(&fits_table(r).markdown());
        if let Some(p) = &plot {
            let name = p
                .file_name()
                .map(|f| f.to_string_lossy().into_owned())
                .unwrap_or_default();
            s.push_str(&format!("\n![Mrays/s against triangle count]({name})\n"));
            if !labelled {
                s.push_str("\n(No TrueType font was found, so the plot has no text; set STRAHL_FONT to a .ttf file.)\n");
            }
        }
    }
    if !r.skipped.is_empty() {
        s.push_str("\n## Skipped\n\n");
        s.push_str(&skipped_table(r).markdown());
    }
    let path = out.report();
    write_file_atomic(&path, |w| w.write_all(s.as_bytes()))?;
    Ok(ReportFiles {
        report: path,
        plot,
        labelled,
    })
}

// ---------------------------------------------------------------------------
// The plot
// ---------------------------------------------------------------------------

/// Register a TrueType font with plotters once: `STRAHL_FONT` (a path; set
/// but empty: none), else DejaVu Sans or Liberation Sans where the system
/// has them. Whether a font is there.
pub(crate) fn font_ready() -> bool {
    static READY: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    *READY.get_or_init(|| {
        let candidates: Vec<PathBuf> = match std::env::var_os("STRAHL_FONT") {
            Some(p) if p.is_empty() => Vec::new(),
            Some(p) => vec![PathBuf::from(p)],
            None => [
                "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
                "/usr/share/fonts/TTF/DejaVuSans.ttf",
                "/usr/share/fonts/dejavu/DejaVuSans.ttf",
                "/usr/share/fonts/dejavu-sans-fonts/DejaVuSans.ttf",
                "/usr/share/fonts/truetype/liberation/LiberationSans-Regular.ttf",
                "/usr/share/fonts/liberation/LiberationSans-Regular.ttf",
                "/System/Library/Fonts/Supplemental/Arial.ttf",
                "/Library/Fonts/Arial.ttf",
                "C:\\Windows\\Fonts\\arial.ttf",
            ]
            .iter()
            .map(PathBuf::from)
            .collect(),
        };
        for p in candidates {
            if let Ok(bytes) = std::fs::read(&p) {
                let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
                if plotters::style::register_font(
                    "sans-serif",
                    plotters::style::FontStyle::Normal,
                    bytes,
                )
                .is_ok()
                {
                    return true;
                }
            }
        }
        false
    })
}

fn human(n: f64) -> String {
    if n >= 1e6 {
        format!("{}M", n / 1e6)
    } else if n >= 1e3 {
        format!("{}k", n / 1e3)
    } else {
        format!("{n}")
    }
}

/// Plot Mrays/s against triangle count, one panel per set, one line per
/// structure and family; written atomically as a PNG. Whether it has text.
pub fn plot_growth(path: &Path, growth: &[Measure]) -> Result<bool> {
    use plotters::prelude::*;
    const W: u32 = 1400;
    const H: u32 = 1000;
    let fail = |e: String| Error::format(path, format!("plot: {e}"));
    let labelled = font_ready();
    let mut sets: Vec<&str> = Vec::new();
    let mut series: Vec<(String, String)> = Vec::new();
    for g in growth {
        if !sets.contains(&g.set.as_str()) {
            sets.push(&g.set);
        }
        let k = (
            format!("{} {}", g.engine, g.accel),
            g.family.clone().unwrap_or_default(),
        );
        if !series.contains(&k) {
            series.push(k);
        }
    }
    let mut labels: Vec<&str> = Vec::new();
    let mut families: Vec<&str> = Vec::new();
    for (l, f) in &series {
        if !labels.contains(&l.as_str()) {
            labels.push(l);
        }
        if !families.contains(&f.as_str()) {
            families.push(f);
        }
    }
    let colors = [
        RGBColor(31, 119, 180),
        RGBColor(44, 160, 44),
        RGBColor(214, 39, 40),
        RGBColor(255, 127, 14),
        RGBColor(148, 103, 189),
        RGBColor(140, 86, 75),
    ];
    // Colour by structure, marker by family (circle, triangle, cross,
    // square); the real meshes are different scenes, so they get no line.
    let look = |label: &str, family: &str| {
        let ci = labels.iter().position(|l| *l == label).unwrap_or(0);
        let fi = families.iter().position(|f| *f == family).unwrap_or(0);
        let color = colors[ci % colors.len()];
        (color, fi % 4, family != "real")
    };
    macro_rules! with_marker {
        ($kind:expr, $color:expr, $m:ident => $body:expr) => {
            match $kind {
                0 => {
                    let $m = || Circle::new((0, 0), 4, $color.filled());
                    $body
                }
                1 => {
                    let $m = || TriangleMarker::new((0, 0), 5, $color.filled());
                    $body
                }
                2 => {
                    let $m = || Cross::new((0, 0), 4, ShapeStyle::from(&$color).stroke_width(2));
                    $body
                }
                _ => {
                    let $m = || Rectangle::new([(-4, -4), (4, 4)], $color.filled());
                    $body
                }
            }
        };
    }
    // The legend: a row per family, a column per structure.
    let legend_h = if labelled {
        (families.len() * 24 + 16) as u32
    } else {
        0
    };
    let mut buf = vec![255u8; (W * H * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buf, (W, H)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| fail(e.to_string()))?;
        let (plots, legend) = root.split_vertically(H - legend_h);
        let cols = if sets.len() > 1 { 2 } else { 1 };
        let rows = sets.len().div_ceil(cols).max(1);
        let panels = plots.split_evenly((rows, cols));
        let tmin = growth.iter().map(|g| g.triangles).min().unwrap_or(1).max(1) as f64;
        let tmax = growth.iter().map(|g| g.triangles).max().unwrap_or(1).max(1) as f64;
        let (x0, x1) = (tmin / 1.5, (tmax * 1.5).max(tmin * 2.0));
        for (set, panel) in sets.iter().zip(&panels) {
            let ymax = growth
                .iter()
                .filter(|g| g.set == *set)
                .map(|g| g.mrays_per_s.max)
                .fold(0.0f64, f64::max)
                .max(1e-3)
                * 1.1;
            let mut b = ChartBuilder::on(panel);
            b.margin(12)
                .x_label_area_size(if labelled { 45 } else { 8 })
                .y_label_area_size(if labelled { 60 } else { 8 });
            if labelled {
                b.caption(format!("{set} rays"), ("sans-serif", 24));
            }
            let mut chart = b
                .build_cartesian_2d((x0..x1).log_scale(), 0.0..ymax)
                .map_err(|e| fail(e.to_string()))?;
            if labelled {
                chart
                    .configure_mesh()
                    .x_desc("triangles")
                    .y_desc("Mrays/s (best mode)")
                    .x_label_formatter(&|x| human(*x))
                    .label_style(("sans-serif", 15))
                    .draw()
                    .map_err(|e| fail(e.to_string()))?;
            } else {
                // plotters lays out label text even for an empty mesh, so
                // without a font: a frame and a line at each power of ten.
                let grey = ShapeStyle::from(&BLACK.mix(0.3)).stroke_width(1);
                let mut decade = 10f64.powf(x0.log10().ceil());
                while decade <= x1 {
                    chart
                        .draw_series(LineSeries::new([(decade, 0.0), (decade, ymax)], grey))
                        .map_err(|e| fail(e.to_string()))?;
                    decade *= 10.0;
                }
                chart
                    .draw_series([Rectangle::new(
                        [(x0, 0.0), (x1, ymax)],
                        BLACK.stroke_width(1),
                    )])
                    .map_err(|e| fail(e.to_string()))?;
            }
            for (label, family) in &series {
                let (color, marker, line) = look(label, family);
                let mut pts: Vec<(f64, f64)> = growth
                    .iter()
                    .filter(|g| {
                        g.set == *set
                            && format!("{} {}", g.engine, g.accel) == *label
                            && g.family.as_deref().unwrap_or("") == family.as_str()
                    })
                    .map(|g| (g.triangles.max(1) as f64, g.mrays_per_s.median))
                    .collect();
                pts.sort_by(|a, b| a.0.total_cmp(&b.0));
                if line {
                    let style = ShapeStyle::from(&color).stroke_width(2);
                    chart
                        .draw_series(LineSeries::new(pts.clone(), style))
                        .map_err(|e| fail(e.to_string()))?;
                }
                with_marker!(marker, color, m => chart
                    .draw_series(pts.iter().map(|&p| EmptyElement::at(p) + m()))
                    .map(|_| ())
                    .map_err(|e| fail(e.to_string()))?);
            }
        }
        // One legend for all panels, in a strip below them.
        if labelled {
            for (label, family) in &series {
                let (color, marker, line) = look(label, family);
                let col = labels.iter().position(|l| l == label).unwrap_or(0) as i32;
                let row = families.iter().position(|f| f == family).unwrap_or(0) as i32;
                let x = 60 + col * (W as i32 - 120) / labels.len().max(1) as i32;
                let y = 12 + row * 24;
                if line {
                    let style = ShapeStyle::from(&color).stroke_width(2);
                    legend
                        .draw(&PathElement::new(vec![(x, y), (x + 30, y)], style))
                        .map_err(|e| fail(e.to_string()))?;
                }
                with_marker!(marker, color, m => legend
                    .draw(&(EmptyElement::at((x + 15, y)) + m()))
                    .map_err(|e| fail(e.to_string()))?);
                let text = format!("{label} · {family}{}", if line { "" } else { " (points)" });
                legend
                    .draw(&Text::new(text, (x + 40, y - 9), ("sans-serif", 16)))
                    .map_err(|e| fail(e.to_string()))?;
            }
        }
        root.present().map_err(|e| fail(e.to_string()))?;
    }
    let img = image::RgbImage::from_raw(W, H, buf).expect("buffer of W x H x 3");
    let mut png = Vec::new();
    img.write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)
        .map_err(|e| fail(e.to_string()))?;
    write_file_atomic(path, |w| w.write_all(&png))?;
    Ok(labelled)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn fig(median: f64, min: f64, max: f64) -> Figure {
        Figure {
            median,
            min,
            max,
            iqr: None,
        }
    }

    #[test]
    fn slope_fits_a_power_law() {
        let pts: Vec<(f64, f64)> = [1e3f64, 1e4, 1e5]
            .iter()
            .map(|&n| (n.ln(), (0.5 * n.powf(1.2)).ln()))
            .collect();
        assert!((slope(&pts).unwrap() - 1.2).abs() < 1e-9);
        assert_eq!(slope(&pts[..1]), None);
        assert_eq!(slope(&[(1.0, 2.0), (1.0, 3.0)]), None);
    }

    #[test]
    fn judge_uses_the_wider_spread() {
        let b = fig(1.0, 0.95, 1.05);
        assert_eq!(judge(&b, &fig(0.7, 0.69, 0.71), 0.02).0, Status::Regression);
        assert_eq!(judge(&b, &fig(0.93, 0.92, 0.94), 0.02).0, Status::Same);
        assert_eq!(judge(&b, &fig(1.3, 1.29, 1.31), 0.02).0, Status::Faster);
        let (_, _, band) = judge(&fig(1.0, 1.0, 1.0), &fig(1.0, 1.0, 1.0), 0.02);
        assert_eq!(band, 0.02);
    }

    #[test]
    fn mesh_names_parse() {
        assert_eq!(
            MeshSource::parse("builtin:icosphere:3"),
            Ok(MeshSource::Sized {
                family: "icosphere".into(),
                size: 3
            })
        );
        assert_eq!(
            MeshSource::parse("builtin:terrain"),
            Ok(MeshSource::Builtin("terrain".into()))
        );
        assert!(MeshSource::parse("builtin:teapot").is_err());
        assert!(MeshSource::parse("builtin:terrain:1").is_err());
        assert!(MeshSource::parse("builtin:box:3").is_err());
        assert_eq!(
            MeshSource::parse("a/b.obj"),
            Ok(MeshSource::File("a/b.obj".into()))
        );
    }

    #[test]
    fn date_is_iso() {
        let d = utc_now();
        assert_eq!(d.len(), 20, "{d}");
        assert!(d.starts_with("20") && d.ends_with('Z'), "{d}");
    }
}
