//! Measuring: mesh specs, statistics and tables, machine information, the
//! one plotting stack, and the tools built on them (`strahl bench`,
//! `--tradeoffs`, `strahl converge`, `strahl perf`).

pub mod bench;
pub mod converge;
pub mod perf;
pub mod plot;
pub mod stats;
pub mod tradeoff;

pub use stats::{Stats, Table, cpu_model, isa, time};
