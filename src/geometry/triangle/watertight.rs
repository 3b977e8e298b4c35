//! The watertight test of Woop, Benthin and Wald (2013): the ray sheared to
//! run along +z, 2D edge functions exact in sign (recomputed in f64 when one
//! is exactly zero); leaf blocks keep the exact vertices.

use super::{TriangleTest, ids_of, lane, pad_mask, soa};
use crate::math::packet::Packet8;
use crate::math::{Ray, TravRay};
use glam::Vec3;
use wide::{f32x4, f32x8};

/// The watertight test of Woop, Benthin and Wald (2013).
#[derive(Clone, Copy, Debug, Default)]
pub struct Watertight;

/// Four triangles for [`Watertight`]: the exact vertices (edges derived from
/// rounded vertices would break the shared-edge guarantee).
#[derive(Clone, Copy, Debug)]
#[repr(C, align(16))]
pub struct ExactBlock {
    /// The first corners `p0`: x, y, z, one lane per triangle.
    pub p0: [f32x4; 3],
    /// The second corners `p1`.
    pub p1: [f32x4; 3],
    /// The third corners `p2`.
    pub p2: [f32x4; 3],
    /// The triangle numbers; [`super::NO_PRIM`] for a padding lane.
    pub ids: [u32; 4],
}

/// The scalar watertight test, on corners already translated to the ray origin.
#[inline]
fn watertight_rel(
    r: &WatertightRay,
    a: Vec3,
    b: Vec3,
    c: Vec3,
    tmax: f32,
) -> Option<(f32, f32, f32)> {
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
    type Ray1 = WatertightRay;

    #[inline(always)]
    fn setup(ray: &Ray) -> WatertightRay {
        WatertightRay::new(ray)
    }

    #[inline]
    fn intersect(r: &WatertightRay, p: [Vec3; 3], tmax: f32) -> Option<(f32, f32, f32)> {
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
        r: &WatertightRay,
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
            if let Some((tl, ul, vl)) =
                Self::intersect(&WatertightRay::new(&p.ray(l)), tri, tmax.as_array()[l])
            {
                mask |= 1 << l;
                t.as_mut_array()[l] = tl;
                u.as_mut_array()[l] = ul;
                v.as_mut_array()[l] = vl;
            }
        }
        (mask, t, u, v)
    }
}

/// The watertight test's per-ray setup (Woop, Benthin, Wald 2013): the
/// traversal's, plus the permutation of the axes that makes `kz` the axis
/// of the largest direction component (`kx`, `ky` swapped when it is
/// negative, to keep the winding) and the shear `(d[kx]/d[kz],
/// d[ky]/d[kz], 1/d[kz])`.
#[derive(Clone, Copy, Debug)]
pub struct WatertightRay {
    /// The traversal's setup.
    pub trav: TravRay,
    /// `[kx, ky, kz]`.
    pub k: [usize; 3],
    /// `(Sx, Sy, Sz)`.
    pub shear: Vec3,
}

impl WatertightRay {
    /// The setup of `ray`.
    #[inline]
    pub fn new(ray: &Ray) -> Self {
        let d = ray.dir;
        let a = d.abs();
        let kz = if a.x >= a.y && a.x >= a.z {
            0
        } else if a.y >= a.z {
            1
        } else {
            2
        };
        let mut kx = (kz + 1) % 3;
        let mut ky = (kx + 1) % 3;
        if d[kz] < 0.0 {
            std::mem::swap(&mut kx, &mut ky);
        }
        WatertightRay {
            trav: TravRay::new(ray),
            k: [kx, ky, kz],
            shear: Vec3::new(d[kx] / d[kz], d[ky] / d[kz], 1.0 / d[kz]),
        }
    }
}

impl std::ops::Deref for WatertightRay {
    type Target = TravRay;
    #[inline(always)]
    fn deref(&self) -> &TravRay {
        &self.trav
    }
}
