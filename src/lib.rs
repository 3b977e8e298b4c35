//! # strahl
//!
//! A data-oriented SIMD ray tracer. Data flows one way:
//!
//! ```text
//!  load ──> build ──> trace ──> report / output
//!  OBJ      accel     kernels   hits, Mrays/s, images
//! ```
//!
//! - [`io`] reads OBJ meshes (numbering triangles as the benchmark protocol
//!   says) and the protocol's ray, hit and occlusion files, and makes the four
//!   standard ray sets.
//! - [`accel`] builds one binary BVH with the surface area heuristic
//!   ([`accel::build`]) and converts it to the compact 4-wide BVH
//!   ([`accel::bvh4`]).
//! - [`trace`] holds the kernels: single-ray closest-hit and any-hit (one body,
//!   `const ANY_HIT: bool`), and the brute-force oracle.
//! - [`geometry`] holds the primitives' intersection tests, each monomorphised
//!   into the kernels as a type parameter.

pub mod accel;
pub mod cli;
pub mod error;
pub mod geometry;
pub mod io;
pub mod math;
pub mod measure;
pub mod names;
pub mod render;
pub mod scene;
pub mod trace;

#[cfg(embree)]
pub mod embree;

pub use error::{Error, Result};
