//! Measuring: mesh specs, statistics and tables, machine information, the
//! one plotting stack, and the tools built on them (`strahl bench`,
//! `--tradeoffs`, `strahl converge`, `strahl perf`).
//!
//! This layer sits below the command line: `cli` parses the
//! arguments and hands these modules plain option structs
//! ([`perf::PerfOptions`], [`converge::ConvergeOptions`],
//! [`tradeoff::TradeoffOptions`], ...); nothing here depends on clap.

pub mod bench;
pub mod converge;
pub mod machine;
pub mod mesh;
pub mod perf;
pub mod plot;
pub mod simdclock;
pub mod stats;
pub mod tradeoff;

pub use machine::{cpu_model, isa, load_average, wait_idle};
pub use stats::{Band, Stats, Table, quantile, time};
