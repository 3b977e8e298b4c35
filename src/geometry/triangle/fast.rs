//! Möller–Trumbore (1997), the fast test, in the form of Embree's
//! `MoellerTrumboreIntersector`: the first corner and both edges in the
//! leaf blocks, the geometric normal `n = e1 × e2` computed in the test
//! (one cross product, rounded as the scalar test rounds it); not
//! watertight (a ray through a shared edge can slip between the two
//! triangles' rounded edge functions). A block is 160 bytes (Embree's
//! `Triangle4`: 176 with its geometry ids).
//!
//! The normal was stored in the blocks before (208 bytes, 52 per
//! triangle: the bunny's bvh4 68.2 bytes per triangle against Embree's
//! 66.9, now 55.4). Measured against that layout (2026-12-22, AMD EPYC,
//! bvh8, 2 threads, alternated runs of the two binaries): bunny single and
//! packet rays equal or faster on every set (wall clock, noisy: primary
//! packets 48.9 -> 54.0 Mrays/s in the closer pair); dragon per
//! CPU-second within 2 % on every set and mode (primary single 9.17 /
//! 9.16, shadow packets 5.60 / 5.68, random single 2.99 / 2.76 and 2.49 /
//! 2.77). The cross product costs what loading it cost.
//!
//! With `c = p0 - o` and `r = c × d`: `den = n · d`, `U = e2 · r`,
//! `V = -(e1 · r)`, `T = n · c`; the ray hits when `U`, `V` and `den - U - V`
//! have the sign of `den` (tested without a division; a non-finite `den`,
//! from an infinite direction, is a miss, and so is a `t` that overflows,
//! from a tiny one), and then `t = T /
//! den`, `u = U / den`, `v = V / den`. An early exit
//! when no lane passes the edge tests (measured: it does not pay in the
//! single-ray kernel, which runs the blocks to their end), one division
//! for `t` and the barycentrics' divisions only for a hit. (Not a product
//! with `1 / den`: a subnormal `den`, from a tiny direction, overflows the
//! reciprocal; tests/suite/kdtree_grid.rs's tiny-direction ray caught it.) The arithmetic
//! is written once ([`edges`], generic over [`Real`]) for the scalar test,
//! the 4-lane block and the packet (8 or 16 lanes), so all agree bit for bit.
//!
//! **Dead end** (2026-12-22, AMD EPYC with AVX2, bunny, bvh8, 2 threads, 7
//! passes, alternated runs against the build before): Embree's
//! division-free reach test as a gate before the division — skip `T / den`
//! when no lane inside the edges has `T` (sign-adjusted by `den`) within
//! `|den| (tmax + 4 eps |tmax|)`, floored at `f32::MIN_POSITIVE`, a
//! conservative bound, so the decisions stayed the scalar test's (a unit
//! test held every hit at `tmax = t` and one float either side, scales
//! 1e-19 to 1e18; without the slack it failed). Single rays primary -1 %,
//! shadow -7 %, diffuse -8 %, random -4 %; packets shadow -13 %, diffuse
//! -6 %. As with the early exit after the edge tests, the branch costs more
//! than the division it saves: blocks are often partly hit.

use super::{BlockHits, TriangleTest, ids_of, lane, pad_mask, soa};
use crate::math::packet::{Packet, PacketLanes};
use crate::math::simd::{Real, cross3, dot3};
use crate::math::{Ray, TravRay};
use glam::Vec3;
use wide::f32x4;

/// Möller–Trumbore, the fast test.
#[derive(Clone, Copy, Debug, Default)]
pub struct Fast;

/// Four triangles for [`Fast`]: the first vertex and the two edges.
#[derive(Clone, Copy, Debug)]
#[repr(C, align(16))]
pub struct FastBlock {
    /// The first corners `p0`: x, y, z, one lane per triangle.
    pub v0: [f32x4; 3],
    /// The first edges `p1 - p0`.
    pub e1: [f32x4; 3],
    /// The second edges `p2 - p0`.
    pub e2: [f32x4; 3],
    /// The triangle numbers; [`super::NO_PRIM`] for a padding lane.
    pub ids: [u32; 4],
}

/// The edge part of the test: `(c, den, U, V)`.
#[inline(always)]
fn edges<R: Real>(
    o: [R; 3],
    d: [R; 3],
    v0: [R; 3],
    e1: [R; 3],
    e2: [R; 3],
    n: [R; 3],
) -> ([R; 3], R, R, R) {
    let c = [v0[0] - o[0], v0[1] - o[1], v0[2] - o[2]];
    let r = cross3(c, d);
    let den = dot3(n, d);
    let u = dot3(e2, r);
    let v = -dot3(e1, r);
    (c, den, u, v)
}

/// The corners' edges (as the blocks store them) and the normal (as the
/// block and packet tests compute it).
#[inline(always)]
fn frame(p: [Vec3; 3]) -> ([f32; 3], [f32; 3], [f32; 3]) {
    let e1 = (p[1] - p[0]).to_array();
    let e2 = (p[2] - p[0]).to_array();
    (e1, e2, cross3(e1, e2))
}

impl TriangleTest for Fast {
    const NAME: &'static str = "fast";
    type Block = FastBlock;
    type Ray1 = FastRay;

    #[inline(always)]
    fn setup(ray: &Ray) -> FastRay {
        FastRay(TravRay::new(ray))
    }

    #[inline(always)]
    fn setup_lane<V: PacketLanes>(p: &Packet<V>, l: usize) -> FastRay {
        FastRay(p.trav(l))
    }

    #[inline]
    fn intersect(r: &FastRay, p: [Vec3; 3], tmax: f32) -> Option<(f32, f32, f32)> {
        let (e1, e2, n) = frame(p);
        let (c, den, u, v) = edges(
            r.org.to_array(),
            r.dir.to_array(),
            p[0].to_array(),
            e1,
            e2,
            n,
        );
        let s = u + v;
        let inside = den.is_finite()
            && ((den > 0.0 && u >= 0.0 && v >= 0.0 && s <= den)
                || (den < 0.0 && u <= 0.0 && v <= 0.0 && s >= den));
        if !inside {
            return None;
        }
        let t = dot3(n, c) / den;
        (t >= r.tmin && t <= tmax && t.is_finite()).then(|| (t, u / den, v / den))
    }

    fn make_block(tris: &[([Vec3; 3], u32)]) -> FastBlock {
        // The edges as [`frame`] computes them; padding lanes are 0.
        FastBlock {
            ids: ids_of(tris),
            v0: soa(tris, |t| t[0], Vec3::ZERO),
            e1: soa(tris, |t| t[1] - t[0], Vec3::ZERO),
            e2: soa(tris, |t| t[2] - t[0], Vec3::ZERO),
        }
    }

    #[inline]
    fn block_ids(b: &FastBlock) -> &[u32; 4] {
        &b.ids
    }

    fn block_triangle(b: &FastBlock, i: usize) -> [Vec3; 3] {
        let v0 = lane(&b.v0, i);
        [v0, v0 + lane(&b.e1, i), v0 + lane(&b.e2, i)]
    }

    #[inline(always)]
    fn intersect_block<const EARLY_EXIT: bool>(r: &FastRay, b: &FastBlock, tmax: f32) -> BlockHits {
        let o = [r.org.x, r.org.y, r.org.z].map(f32x4::splat);
        let d = [r.dir.x, r.dir.y, r.dir.z].map(f32x4::splat);
        let n = cross3(b.e1, b.e2);
        let (c, den, u, v) = edges(o, d, b.v0, b.e1, b.e2, n);
        let zero = f32x4::ZERO;
        let s = u + v;
        let pos = den.simd_gt(zero) & u.simd_ge(zero) & v.simd_ge(zero) & s.simd_le(den);
        let neg = den.simd_lt(zero) & u.simd_le(zero) & v.simd_le(zero) & s.simd_ge(den);
        let inside = ((pos | neg) & den.is_finite()).to_bitmask() & pad_mask(&b.ids);
        if EARLY_EXIT && inside == 0 {
            return BlockHits::NONE;
        }
        let t = dot3(n, c) / den;
        let ok = t.simd_ge(f32x4::splat(r.tmin)) & t.simd_le(f32x4::splat(tmax)) & t.is_finite();
        BlockHits {
            mask: ok.to_bitmask() & inside,
            t: t.to_array(),
            nu: u.to_array(),
            nv: v.to_array(),
            den: den.to_array(),
        }
    }

    #[inline(always)]
    fn intersect_p<V: PacketLanes>(
        p: &Packet<V>,
        b: &FastBlock,
        i: usize,
        tmax: V,
        active: u32,
    ) -> (u32, V, V, V) {
        let l = |v: &[f32x4; 3]| [0, 1, 2].map(|a| v[a].as_array()[i]);
        let (e1, e2) = (l(&b.e1), l(&b.e2));
        let n = cross3(e1, e2).map(V::splat);
        let s = |v: [f32; 3]| v.map(V::splat);
        let (c, den, u, v) = edges(p.org, p.dir, s(l(&b.v0)), s(e1), s(e2), n);
        let zero = V::ZERO;
        let sum = u + v;
        let pos = den.simd_gt(zero) & u.simd_ge(zero) & v.simd_ge(zero) & sum.simd_le(den);
        let neg = den.simd_lt(zero) & u.simd_le(zero) & v.simd_le(zero) & sum.simd_ge(den);
        let inside = ((pos | neg) & den.is_finite()).to_bitmask() & active;
        let t = dot3(n, c) / den;
        let ok = t.simd_ge(p.tmin) & t.simd_le(tmax) & t.is_finite();
        let mask = ok.to_bitmask() & inside;
        if mask == 0 {
            // the barycentrics' divisions only for a packet that hits
            return (0, t, zero, zero);
        }
        (mask, t, u / den, v / den)
    }
}

/// Möller–Trumbore's per-ray setup: none beyond the traversal's.
#[derive(Clone, Copy, Debug)]
pub struct FastRay(pub TravRay);

impl std::ops::Deref for FastRay {
    type Target = TravRay;
    #[inline(always)]
    fn deref(&self) -> &TravRay {
        &self.0
    }
}
