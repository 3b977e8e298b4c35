//! Acceleration structures: one SAH builder ([`build`]) whose output is a
//! binary BVH ([`bvh2`]), converted to the compact 4-wide BVH ([`bvh`]).
//! [`validate`] checks the invariants of every tree; the tests call it on
//! every tree they build.

pub mod build;
pub mod bvh;
pub mod bvh2;
pub mod clip;
pub mod grid;
pub mod kdtree;
pub mod mailbox;
pub mod registry;
pub mod validate;

pub use build::{Algorithm, BuildOptions};
pub use bvh::{Bvh4, Bvh8};
pub use bvh2::Bvh2;

/// The deepest tree the builders make and the traversal stacks are sized for.
/// The builder switches to index-median splits past [`build::MEDIAN_DEPTH`],
/// which halve the primitive count, so any input stays within this bound.
pub const MAX_DEPTH: usize = 64;
