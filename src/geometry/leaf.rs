//! The leaf test of the wide BVH's kernels, as a parameter: what a kernel
//! asks of the primitives in its leaves (Embree's `Intersector` of a
//! primitive type, `kernels/geometry/*_intersector.h`).
//!
//! A leaf is a run of blocks of up to 4 primitives in SoA, laid out for the
//! test. The kernels (src/accel/bvh/traverse.rs and packet.rs) need a
//! per-ray setup ([`LeafTest::Ray1`], which carries the node test's
//! [`TravRay`]), a block form for one ray ([`LeafTest::intersect_block`]:
//! the 4 primitives of a block at once) and a packet form
//! ([`LeafTest::intersect8`]: one primitive of a block against 8 rays),
//! bit-identical to each other. A hit is `t` and two numbers that the
//! kernel carries to the final [`crate::math::Hit`]'s `u` and `v` (a
//! triangle's barycentrics, divided only for the hit kept; a sphere's
//! far-root flag), from which the surface (the normal) is computed once,
//! for the final hit.
//!
//! Implemented by every [`TriangleTest`] (the blanket impl below forwards
//! to it, so the triangle kernels are the same code as before) and by the
//! analytic primitives' tests [`crate::geometry::sphere::SphereTest`] and
//! [`crate::geometry::aabox::BoxTest`], which also implement
//! [`ShapeLeaf`]: how their blocks are packed and checked, and their scalar
//! test, the oracle.

use super::triangle::TriangleTest;
pub use super::triangle::{BlockHits, NO_PRIM};
use crate::math::packet::{Packet, Packet8, Packet16, PacketLanes};
use crate::math::{Aabb, Hit, Ray, TravRay};
use glam::Vec3;
use wide::{f32x8, f32x16};

/// A leaf test: per-ray setup, a block form and a packet form of one
/// primitive type's intersection, for the wide BVH's kernels.
pub trait LeafTest: Copy + Send + Sync + Default + 'static {
    /// The name used on the command line and in reports.
    const NAME: &'static str;
    /// Up to 4 primitives in SoA, laid out for this test.
    type Block: Copy + Send + Sync + std::fmt::Debug;
    /// The test's per-ray setup, computed once per ray before a traversal:
    /// the traversal's node setup ([`TravRay`], reached through `Deref`)
    /// and whatever the test adds.
    type Ray1: Copy + std::fmt::Debug + std::ops::Deref<Target = TravRay>;

    /// The setup of one ray.
    fn setup(ray: &Ray) -> Self::Ray1;

    /// The setup of lane `l` of a packet, read from the packet's own setup
    /// (no division): bit-identical to `setup(&p.ray(l))`.
    fn setup_lane(p: &Packet8, l: usize) -> Self::Ray1;

    /// The primitive ids of a block ([`NO_PRIM`] for padding; padding
    /// lanes come last).
    fn block_ids(b: &Self::Block) -> &[u32; 4];

    /// The primitives of a block against one ray: the lanes hit with
    /// `r.tmin <= t <= tmax`, their `t` and the parts of their `u`, `v`
    /// ([`BlockHits::uv`]). `EARLY_EXIT`: return as soon as no lane can hit
    /// (the answer is the same).
    fn intersect_block<const EARLY_EXIT: bool>(
        r: &Self::Ray1,
        b: &Self::Block,
        tmax: f32,
    ) -> BlockHits;

    /// Primitive `i` of a block against the rays of a packet: the lanes of
    /// `active` hit with `tmin <= t <= tmax`, and per lane `t, u, v`, lane
    /// for lane the block form's answer.
    fn intersect8(
        p: &Packet8,
        b: &Self::Block,
        i: usize,
        tmax: f32x8,
        active: u32,
    ) -> (u32, f32x8, f32x8, f32x8);

    /// The closest hit in a block, if any (ties go to the lower id).
    #[inline(always)]
    fn closest_in_block<const EARLY_EXIT: bool>(
        r: &Self::Ray1,
        b: &Self::Block,
        tmax: f32,
    ) -> Option<(f32, u32, f32, f32)> {
        let h = Self::intersect_block::<EARLY_EXIT>(r, b, tmax);
        let mut mask = h.mask;
        if mask == 0 {
            return None;
        }
        let ids = Self::block_ids(b);
        let mut best = mask.trailing_zeros() as usize;
        mask &= mask - 1;
        while mask != 0 {
            let i = mask.trailing_zeros() as usize;
            mask &= mask - 1;
            if h.t[i] < h.t[best] || (h.t[i] == h.t[best] && ids[i] < ids[best]) {
                best = i;
            }
        }
        let (u, v) = h.uv(best);
        Some((h.t[best], ids[best], u, v))
    }
}

/// Every triangle test is a leaf test: the same functions.
impl<T: TriangleTest> LeafTest for T {
    const NAME: &'static str = <T as TriangleTest>::NAME;
    type Block = <T as TriangleTest>::Block;
    type Ray1 = <T as TriangleTest>::Ray1;

    #[inline(always)]
    fn setup(ray: &Ray) -> Self::Ray1 {
        <T as TriangleTest>::setup(ray)
    }

    #[inline(always)]
    fn setup_lane(p: &Packet8, l: usize) -> Self::Ray1 {
        <T as TriangleTest>::setup_lane(p, l)
    }

    #[inline(always)]
    fn block_ids(b: &Self::Block) -> &[u32; 4] {
        <T as TriangleTest>::block_ids(b)
    }

    #[inline(always)]
    fn intersect_block<const EARLY_EXIT: bool>(
        r: &Self::Ray1,
        b: &Self::Block,
        tmax: f32,
    ) -> BlockHits {
        <T as TriangleTest>::intersect_block::<EARLY_EXIT>(r, b, tmax)
    }

    #[inline(always)]
    fn intersect8(
        p: &Packet8,
        b: &Self::Block,
        i: usize,
        tmax: f32x8,
        active: u32,
    ) -> (u32, f32x8, f32x8, f32x8) {
        <T as TriangleTest>::intersect_p(p, b, i, tmax, active)
    }

    // `closest_in_block`: the trait's one body, over the block test above.
}

/// A leaf test at a packet width `V` (`f32x8` or `f32x16`): what the wide
/// BVH's packet kernel, written once for both widths, asks of its leaves.
/// Every leaf test has the 8-wide form (its [`LeafTest`] methods); the
/// triangle tests, whose packet arithmetic is generic, the 16-wide form
/// too (the 16-wide packets are an option of the triangle kernels).
pub trait PacketLeaf<V: PacketLanes>: LeafTest {
    /// [`LeafTest::setup_lane`] at this width.
    fn setup_lane_p(p: &Packet<V>, l: usize) -> Self::Ray1;
    /// [`LeafTest::intersect8`] at this width.
    fn intersect_p(
        p: &Packet<V>,
        b: &Self::Block,
        i: usize,
        tmax: V,
        active: u32,
    ) -> (u32, V, V, V);
}

impl<T: LeafTest> PacketLeaf<f32x8> for T {
    #[inline(always)]
    fn setup_lane_p(p: &Packet8, l: usize) -> Self::Ray1 {
        <T as LeafTest>::setup_lane(p, l)
    }
    #[inline(always)]
    fn intersect_p(
        p: &Packet8,
        b: &Self::Block,
        i: usize,
        tmax: f32x8,
        active: u32,
    ) -> (u32, f32x8, f32x8, f32x8) {
        <T as LeafTest>::intersect8(p, b, i, tmax, active)
    }
}

impl<T: TriangleTest> PacketLeaf<f32x16> for T {
    #[inline(always)]
    fn setup_lane_p(p: &Packet16, l: usize) -> Self::Ray1 {
        <T as TriangleTest>::setup_lane(p, l)
    }
    #[inline(always)]
    fn intersect_p(
        p: &Packet16,
        b: &Self::Block,
        i: usize,
        tmax: f32x16,
        active: u32,
    ) -> (u32, f32x16, f32x16, f32x16) {
        <T as TriangleTest>::intersect_p(p, b, i, tmax, active)
    }
}

/// A leaf test over an analytic primitive (sphere, box): how its blocks are
/// packed and read back, its bounding box, its scalar test (the oracle the
/// block and packet forms are held to) and the normal of a final hit.
pub trait ShapeLeaf: LeafTest {
    /// The primitive.
    type Prim: Copy + Send + Sync + PartialEq + std::fmt::Debug;

    /// The box the BVH is built over.
    fn bounds(p: &Self::Prim) -> Aabb;

    /// Pack up to 4 primitives with their ids (fewer are padded with lanes
    /// that never hit).
    fn make_block(prims: &[(Self::Prim, u32)]) -> Self::Block;

    /// Lane `i` of a block, as the primitive it was packed from, up to what
    /// the test ignores (a sphere's radius comes back as `|r|`): packing
    /// it again gives the same lane.
    fn block_prim(b: &Self::Block, i: usize) -> Self::Prim;

    /// The scalar test: the closest hit with `ray.tmin <= t <= tmax` and the
    /// `u` the leaf tests report for it (a sphere's far-root flag).
    fn intersect_prim(p: &Self::Prim, ray: &Ray, tmax: f32) -> Option<(f32, f32)>;

    /// The unit outward normal of the final hit `h` of `ray` on `p` (as the
    /// leaf test reported it: `h.t`, `h.u`).
    fn normal(p: &Self::Prim, ray: &Ray, h: &Hit) -> Vec3;
}
