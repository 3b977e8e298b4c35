//! Ray–triangle tests, scalar and 4 triangles at a time.
//!
//! Two tests, selected as a type parameter so that kernels are monomorphised:
//! - [`Fast`]: Möller–Trumbore (1997), with the edges precomputed in the leaf
//!   blocks. Not watertight: a ray through a shared edge can slip between the
//!   two triangles' rounded edge functions.
//! - [`Watertight`]: Woop, Benthin, Wald (2013). The ray is sheared so that it
//!   runs along +z; the 2D edge functions are then exact in sign (recomputed
//!   in f64 when one is exactly zero), so a ray through a shared edge or vertex
//!   hits at least one of the triangles. Leaf blocks keep the exact vertices.
//!
//! Each test owns its per-ray setup ([`TriangleTest::Ray1`], as Embree's
//! `WoopPrecalculations1`): [`TravRay`] holds only what the node tests
//! need, and the watertight test adds its axis permutation and shear
//! ([`WatertightRay`]). Measured when the shear moved out of `TravRay`
//! (bunny, bvh4 single rays, 2 threads, two interleaved runs): 0.99-1.09x
//! with the fast test, 0.94-1.06x with the watertight one: no change
//! beyond noise (the compiler had already dropped the unused shear from
//! the fast kernels once inlined); the point is the layout.
//!
//! Both are written once over [`crate::math::simd::Real`] for the scalar,
//! block and packet forms (bit-identical answers, fused multiply-adds
//! included), exit early when no lane of a block passes the edge tests and
//! divide for the barycentrics of the kept hit only ([`BlockHits`]).
//!
//! Both return `t, u, v` as the protocol defines them: the hit point is
//! `(1-u-v) p0 + u p1 + v p2`, and a hit counts when `tmin <= t <= tmax`.
//! Both sides of a triangle are hit; a zero-area triangle is never hit and
//! never produces NaN.

mod fast;
mod watertight;

use crate::math::packet::{Packet, PacketLanes};
use crate::math::{Ray, TravRay};
use glam::Vec3;
use wide::f32x4;

pub use fast::{Fast, FastBlock, FastRay};
pub use watertight::{ExactBlock, Watertight, WatertightRay, oct_decode, oct_normal, plane_normal};

/// The id of a padding lane in a block.
pub const NO_PRIM: u32 = u32::MAX;

/// What a ray hits in a leaf block: the lanes hit in `[tmin, tmax]`, their
/// `t`, and the numerators and denominator of their barycentrics, divided
/// only for the hit a kernel keeps ([`BlockHits::uv`]).
#[derive(Clone, Copy, Debug)]
pub struct BlockHits {
    /// Bit `i` set: lane `i` is hit.
    pub mask: u32,
    /// `t` per lane (meaningful where `mask` is set).
    pub t: [f32; 4],
    /// The numerator of `u` per lane.
    pub nu: [f32; 4],
    /// The numerator of `v` per lane.
    pub nv: [f32; 4],
    /// The common denominator per lane.
    pub den: [f32; 4],
}

impl BlockHits {
    /// No lane hit.
    pub const NONE: BlockHits = BlockHits {
        mask: 0,
        t: [0.0; 4],
        nu: [0.0; 4],
        nv: [0.0; 4],
        den: [1.0; 4],
    };

    /// The barycentrics `(u, v)` of lane `i`: the numerators over the
    /// denominator, with the same IEEE result as the scalar and packet
    /// forms of the test. (Divisions, not a product with `1 / den`: a
    /// subnormal `den`, from a tiny direction, overflows its reciprocal.)
    #[inline(always)]
    pub fn uv(&self, i: usize) -> (f32, f32) {
        (self.nu[i] / self.den[i], self.nv[i] / self.den[i])
    }

    /// Record lane `i` as hit at `t` with barycentrics `u`, `v` (already divided).
    #[inline]
    pub fn set(&mut self, i: usize, t: f32, u: f32, v: f32) {
        self.mask |= 1 << i;
        self.t[i] = t;
        self.nu[i] = u;
        self.nv[i] = v;
        self.den[i] = 1.0;
    }
}

/// A triangle test: a scalar form, and a block form over 4 triangles stored
/// in SoA in a BVH leaf.
pub trait TriangleTest: Copy + Send + Sync + Default + 'static {
    /// The name used on the command line and in reports.
    const NAME: &'static str;
    /// Four triangles in SoA, laid out for this test.
    type Block: Copy + Send + Sync + std::fmt::Debug;
    /// The test's per-ray setup, computed once per ray before a traversal
    /// (as Embree's `WoopPrecalculations1`): the traversal's node setup
    /// ([`TravRay`], reached through `Deref`) and whatever the test adds.
    type Ray1: Copy + std::fmt::Debug + std::ops::Deref<Target = TravRay>;

    /// The setup of one ray.
    fn setup(ray: &Ray) -> Self::Ray1;

    /// The setup of lane `l` of a packet, read from the packet's own setup
    /// (no division): bit-identical to `setup(&p.ray(l))`. The packet
    /// kernels' single-ray fallbacks start from it.
    fn setup_lane<V: PacketLanes>(p: &Packet<V>, l: usize) -> Self::Ray1;

    /// Intersect one triangle; `Some((t, u, v))` when `r.tmin <= t <= tmax`.
    fn intersect(r: &Self::Ray1, p: [Vec3; 3], tmax: f32) -> Option<(f32, f32, f32)>;

    /// Pack up to 4 triangles (fewer are padded with lanes that never hit).
    fn make_block(tris: &[([Vec3; 3], u32)]) -> Self::Block;

    /// The triangle ids of a block (`NO_PRIM` for padding).
    fn block_ids(b: &Self::Block) -> &[u32; 4];

    /// The corners of lane `i` of a block.
    fn block_triangle(b: &Self::Block, i: usize) -> [Vec3; 3];

    /// Intersect the 4 triangles of a block: the lanes hit with
    /// `r.tmin <= t <= tmax`, their `t` and their barycentrics' parts.
    /// `EARLY_EXIT`: return as soon as no lane passes the edge tests (the
    /// answer is the same; `false` only to measure the exit).
    fn intersect_block<const EARLY_EXIT: bool>(
        r: &Self::Ray1,
        b: &Self::Block,
        tmax: f32,
    ) -> BlockHits;

    /// Intersect triangle `i` of a block with the rays of a packet of either
    /// width (8 or 16 lanes): the bitmask of the lanes of `active` hit with
    /// `tmin <= t <= tmax`, and per lane `t, u, v`. The arithmetic is the
    /// block form's, lane for lane, so a packet finds bit-identical hits to
    /// a single ray.
    fn intersect_p<V: PacketLanes>(
        p: &Packet<V>,
        b: &Self::Block,
        i: usize,
        tmax: V,
        active: u32,
    ) -> (u32, V, V, V);
}

#[inline]
pub(super) fn lanes(xs: [f32; 4]) -> f32x4 {
    f32x4::new(xs)
}

/// Split up to 4 triangles into SoA coordinate lanes (`comp(tri)` per lane).
pub(super) fn soa(
    tris: &[([Vec3; 3], u32)],
    f: impl Fn(&[Vec3; 3]) -> Vec3,
    pad: Vec3,
) -> [f32x4; 3] {
    let p: [Vec3; 4] = std::array::from_fn(|i| tris.get(i).map(|(t, _)| f(t)).unwrap_or(pad));
    [0, 1, 2].map(|a| lanes([p[0][a], p[1][a], p[2][a], p[3][a]]))
}

pub(super) fn ids_of(tris: &[([Vec3; 3], u32)]) -> [u32; 4] {
    assert!(tris.len() <= 4, "a block holds at most 4 triangles");
    let mut ids = [NO_PRIM; 4];
    for (i, (_, id)) in tris.iter().enumerate() {
        ids[i] = *id;
    }
    ids
}

#[inline]
pub(super) fn pad_mask(ids: &[u32; 4]) -> u32 {
    (ids[0] != NO_PRIM) as u32
        | ((ids[1] != NO_PRIM) as u32) << 1
        | ((ids[2] != NO_PRIM) as u32) << 2
        | ((ids[3] != NO_PRIM) as u32) << 3
}

#[inline]
pub(super) fn lane(v: &[f32x4; 3], i: usize) -> Vec3 {
    Vec3::new(v[0].as_array()[i], v[1].as_array()[i], v[2].as_array()[i])
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::Ray;

    fn tri() -> [Vec3; 3] {
        [
            Vec3::new(0.0, 0.0, 0.0),
            Vec3::new(1.0, 0.0, 0.0),
            Vec3::new(0.0, 1.0, 0.0),
        ]
    }

    fn both(ray: Ray, p: [Vec3; 3]) -> [Option<(f32, f32, f32)>; 4] {
        let (rf, rw) = (Fast::setup(&ray), Watertight::setup(&ray));
        let fb = Fast::make_block(&[(p, 7)]);
        let wb = Watertight::make_block(&[(p, 7)]);
        let blk = |h: BlockHits| (h.mask & 1 != 0).then(|| (h.t[0], h.uv(0).0, h.uv(0).1));
        let f4 = blk(Fast::intersect_block::<true>(&rf, &fb, ray.tmax));
        let w4 = blk(Watertight::intersect_block::<true>(&rw, &wb, ray.tmax));
        [
            Fast::intersect(&rf, p, ray.tmax),
            Watertight::intersect(&rw, p, ray.tmax),
            f4,
            w4,
        ]
    }

    #[test]
    fn hit_gives_protocol_barycentrics() {
        let ray = Ray::new(
            Vec3::new(0.25, 0.5, 1.0),
            Vec3::new(0.0, 0.0, -2.0),
            0.0,
            f32::INFINITY,
        );
        for h in both(ray, tri()) {
            let (t, u, v) = h.expect("hit");
            assert!((t - 0.5).abs() < 1e-6);
            assert!((u - 0.25).abs() < 1e-6, "u is the weight of p1");
            assert!((v - 0.5).abs() < 1e-6, "v is the weight of p2");
        }
        // from below, negative winding: still a hit
        let ray = Ray::new(
            Vec3::new(0.25, 0.5, -1.0),
            Vec3::new(0.0, 0.0, 1.0),
            0.0,
            f32::INFINITY,
        );
        for h in both(ray, tri()) {
            assert!((h.unwrap().0 - 1.0).abs() < 1e-6);
        }
    }

    #[test]
    fn miss_outside_and_clipped() {
        let out = Ray::new(
            Vec3::new(0.75, 0.75, 1.0),
            Vec3::new(0.0, 0.0, -1.0),
            0.0,
            f32::INFINITY,
        );
        assert!(both(out, tri()).iter().all(|h| h.is_none()));
        let short = Ray::new(
            Vec3::new(0.2, 0.2, 1.0),
            Vec3::new(0.0, 0.0, -1.0),
            0.0,
            0.999,
        );
        assert!(both(short, tri()).iter().all(|h| h.is_none()));
        let late = Ray::new(
            Vec3::new(0.2, 0.2, 1.0),
            Vec3::new(0.0, 0.0, -1.0),
            1.001,
            5.0,
        );
        assert!(both(late, tri()).iter().all(|h| h.is_none()));
        // tmin and tmax are inclusive
        let exact = Ray::new(
            Vec3::new(0.2, 0.2, 1.0),
            Vec3::new(0.0, 0.0, -1.0),
            1.0,
            1.0,
        );
        assert!(both(exact, tri()).iter().all(|h| h.is_some()));
    }

    #[test]
    fn parallel_and_in_plane_rays_miss_without_nan() {
        let par = Ray::new(
            Vec3::new(0.2, 0.2, 1.0),
            Vec3::new(1.0, 0.0, 0.0),
            0.0,
            f32::INFINITY,
        );
        assert!(both(par, tri()).iter().all(|h| h.is_none()));
        let inplane = Ray::new(
            Vec3::new(-1.0, 0.2, 0.0),
            Vec3::new(1.0, 0.0, 0.0),
            0.0,
            f32::INFINITY,
        );
        for (t, u, v) in both(inplane, tri()).into_iter().flatten() {
            assert!(t.is_finite() && u.is_finite() && v.is_finite());
        }
    }

    #[test]
    fn origin_on_surface() {
        let ray = Ray::new(
            Vec3::new(0.2, 0.2, 0.0),
            Vec3::new(0.0, 0.0, 1.0),
            0.0,
            f32::INFINITY,
        );
        for h in both(ray, tri()) {
            assert_eq!(h.unwrap().0, 0.0);
        }
        let ray = Ray::new(
            Vec3::new(0.2, 0.2, 0.0),
            Vec3::new(0.0, 0.0, 1.0),
            1e-4,
            f32::INFINITY,
        );
        assert!(both(ray, tri()).iter().all(|h| h.is_none()));
    }

    #[test]
    fn zero_area_triangles_never_hit() {
        let p = Vec3::new(0.3, 0.3, 0.0);
        let degenerate = [
            [p, p, p],
            [
                Vec3::ZERO,
                Vec3::new(1.0, 1.0, 0.0),
                Vec3::new(2.0, 2.0, 0.0),
            ],
            [
                Vec3::ZERO,
                Vec3::new(1.0, 0.0, 0.0),
                Vec3::new(1.0, 0.0, 0.0),
            ],
        ];
        for d in degenerate {
            for dir in [
                Vec3::new(0.0, 0.0, -1.0),
                Vec3::new(1.0, 1.0, 0.0),
                Vec3::new(0.1, -0.3, -1.0),
            ] {
                let ray = Ray::new(Vec3::new(0.3, 0.3, 1.0) - dir, dir, 0.0, f32::INFINITY);
                assert!(both(ray, d).iter().all(|h| h.is_none()), "{d:?} {dir:?}");
            }
        }
    }

    #[test]
    fn watertight_shared_edge_and_vertex() {
        // Two triangles sharing the diagonal of the unit square; rays exactly
        // through the diagonal and through the shared vertex must hit one.
        let a = [
            Vec3::ZERO,
            Vec3::new(1.0, 0.0, 0.0),
            Vec3::new(1.0, 1.0, 0.0),
        ];
        let b = [
            Vec3::ZERO,
            Vec3::new(1.0, 1.0, 0.0),
            Vec3::new(0.0, 1.0, 0.0),
        ];
        for k in 0..=64 {
            let s = k as f32 / 64.0;
            let ray = Ray::new(
                Vec3::new(s, s, 3.0),
                Vec3::new(0.013, -0.007, -1.0),
                0.0,
                f32::INFINITY,
            );
            let r = Watertight::setup(&ray);
            let hit = Watertight::intersect(&r, a, f32::INFINITY).is_some()
                || Watertight::intersect(&r, b, f32::INFINITY).is_some();
            let ray2 = Ray::new(
                Vec3::new(s, s, 3.0),
                Vec3::new(0.0, 0.0, -1.0),
                0.0,
                f32::INFINITY,
            );
            let r2 = Watertight::setup(&ray2);
            let hit2 = Watertight::intersect(&r2, a, f32::INFINITY).is_some()
                && Watertight::intersect(&r2, b, f32::INFINITY).is_some();
            assert!(
                hit2,
                "a ray straight down the shared edge hits both (edge function 0)"
            );
            // The tilted ray meets z = 0 at (s + 0.039, s - 0.021): off the
            // diagonal, so it hits the square exactly when that point is
            // inside it (never within 1e-3 of its border for these s).
            let (x, y) = (s as f64 + 0.039, s as f64 - 0.021);
            let inside = (0.0..=1.0).contains(&x) && (0.0..=1.0).contains(&y);
            assert_eq!(hit, inside, "tilted ray at s = {s}: point ({x}, {y})");
        }
    }

    #[test]
    fn block_padding_never_hits() {
        let ray = Ray::new(
            Vec3::new(0.0, 0.0, 1.0),
            Vec3::new(0.0, 0.0, -1.0),
            0.0,
            f32::INFINITY,
        );
        for exit in [false, true] {
            let rf = Fast::setup(&ray);
            let fb = Fast::make_block(&[]);
            let h = if exit {
                Fast::intersect_block::<true>(&rf, &fb, f32::INFINITY)
            } else {
                Fast::intersect_block::<false>(&rf, &fb, f32::INFINITY)
            };
            assert_eq!(h.mask, 0);
            let rw = Watertight::setup(&ray);
            let wb = Watertight::make_block(&[]);
            let h = if exit {
                Watertight::intersect_block::<true>(&rw, &wb, f32::INFINITY)
            } else {
                Watertight::intersect_block::<false>(&rw, &wb, f32::INFINITY)
            };
            assert_eq!(h.mask, 0);
        }
    }
}
