//! Embree 3 as the reference tracer, built where `cfg(embree)` is set
//! (`build.rs` sets it when it finds `libembree3.so`, unless `STRAHL_EMBREE=0`).
//!
//! [`EmbreeScene`] builds an Embree 3 scene of one triangle geometry from a
//! [`TriangleMesh`](crate::geometry::TriangleMesh) and answers closest-hit
//! ([`EmbreeScene::intersect`]) and any-hit ([`EmbreeScene::occluded`])
//! queries in one of four [`EmbreeMode`]s: one ray at a time, SoA packets of
//! 8 or 16, or a stream of single rays. Embree's primitive IDs are the
//! protocol's triangle numbers and its `u`, `v` are the protocol's
//! barycentrics (`(1-u-v) p0 + u p1 + v p2`), so a [`Hit`](crate::math::Hit)
//! from here compares one to one with the crate's own kernels.
//!
//! # Why hand-written bindings
//!
//! [`sys`] declares the ~30 calls and the structures this module needs by hand,
//! checked against Debian's `libembree-dev` 3.13.5 headers (`rtcore_*.h`), with
//! compile-time size and alignment checks. The crates on crates.io do not fit:
//! `embree` 0.3.8 (and its predecessors `embree-rs`, `sol`) wrap Embree 3 but
//! were last released in 2022, are Rust 2015, bring their own math types and
//! hide the packet/stream calls and the intersection context behind their own
//! abstractions; `embree4-sys`/`embree4-rs` target Embree 4, whose ABI differs
//! (`RTCRayQueryContext`, argument structs); `embree3-sys` runs bindgen (and
//! so needs libclang) at build time. The crate's manifest takes no new
//! dependency for this module; `build.rs` only links `libembree3.so`.
//!
//! # Layout decisions
//!
//! - The vertex buffer is a padded copy of the positions, at the 3-float
//!   (12-byte) stride of `glam::Vec3`, followed by **one extra `f32`** of
//!   padding. Embree reads vertices with 16-byte SSE loads, so the last vertex
//!   must be readable as 16 bytes; this is exactly the over-allocation that
//!   `rtcSetNewGeometryBuffer` performs for a 12-byte-stride vertex buffer
//!   (`(16 - stride % 16) % 16` bytes). The index buffer is a copy of the
//!   mesh's `[u32; 3]` triangles (12-byte stride, `RTC_FORMAT_UINT3`). Both are
//!   shared with Embree (`rtcSetSharedGeometryBuffer`) and owned by the
//!   [`EmbreeScene`], so the mesh need not outlive it.
//! - [`EmbreeScene::memory_bytes`] counts what Embree itself allocates (the
//!   BVH and its primitive blocks) through the device memory-monitor callback;
//!   the shared buffers above are ours and not counted.
//!
//! # Semantics that differ from the protocol
//!
//! - Embree's triangle kernels accept a hit for `tnear < t <= tfar`: `tmin` is
//!   **exclusive**, whereas the protocol's interval `tmin <= t <= tmax` is
//!   inclusive. The two differ only for hits exactly at `tmin`.
//! - Embree requires `tnear >= 0`; a negative `tmin` is passed as `0`, and a
//!   ray with `tmax < 0` is answered "miss" (the protocol would allow hits
//!   behind the origin there; the standard ray sets have none).
//! - Rays that fail [`Ray::is_valid`](crate::math::Ray::is_valid) are
//!   answered "miss" without being handed to Embree (masked out of packets,
//!   made inactive in streams), as every kernel of the crate does.
//! - Triangles with non-finite vertices are skipped by Embree's builder.
//!
//! # Files
//!
//! - [`sys`]: the raw FFI (extern declarations, `#[repr(C)]` structures and
//!   their compile-time layout checks).
//! - `scene`: device and scene creation, the geometry, build options.
//! - `query`: closest hit and any hit, one body per [`EmbreeMode`] for both.
//! - `build`: Embree's own SAH builder (`rtcBuildBVH`) over strahl's
//!   primitive boxes, as a reference tree for strahl's builder
//!   ([`EmbreeBuilder`]).

pub mod sys;

mod build;
mod query;
mod scene;

pub use build::{EmbreeBuilder, EmbreeBvh};
pub use query::{CHUNK, EmbreeBatch, EmbreeMode};
pub use scene::{EmbreeOptions, EmbreeScene, Quality};
