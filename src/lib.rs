//! # strahl
//!
//! A data-oriented SIMD ray tracer: SAH-built BVHs (binary, 4- and 8-wide),
//! a kd-tree and grids; single-ray, 8-wide packet and stream kernels for
//! closest-hit and any-hit queries; a Whitted and distribution ray tracer on
//! wavefronts; and the tools that measure it against Embree ray by ray.
//!
//! ## Data flow
//!
//! ```text
//!  mesh ──> build ──> structure ──> kernels ──> wavefronts ──> renderer
//!  io::obj  accel::   accel::bvh,   trace,      trace::stream   render
//!  geometry build     kdtree, grid  accel::*                     │
//!                        │                                       v
//!                        └──────> measure (bench, perf, converge) ──> cli
//! ```
//!
//! ## Layers
//!
//! Each module may use only modules of its own layer or a lower one
//! (tests/suite/layers.rs reads every `crate::` path against this table and fails
//! on an upward import or an import cycle between sibling modules):
//!
//! | layer | modules | what |
//! |---|---|---|
//! | 0 | `error`, `names` | the error type; named choices (`--accel bvh4`) without clap |
//! | 1 | `math` | rays and their traversal setup, boxes, SIMD lanes, 8-ray packets, the one random generator |
//! | 2 | `geometry` | triangle meshes, procedural meshes, and each primitive's intersection test (triangle: fast and watertight; sphere, plane, box) |
//! | 3 | `trace` | the `Intersector` trait every structure implements, the parallel drivers, the stream (batches, sorting, wavefronts), brute force |
//! | 4 | `io` | OBJ, the protocol's ray/hit/occlusion files and ray sets, images, atomic writes |
//! | 5 | `accel` | builders (binned SAH, sweep, medians), binary BVH, wide BVH, kd-tree, grids, validation, the registry of structures |
//! | 6 | `embree` | Embree 3 through a hand-written FFI (where it is installed: `cfg(embree)`) |
//! | 7 | `scene` | the scene data model, its settings, features and limits, the TOML loader |
//! | 8 | `render` | camera, sampling, filters, lights, shading, film, the scene tracer, the integrators |
//! | 9 | `measure` | mesh specs, statistics, tables, machine info, plots, `bench`, `tradeoff`, `converge`, `perf` |
//! | 10 | `cli` | the command line: one file per subcommand; every clap type lives here |
//!
//! ## Where to start
//!
//! - [`accel::registry`]: build any structure for either triangle test and
//!   trace ray sets through it in any mode.
//! - [`trace::Intersector`]: the kernel interface (`trace1`, `trace8`, one
//!   body per query with `const ANY_HIT`).
//! - [`render`]: `strahl render` from a scene file to an image.
//! - [`measure`]: what `strahl bench`, `perf` and `converge` report.

#![warn(missing_docs)]

pub mod accel;
pub mod cli;
#[cfg(embree)]
pub mod embree;
pub mod error;
pub mod geometry;
pub mod io;
pub mod math;
pub mod measure;
pub mod names;
pub mod render;
pub mod scene;
pub mod trace;

pub use error::{Error, Result};
