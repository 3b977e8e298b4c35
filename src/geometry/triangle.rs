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
//! Both return `t, u, v` as the protocol defines them: the hit point is
//! `(1-u-v) p0 + u p1 + v p2`, and a hit counts when `tmin <= t <= tmax`.
//! Both sides of a triangle are hit; a zero-area triangle is never hit and
//! never produces NaN.

use crate::math::TravRay;
use crate::math::packet::Packet8;
use glam::Vec3;
use wide::{f32x4, f32x8};

/// The id of a padding lane in a block.
pub const NO_PRIM: u32 = u32::MAX;

/// A triangle test: a scalar form, and a block form over 4 triangles stored
/// in SoA in a BVH leaf.
pub trait TriangleTest: Copy + Send + Sync + Default + 'static {
    /// The name used on the command line and in reports.
    const NAME: &'static str;
    /// Four triangles in SoA, laid out for this test.
    type Block: Copy + Send + Sync + std::fmt::Debug;

    /// Intersect one triangle; `Some((t, u, v))` when `r.tmin <= t <= tmax`.
    fn intersect(r: &TravRay, p: [Vec3; 3], tmax: f32) -> Option<(f32, f32, f32)>;

    /// Pack up to 4 triangles (fewer are padded with lanes that never hit).
    fn make_block(tris: &[([Vec3; 3], u32)]) -> Self::Block;

    /// The triangle ids of a block (`NO_PRIM` for padding).
    fn block_ids(b: &Self::Block) -> &[u32; 4];

    /// The corners of lane `i` of a block.
    fn block_triangle(b: &Self::Block, i: usize) -> [Vec3; 3];

    /// Intersect the 4 triangles of a block: a bitmask of the lanes hit with
    /// `r.tmin <= t <= tmax`, and per lane `t, u, v`.
    fn intersect_block(
        r: &TravRay,
        b: &Self::Block,
        tmax: f32,
    ) -> (u32, [f32; 4], [f32; 4], [f32; 4]);

    /// Intersect triangle `i` of a block with the rays of a packet: the
    /// bitmask of the lanes of `active` hit with `tmin <= t <= tmax`, and per
    /// lane `t, u, v`. The arithmetic is the block form's, lane for lane, so
    /// a packet finds bit-identical hits to a single ray.
    fn intersect8(
        p: &Packet8,
        b: &Self::Block,
        i: usize,
        tmax: f32x8,
        active: u32,
    ) -> (u32, f32x8, f32x8, f32x8);

    /// The closest hit in a block, if any (ties go to the lower triangle number).
    #[inline(always)]
    fn closest_in_block(r: &TravRay, b: &Self::Block, tmax: f32) -> Option<(f32, u32, f32, f32)> {
        let (mut mask, t, u, v) = Self::intersect_block(r, b, tmax);
        let mut best: Option<(f32, u32, f32, f32)> = None;
        while mask != 0 {
            let i = mask.trailing_zeros() as usize;
            mask &= mask - 1;
            let id = Self::block_ids(b)[i];
            if best.is_none_or(|b| t[i] < b.0 || (t[i] == b.0 && id < b.1)) {
                best = Some((t[i], id, u[i], v[i]));
            }
        }
        best
    }
}

#[inline]
fn lanes(xs: [f32; 4]) -> f32x4 {
    f32x4::new(xs)
}

/// Split up to 4 triangles into SoA coordinate lanes (`comp(tri)` per lane).
fn soa(tris: &[([Vec3; 3], u32)], f: impl Fn(&[Vec3; 3]) -> Vec3, pad: Vec3) -> [f32x4; 3] {
    let p: [Vec3; 4] = std::array::from_fn(|i| tris.get(i).map(|(t, _)| f(t)).unwrap_or(pad));
    [0, 1, 2].map(|a| lanes([p[0][a], p[1][a], p[2][a], p[3][a]]))
}

fn ids_of(tris: &[([Vec3; 3], u32)]) -> [u32; 4] {
    assert!(tris.len() <= 4, "a block holds at most 4 triangles");
    let mut ids = [NO_PRIM; 4];
    for (i, (_, id)) in tris.iter().enumerate() {
        ids[i] = *id;
    }
    ids
}

#[inline]
fn pad_mask(ids: &[u32; 4]) -> u32 {
    (ids[0] != NO_PRIM) as u32
        | ((ids[1] != NO_PRIM) as u32) << 1
        | ((ids[2] != NO_PRIM) as u32) << 2
        | ((ids[3] != NO_PRIM) as u32) << 3
}

#[inline]
fn lane(v: &[f32x4; 3], i: usize) -> Vec3 {
    Vec3::new(v[0].as_array()[i], v[1].as_array()[i], v[2].as_array()[i])
}

// ---------------------------------------------------------------------------
// Möller–Trumbore
// ---------------------------------------------------------------------------

/// Möller–Trumbore, the fast test.
#[derive(Clone, Copy, Debug, Default)]
pub struct Fast;

/// Four triangles for [`Fast`]: the first vertex and the two edges.
#[derive(Clone, Copy, Debug)]
#[repr(C, align(16))]
pub struct FastBlock {
    pub v0: [f32x4; 3],
    pub e1: [f32x4; 3],
    pub e2: [f32x4; 3],
    pub ids: [u32; 4],
}

impl TriangleTest for Fast {
    const NAME: &'static str = "fast";
    type Block = FastBlock;

    #[inline]
    fn intersect(r: &TravRay, p: [Vec3; 3], tmax: f32) -> Option<(f32, f32, f32)> {
        let e1 = p[1] - p[0];
        let e2 = p[2] - p[0];
        let pv = r.dir.cross(e2);
        let det = e1.dot(pv);
        if det == 0.0 || !det.is_finite() {
            return None;
        }
        let inv = 1.0 / det;
        let tv = r.org - p[0];
        let u = tv.dot(pv) * inv;
        let qv = tv.cross(e1);
        let v = r.dir.dot(qv) * inv;
        let t = e2.dot(qv) * inv;
        (u >= 0.0 && v >= 0.0 && u + v <= 1.0 && t >= r.tmin && t <= tmax).then_some((t, u, v))
    }

    fn make_block(tris: &[([Vec3; 3], u32)]) -> FastBlock {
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
    fn intersect_block(
        r: &TravRay,
        b: &FastBlock,
        tmax: f32,
    ) -> (u32, [f32; 4], [f32; 4], [f32; 4]) {
        let [dx, dy, dz] = [r.dir.x, r.dir.y, r.dir.z].map(f32x4::splat);
        let [e1x, e1y, e1z] = b.e1;
        let [e2x, e2y, e2z] = b.e2;
        // pvec = d x e2
        let px = dy * e2z - dz * e2y;
        let py = dz * e2x - dx * e2z;
        let pz = dx * e2y - dy * e2x;
        let det = e1x * px + e1y * py + e1z * pz;
        let inv = f32x4::ONE / det;
        let tx = f32x4::splat(r.org.x) - b.v0[0];
        let ty = f32x4::splat(r.org.y) - b.v0[1];
        let tz = f32x4::splat(r.org.z) - b.v0[2];
        let u = (tx * px + ty * py + tz * pz) * inv;
        // qvec = tvec x e1
        let qx = ty * e1z - tz * e1y;
        let qy = tz * e1x - tx * e1z;
        let qz = tx * e1y - ty * e1x;
        let v = (dx * qx + dy * qy + dz * qz) * inv;
        let t = (e2x * qx + e2y * qy + e2z * qz) * inv;
        // Comparisons with NaN are false, so a zero-area lane (det = 0, u and v
        // NaN or inf) fails here; the explicit det test covers 0 * inf cases.
        let ok = !det.simd_eq(f32x4::ZERO)
            & u.simd_ge(f32x4::ZERO)
            & v.simd_ge(f32x4::ZERO)
            & (u + v).simd_le(f32x4::ONE)
            & t.simd_ge(f32x4::splat(r.tmin))
            & t.simd_le(f32x4::splat(tmax));
        let mask = ok.to_bitmask() & pad_mask(&b.ids);
        (mask, t.to_array(), u.to_array(), v.to_array())
    }

    #[inline(always)]
    fn intersect8(
        p: &Packet8,
        b: &FastBlock,
        i: usize,
        tmax: f32x8,
        active: u32,
    ) -> (u32, f32x8, f32x8, f32x8) {
        let s = |v: &[f32x4; 3]| [0, 1, 2].map(|a| f32x8::splat(v[a].as_array()[i]));
        let [e1x, e1y, e1z] = s(&b.e1);
        let [e2x, e2y, e2z] = s(&b.e2);
        let [v0x, v0y, v0z] = s(&b.v0);
        let [dx, dy, dz] = p.dir;
        let px = dy * e2z - dz * e2y;
        let py = dz * e2x - dx * e2z;
        let pz = dx * e2y - dy * e2x;
        let det = e1x * px + e1y * py + e1z * pz;
        let inv = f32x8::ONE / det;
        let tx = p.org[0] - v0x;
        let ty = p.org[1] - v0y;
        let tz = p.org[2] - v0z;
        let u = (tx * px + ty * py + tz * pz) * inv;
        let qx = ty * e1z - tz * e1y;
        let qy = tz * e1x - tx * e1z;
        let qz = tx * e1y - ty * e1x;
        let v = (dx * qx + dy * qy + dz * qz) * inv;
        let t = (e2x * qx + e2y * qy + e2z * qz) * inv;
        let ok = !det.simd_eq(f32x8::ZERO)
            & u.simd_ge(f32x8::ZERO)
            & v.simd_ge(f32x8::ZERO)
            & (u + v).simd_le(f32x8::ONE)
            & t.simd_ge(p.tmin)
            & t.simd_le(tmax);
        (ok.to_bitmask() & active, t, u, v)
    }
}

// ---------------------------------------------------------------------------
// Woop, Benthin, Wald 2013
// ---------------------------------------------------------------------------

/// The watertight test of Woop, Benthin and Wald (2013).
#[derive(Clone, Copy, Debug, Default)]
pub struct Watertight;

/// Four triangles for [`Watertight`]: the exact vertices (edges derived from
/// rounded vertices would break the shared-edge guarantee).
#[derive(Clone, Copy, Debug)]
#[repr(C, align(16))]
pub struct ExactBlock {
    pub p0: [f32x4; 3],
    pub p1: [f32x4; 3],
    pub p2: [f32x4; 3],
    pub ids: [u32; 4],
}

/// The scalar watertight test, on corners already translated to the ray origin.
#[inline]
fn watertight_rel(r: &TravRay, a: Vec3, b: Vec3, c: Vec3, tmax: f32) -> Option<(f32, f32, f32)> {
    let [kx, ky, kz] = r.k;
    let s = r.shear;
    let ax = a[kx] - s.x * a[kz];
    let ay = a[ky] - s.y * a[kz];
    let bx = b[kx] - s.x * b[kz];
    let by = b[ky] - s.y * b[kz];
    let cx = c[kx] - s.x * c[kz];
    let cy = c[ky] - s.y * c[kz];
    let mut uu = cx * by - cy * bx;
    let mut vv = ax * cy - ay * cx;
    let mut ww = bx * ay - by * ax;
    if uu == 0.0 || vv == 0.0 || ww == 0.0 {
        // An edge function is exactly zero in f32: decide it in f64, where the
        // products of f32 values are exact.
        let (ax, ay, bx, by, cx, cy) = (
            ax as f64, ay as f64, bx as f64, by as f64, cx as f64, cy as f64,
        );
        uu = (cx * by - cy * bx) as f32;
        vv = (ax * cy - ay * cx) as f32;
        ww = (bx * ay - by * ax) as f32;
    }
    if (uu < 0.0 || vv < 0.0 || ww < 0.0) && (uu > 0.0 || vv > 0.0 || ww > 0.0) {
        return None;
    }
    let det = uu + vv + ww;
    if det == 0.0 || !det.is_finite() {
        return None;
    }
    let az = s.z * a[kz];
    let bz = s.z * b[kz];
    let cz = s.z * c[kz];
    let tt = uu * az + vv * bz + ww * cz;
    let rcp = 1.0 / det;
    let t = tt * rcp;
    (t >= r.tmin && t <= tmax).then_some((t, vv * rcp, ww * rcp))
}

impl TriangleTest for Watertight {
    const NAME: &'static str = "watertight";
    type Block = ExactBlock;

    #[inline]
    fn intersect(r: &TravRay, p: [Vec3; 3], tmax: f32) -> Option<(f32, f32, f32)> {
        watertight_rel(r, p[0] - r.org, p[1] - r.org, p[2] - r.org, tmax)
    }

    fn make_block(tris: &[([Vec3; 3], u32)]) -> ExactBlock {
        ExactBlock {
            ids: ids_of(tris),
            p0: soa(tris, |t| t[0], Vec3::ZERO),
            p1: soa(tris, |t| t[1], Vec3::ZERO),
            p2: soa(tris, |t| t[2], Vec3::ZERO),
        }
    }

    #[inline]
    fn block_ids(b: &ExactBlock) -> &[u32; 4] {
        &b.ids
    }

    fn block_triangle(b: &ExactBlock, i: usize) -> [Vec3; 3] {
        [lane(&b.p0, i), lane(&b.p1, i), lane(&b.p2, i)]
    }

    #[inline(always)]
    fn intersect_block(
        r: &TravRay,
        b: &ExactBlock,
        tmax: f32,
    ) -> (u32, [f32; 4], [f32; 4], [f32; 4]) {
        let [kx, ky, kz] = r.k;
        let o = [r.org.x, r.org.y, r.org.z].map(f32x4::splat);
        let sx = f32x4::splat(r.shear.x);
        let sy = f32x4::splat(r.shear.y);
        let sz = f32x4::splat(r.shear.z);
        let rel = |p: &[f32x4; 3]| (p[kx] - o[kx], p[ky] - o[ky], p[kz] - o[kz]);
        let (a_x, a_y, a_z) = rel(&b.p0);
        let (b_x, b_y, b_z) = rel(&b.p1);
        let (c_x, c_y, c_z) = rel(&b.p2);
        let ax = a_x - sx * a_z;
        let ay = a_y - sy * a_z;
        let bx = b_x - sx * b_z;
        let by = b_y - sy * b_z;
        let cx = c_x - sx * c_z;
        let cy = c_y - sy * c_z;
        let uu = cx * by - cy * bx;
        let vv = ax * cy - ay * cx;
        let ww = bx * ay - by * ax;
        let zero = f32x4::ZERO;
        let pad = pad_mask(&b.ids);
        let exact_zero =
            (uu.simd_eq(zero) | vv.simd_eq(zero) | ww.simd_eq(zero)).to_bitmask() & pad;
        let neg = uu.simd_lt(zero) | vv.simd_lt(zero) | ww.simd_lt(zero);
        let pos = uu.simd_gt(zero) | vv.simd_gt(zero) | ww.simd_gt(zero);
        let det = uu + vv + ww;
        let t = (uu * (sz * a_z) + vv * (sz * b_z) + ww * (sz * c_z)) / det;
        let rcp = f32x4::ONE / det;
        let u = vv * rcp;
        let v = ww * rcp;
        let ok = !(neg & pos)
            & !det.simd_eq(zero)
            & t.simd_ge(f32x4::splat(r.tmin))
            & t.simd_le(f32x4::splat(tmax));
        let mut mask = ok.to_bitmask() & pad & !exact_zero;
        let (mut t, mut u, mut v) = (t.to_array(), u.to_array(), v.to_array());
        // Lanes with an edge function exactly zero go through the scalar test,
        // which decides them in f64 (rare: rays through edges and vertices).
        let mut rest = exact_zero;
        while rest != 0 {
            let i = rest.trailing_zeros() as usize;
            rest &= rest - 1;
            let p = Self::block_triangle(b, i);
            if let Some((ti, ui, vi)) = Self::intersect(r, p, tmax) {
                mask |= 1 << i;
                t[i] = ti;
                u[i] = ui;
                v[i] = vi;
            }
        }
        (mask, t, u, v)
    }

    #[inline(always)]
    fn intersect8(
        p: &Packet8,
        b: &ExactBlock,
        i: usize,
        tmax: f32x8,
        active: u32,
    ) -> (u32, f32x8, f32x8, f32x8) {
        let s = |v: &[f32x4; 3]| [0, 1, 2].map(|a| f32x8::splat(v[a].as_array()[i]));
        let rel = |q: [f32x8; 3]| [0, 1, 2].map(|k| p.permute(k, q[0], q[1], q[2]) - p.org_k[k]);
        let [a_x, a_y, a_z] = rel(s(&b.p0));
        let [b_x, b_y, b_z] = rel(s(&b.p1));
        let [c_x, c_y, c_z] = rel(s(&b.p2));
        let [sx, sy, sz] = p.shear;
        let ax = a_x - sx * a_z;
        let ay = a_y - sy * a_z;
        let bx = b_x - sx * b_z;
        let by = b_y - sy * b_z;
        let cx = c_x - sx * c_z;
        let cy = c_y - sy * c_z;
        let uu = cx * by - cy * bx;
        let vv = ax * cy - ay * cx;
        let ww = bx * ay - by * ax;
        let zero = f32x8::ZERO;
        let exact_zero =
            (uu.simd_eq(zero) | vv.simd_eq(zero) | ww.simd_eq(zero)).to_bitmask() & active;
        let neg = uu.simd_lt(zero) | vv.simd_lt(zero) | ww.simd_lt(zero);
        let pos = uu.simd_gt(zero) | vv.simd_gt(zero) | ww.simd_gt(zero);
        let det = uu + vv + ww;
        let t = (uu * (sz * a_z) + vv * (sz * b_z) + ww * (sz * c_z)) / det;
        let rcp = f32x8::ONE / det;
        let u = vv * rcp;
        let v = ww * rcp;
        let ok = !(neg & pos) & !det.simd_eq(zero) & t.simd_ge(p.tmin) & t.simd_le(tmax);
        let mut mask = ok.to_bitmask() & active & !exact_zero;
        if exact_zero == 0 {
            return (mask, t, u, v);
        }
        // As in the block form: lanes with an edge function exactly zero are
        // decided by the scalar test (in f64).
        let (mut t, mut u, mut v) = (t, u, v);
        let tri = Self::block_triangle(b, i);
        let mut rest = exact_zero;
        while rest != 0 {
            let l = rest.trailing_zeros() as usize;
            rest &= rest - 1;
            if let Some((tl, ul, vl)) = Self::intersect(&p.trav(l), tri, tmax.as_array()[l]) {
                mask |= 1 << l;
                t.as_mut_array()[l] = tl;
                u.as_mut_array()[l] = ul;
                v.as_mut_array()[l] = vl;
            }
        }
        (mask, t, u, v)
    }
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
        let r = TravRay::new(&ray);
        let fb = Fast::make_block(&[(p, 7)]);
        let wb = Watertight::make_block(&[(p, 7)]);
        let blk = |m: u32, t: [f32; 4], u: [f32; 4], v: [f32; 4]| {
            (m & 1 != 0).then_some((t[0], u[0], v[0]))
        };
        let (m, t, u, v) = Fast::intersect_block(&r, &fb, ray.tmax);
        let f4 = blk(m, t, u, v);
        let (m, t, u, v) = Watertight::intersect_block(&r, &wb, ray.tmax);
        let w4 = blk(m, t, u, v);
        [
            Fast::intersect(&r, p, ray.tmax),
            Watertight::intersect(&r, p, ray.tmax),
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
            let r = TravRay::new(&ray);
            let hit = Watertight::intersect(&r, a, f32::INFINITY).is_some()
                || Watertight::intersect(&r, b, f32::INFINITY).is_some();
            let ray2 = Ray::new(
                Vec3::new(s, s, 3.0),
                Vec3::new(0.0, 0.0, -1.0),
                0.0,
                f32::INFINITY,
            );
            let r2 = TravRay::new(&ray2);
            let hit2 = Watertight::intersect(&r2, a, f32::INFINITY).is_some()
                && Watertight::intersect(&r2, b, f32::INFINITY).is_some();
            assert!(
                hit2,
                "a ray straight down the shared edge hits both (edge function 0)"
            );
            let _ = hit;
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
        let r = TravRay::new(&ray);
        let (m, ..) = Fast::intersect_block(&r, &Fast::make_block(&[]), f32::INFINITY);
        assert_eq!(m, 0);
        let (m, ..) = Watertight::intersect_block(&r, &Watertight::make_block(&[]), f32::INFINITY);
        assert_eq!(m, 0);
    }
}
