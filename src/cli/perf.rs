//! `strahl perf`: the performance regression suite's command line; the
//! suite itself is [`crate::measure::perf`].

use crate::Result;
use crate::measure::perf::{
    self, Baseline, DEFAULT_LAST, DEFAULT_OUT, DEFAULT_SUITE, PerfOptions, QUICK_SUITE,
};
use clap::Args;
use std::path::PathBuf;

/// `strahl perf`: run the regression suite, save or compare its results.
#[derive(Args, Debug, Clone)]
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
    /// A/B run: time every case with the strahl binary OLD and with this one, interleaved
    /// pass by pass, each in its own warm process; judge the per-pass ratio new/old of
    /// absolute Mrays/s (exit status 1 on a regression beyond its band). Writes OUT/AB.md
    /// and OUT/ab.jsonl. OLD must have `strahl perf-worker` (see perf/README.md).
    #[arg(long, value_name = "OLD", conflicts_with_all = ["against", "from", "save", "baseline_rev", "history"])]
    pub baseline_bin: Option<PathBuf>,
    /// A/B run against the git revision REV: built with cargo build --release and this
    /// build's features in a scratch worktree under target/perf-ab/ (removed afterwards).
    #[arg(long, value_name = "REV", conflicts_with_all = ["against", "from", "save", "history"])]
    pub baseline_rev: Option<String>,
    /// The new side of an A/B run: this strahl binary instead of the running one.
    #[arg(long, value_name = "NEW")]
    pub new_bin: Option<PathBuf>,
    /// The clock of an A/B run: cpu (the workers' CPU time, which leaves out the time other
    /// processes ran on a busy machine; where the system reports it, else wall) or wall.
    #[arg(long, default_value = "cpu", value_parser = ["cpu", "wall"])]
    pub ab_clock: String,
    /// Do not run: read every saved run in DIR (one per commit, as --save writes them), and
    /// write OUT/history.png (Mrays/s against commit, a panel per case, the noise band
    /// shaded) and OUT/HISTORY.md (the last --last runs, each verdict against the one before).
    #[arg(long, value_name = "DIR", conflicts_with_all = ["against", "from", "save"])]
    pub history: Option<PathBuf>,
    /// Rows of the history table (the latest runs).
    #[arg(long, default_value_t = DEFAULT_LAST, requires = "history")]
    pub last: usize,
}

impl PerfArgs {
    /// What the suite runs with: `--quick` picks the quick suite.
    pub fn options(&self) -> PerfOptions {
        PerfOptions {
            suite: if self.quick {
                QUICK_SUITE.into()
            } else {
                self.suite.clone()
            },
            save: self.save.clone(),
            against: self.against.clone(),
            from: self.from.clone(),
            out: self.out.clone(),
            growth: !self.no_growth,
            baseline: match (&self.baseline_bin, &self.baseline_rev) {
                (Some(b), _) => Some(Baseline::Bin(b.clone())),
                (None, Some(r)) => Some(Baseline::Rev(r.clone())),
                (None, None) => None,
            },
            new_bin: self.new_bin.clone(),
            clock: perf::Clock::parse(&self.ab_clock).unwrap_or(perf::Clock::Cpu),
            history: self.history.clone(),
            last: self.last,
        }
    }
}

/// `strahl perf-worker` (hidden): the worker side of an A/B run, driven by
/// `strahl perf --baseline-bin/--baseline-rev` over stdin and stdout (the
/// protocol: [`crate::measure::perf::worker`]).
#[derive(Args, Debug, Clone)]
pub struct WorkerArgs {}

/// Serve the A/B protocol on stdin and stdout.
pub fn run_worker(_: WorkerArgs) -> Result<i32> {
    let stdin = std::io::stdin();
    let stdout = std::io::stdout();
    perf::worker::serve(&mut stdin.lock(), &mut stdout.lock())?;
    Ok(0)
}

/// Run `strahl perf`; 1 when a case regressed.
pub fn run(a: PerfArgs) -> Result<i32> {
    perf::run(a.options())
}
