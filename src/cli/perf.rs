//! `strahl perf`: the performance regression suite's command line; the
//! suite itself is [`crate::measure::perf`].

use crate::Result;
use crate::measure::perf::{self, DEFAULT_OUT, DEFAULT_SUITE, PerfOptions, QUICK_SUITE};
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
        }
    }
}

/// Run `strahl perf`; 1 when a case regressed.
pub fn run(a: PerfArgs) -> Result<i32> {
    perf::run(a.options())
}
