//! Acceleration structures: one SAH builder ([`build`]) whose output is a
//! binary BVH ([`bvh2`]), converted to the compact 4-wide BVH ([`bvh4`]).
//! [`validate`] checks the invariants of every tree; the tests call it on
//! every tree they build.

pub mod build;
pub mod bvh2;
pub mod bvh4;
pub mod grid;
pub mod kdtree;
pub mod validate;

pub use build::{Algorithm, BuildOptions};
pub use bvh2::Bvh2;
pub use bvh4::{Bvh4, Bvh8};

/// The deepest tree the builders make and the traversal stacks are sized for.
/// The builder switches to index-median splits past [`build::MEDIAN_DEPTH`],
/// which halve the primitive count, so any input stays within this bound.
pub const MAX_DEPTH: usize = 64;
