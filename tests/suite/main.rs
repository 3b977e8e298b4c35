//! strahl's integration tests as one binary (`cargo test --release`).
//!
//! One binary rather than one per file: each test binary links the crate
//! and monomorphises its kernels again, and 21 of them took 6 min of CI's
//! 10 on two cores. A suite is a module here; run one with
//! `cargo test --release --test suite -- edges::` (a name filter).
//! Nothing here sets environment variables or builds rayon's global pool,
//! so the modules share the process safely.

#[macro_use]
mod common;

mod agreement;
mod allocation;
mod bad_input;
mod bench_cli;
mod builder;
mod converge;
mod determinism;
mod distribution;
mod edges;
#[cfg(embree)]
mod embree;
#[cfg(embree)]
mod embree_sets;
mod kdtree_grid;
mod layers;
mod packets;
mod perf;
mod protocol;
mod render;
mod shapes;
mod shard;
mod watertight;
