//! The watertight test of Woop, Benthin and Wald (2013): the ray sheared to
//! run along +z, 2D edge functions exact in sign (recomputed in f64 when one
//! is exactly zero); leaf blocks keep the exact vertices and the unit
//! normal, from which `t` comes (the plane equation: accurate on needles,
//! where the paper's barycentric `t` is not). Early exit when no lane
//! passes the edge tests; the barycentrics' divisions deferred to the hit
//! that is kept. The arithmetic is written once (generic over [`Real`]) for
//! the scalar test, the 4-lane block and the 8-lane packet.

use super::{BlockHits, TriangleTest, ids_of, lane, pad_mask, soa};
use crate::math::packet::{Packet, PacketLanes};
use crate::math::simd::{Real, dot3};
use crate::math::{Ray, TravRay};
use glam::{DVec3, Vec3};
use wide::f32x4;

/// The watertight test of Woop, Benthin and Wald (2013).
#[derive(Clone, Copy, Debug, Default)]
pub struct Watertight;

/// Four triangles for [`Watertight`]: the exact vertices (edges derived from
/// rounded vertices would break the shared-edge guarantee) and the unit
/// geometric normal, computed in f64 and rounded once (for `t`).
#[derive(Clone, Copy, Debug)]
#[repr(C, align(16))]
pub struct ExactBlock {
    /// The first corners `p0`: x, y, z, one lane per triangle.
    pub p0: [f32x4; 3],
    /// The second corners `p1`.
    pub p1: [f32x4; 3],
    /// The third corners `p2`.
    pub p2: [f32x4; 3],
    /// The unit normals `(p1 - p0) × (p2 - p0)`, from f64 ([`unit_normal`]).
    pub n: [f32x4; 3],
    /// The triangle numbers; [`super::NO_PRIM`] for a padding lane.
    pub ids: [u32; 4],
}

/// The unit normal `(p1 - p0) × (p2 - p0) / |...|`, computed in f64 (the
/// differences of f32 corners are exact there) and rounded to f32 once, so
/// that it is accurate to an f32 rounding per component even for a needle
/// of a triangle, whose f32 cross product of two nearly parallel edges
/// would lose most of its digits. Zero for a zero-area triangle.
pub fn unit_normal(p: [Vec3; 3]) -> Vec3 {
    let (a, b, c) = (p[0].as_dvec3(), p[1].as_dvec3(), p[2].as_dvec3());
    let n: DVec3 = (b - a).cross(c - a);
    let l = n.length();
    if l > 0.0 && l.is_finite() {
        (n / l).as_vec3()
    } else {
        Vec3::ZERO
    }
}

/// The sheared 2D corners and the edge functions `(U, V, W)` of the
/// corners relative to the ray origin (`rel[i][axis]`, original axes),
/// for any [`Real`]: the shear as a fused multiply-add per coordinate (one
/// value per corner, the same in every triangle that shares it, so shared
/// edges keep their exact sign symmetry), the edge functions without
/// fusion (a fused `a b - c d` is not antisymmetric under swapping the
/// corners, which watertightness needs).
#[inline(always)]
fn edge_functions<R: Real>(
    rel: [[R; 3]; 3],
    perm: impl Fn(&[R; 3], usize) -> R,
    shear: [R; 2],
) -> [R; 3] {
    let [sx, sy] = shear;
    let xy = |q: &[R; 3]| {
        let z = perm(q, 2);
        ((-sx).fmadd(z, perm(q, 0)), (-sy).fmadd(z, perm(q, 1)))
    };
    let (ax, ay) = xy(&rel[0]);
    let (bx, by) = xy(&rel[1]);
    let (cx, cy) = xy(&rel[2]);
    [cx * by - cy * bx, ax * cy - ay * cx, bx * ay - by * ax]
}

/// `t` from the plane: `(n · (p0 - o)) / (n · d)`, with the accurate unit
/// normal. Its relative error is bounded by a few roundings over the
/// cosine of the ray's angle to the plane, whatever the triangle's shape
/// (tests/suite/edges.rs states and checks the bound on needles and fans), where
/// the sheared-barycentric `t` of the 2013 paper loses digits in
/// proportion to how thin the triangle is.
#[inline(always)]
fn plane_t<R: Real>(n: [R; 3], rel0: [R; 3], d: [R; 3]) -> (R, R) {
    let den = dot3(n, d);
    (dot3(n, rel0) / den, den)
}

/// The scalar watertight test.
#[inline]
fn watertight_scalar(r: &WatertightRay, p: [Vec3; 3], tmax: f32) -> Option<(f32, f32, f32)> {
    let o = r.org;
    let rel = [p[0] - o, p[1] - o, p[2] - o].map(|v| v.to_array());
    let k = r.k;
    let [mut uu, mut vv, mut ww] = edge_functions(rel, |q, i| q[k[i]], [r.shear.x, r.shear.y]);
    if uu == 0.0 || vv == 0.0 || ww == 0.0 {
        // An edge function is exactly zero in f32: decide it in f64, where the
        // products of f32 values are exact.
        let xy = |q: &[f32; 3]| {
            let z = q[k[2]];
            (
                (-r.shear.x).fmadd(z, q[k[0]]) as f64,
                (-r.shear.y).fmadd(z, q[k[1]]) as f64,
            )
        };
        let (ax, ay) = xy(&rel[0]);
        let (bx, by) = xy(&rel[1]);
        let (cx, cy) = xy(&rel[2]);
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
    let (t, den) = plane_t(unit_normal(p).to_array(), rel[0], r.dir.to_array());
    (den != 0.0 && den.is_finite() && t.is_finite() && t >= r.tmin && t <= tmax)
        .then(|| (t, vv / det, ww / det))
}

impl TriangleTest for Watertight {
    const NAME: &'static str = "watertight";
    type Block = ExactBlock;
    type Ray1 = WatertightRay;

    #[inline(always)]
    fn setup(ray: &Ray) -> WatertightRay {
        WatertightRay::new(ray)
    }

    #[inline(always)]
    fn setup_lane<V: PacketLanes>(p: &Packet<V>, l: usize) -> WatertightRay {
        let (k, shear) = p.shear_lane(l);
        WatertightRay {
            trav: p.trav(l),
            k,
            shear,
        }
    }

    #[inline]
    fn intersect(r: &WatertightRay, p: [Vec3; 3], tmax: f32) -> Option<(f32, f32, f32)> {
        watertight_scalar(r, p, tmax)
    }

    fn make_block(tris: &[([Vec3; 3], u32)]) -> ExactBlock {
        ExactBlock {
            ids: ids_of(tris),
            p0: soa(tris, |t| t[0], Vec3::ZERO),
            p1: soa(tris, |t| t[1], Vec3::ZERO),
            p2: soa(tris, |t| t[2], Vec3::ZERO),
            n: soa(tris, |t| unit_normal(*t), Vec3::ZERO),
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
    fn intersect_block<const EARLY_EXIT: bool>(
        r: &WatertightRay,
        b: &ExactBlock,
        tmax: f32,
    ) -> BlockHits {
        let k = r.k;
        let o = [r.org.x, r.org.y, r.org.z].map(f32x4::splat);
        let rel = |p: &[f32x4; 3]| [p[0] - o[0], p[1] - o[1], p[2] - o[2]];
        let rel = [rel(&b.p0), rel(&b.p1), rel(&b.p2)];
        let shear = [f32x4::splat(r.shear.x), f32x4::splat(r.shear.y)];
        let [uu, vv, ww] = edge_functions(rel, |q, i| q[k[i]], shear);
        let zero = f32x4::ZERO;
        let pad = pad_mask(&b.ids);
        let exact_zero =
            (uu.simd_eq(zero) | vv.simd_eq(zero) | ww.simd_eq(zero)).to_bitmask() & pad;
        let neg = uu.simd_lt(zero) | vv.simd_lt(zero) | ww.simd_lt(zero);
        let pos = uu.simd_gt(zero) | vv.simd_gt(zero) | ww.simd_gt(zero);
        let det = uu + vv + ww;
        let inside =
            (!(neg & pos) & !det.simd_eq(zero) & det.is_finite()).to_bitmask() & pad & !exact_zero;
        if EARLY_EXIT && inside | exact_zero == 0 {
            return BlockHits::NONE;
        }
        let d = [r.dir.x, r.dir.y, r.dir.z].map(f32x4::splat);
        let (t, den) = plane_t(b.n, rel[0], d);
        let ok = !den.simd_eq(zero)
            & den.is_finite()
            & t.is_finite()
            & t.simd_ge(f32x4::splat(r.tmin))
            & t.simd_le(f32x4::splat(tmax));
        let mut h = BlockHits {
            mask: ok.to_bitmask() & inside,
            t: t.to_array(),
            nu: vv.to_array(),
            nv: ww.to_array(),
            den: det.to_array(),
        };
        // Lanes with an edge function exactly zero go through the scalar test,
        // which decides them in f64 (rare: rays through edges and vertices).
        let mut rest = exact_zero;
        while rest != 0 {
            let i = rest.trailing_zeros() as usize;
            rest &= rest - 1;
            let p = Self::block_triangle(b, i);
            if let Some((ti, ui, vi)) = Self::intersect(r, p, tmax) {
                h.set(i, ti, ui, vi);
            }
        }
        h
    }

    #[inline(always)]
    fn intersect_p<V: PacketLanes>(
        p: &Packet<V>,
        b: &ExactBlock,
        i: usize,
        tmax: V,
        active: u32,
    ) -> (u32, V, V, V) {
        let s = |v: &[f32x4; 3]| [0, 1, 2].map(|a| V::splat(v[a].as_array()[i]));
        let rel = |q: [V; 3]| [0, 1, 2].map(|a| q[a] - p.org[a]);
        let rel0 = rel(s(&b.p0));
        let [sx, sy, _] = p.shear;
        let [uu, vv, ww] = match p.k_uniform {
            // one permutation for the packet: the corners permuted as scalars
            // (the same values as the lanes' blends below, bit for bit)
            Some(k) => {
                let sk = |v: &[f32x4; 3]| {
                    [0, 1, 2].map(|j| V::splat(v[k[j]].as_array()[i]) - p.org_k[j])
                };
                edge_functions([sk(&b.p0), sk(&b.p1), sk(&b.p2)], |q, j| q[j], [sx, sy])
            }
            None => {
                let rel = [rel0, rel(s(&b.p1)), rel(s(&b.p2))];
                edge_functions(rel, |q, k| p.permute(k, q[0], q[1], q[2]), [sx, sy])
            }
        };
        let zero = V::ZERO;
        let exact_zero =
            (uu.simd_eq(zero) | vv.simd_eq(zero) | ww.simd_eq(zero)).to_bitmask() & active;
        let neg = uu.simd_lt(zero) | vv.simd_lt(zero) | ww.simd_lt(zero);
        let pos = uu.simd_gt(zero) | vv.simd_gt(zero) | ww.simd_gt(zero);
        let det = uu + vv + ww;
        let inside = (!(neg & pos) & !det.simd_eq(zero) & det.is_finite()).to_bitmask()
            & active
            & !exact_zero;
        if inside | exact_zero == 0 {
            // no lane inside or on an edge: no division at all
            return (0, zero, zero, zero);
        }
        let (t, den) = plane_t(s(&b.n), rel0, p.dir);
        let ok = !den.simd_eq(zero)
            & den.is_finite()
            & t.is_finite()
            & t.simd_ge(p.tmin)
            & t.simd_le(tmax);
        let mut mask = ok.to_bitmask() & inside;
        if mask | exact_zero == 0 {
            // the barycentrics' divisions only for a packet that hits
            return (0, t, zero, zero);
        }
        let (mut t, mut u, mut v) = (t, vv / det, ww / det);
        if exact_zero == 0 {
            return (mask, t, u, v);
        }
        // As in the block form: lanes with an edge function exactly zero are
        // decided by the scalar test (in f64).
        let tri = Self::block_triangle(b, i);
        let mut rest = exact_zero;
        while rest != 0 {
            let l = rest.trailing_zeros() as usize;
            rest &= rest - 1;
            if let Some((tl, ul, vl)) =
                Self::intersect(&WatertightRay::new(&p.ray(l)), tri, tmax.lanes()[l])
            {
                mask |= 1 << l;
                t.lanes_mut()[l] = tl;
                u.lanes_mut()[l] = ul;
                v.lanes_mut()[l] = vl;
            }
        }
        (mask, t, u, v)
    }
}

/// The watertight test's per-ray setup (Woop, Benthin, Wald 2013): the
/// traversal's, plus the permutation of the axes that makes `kz` the axis
/// of the largest direction component (`kx`, `ky` swapped when it is
/// negative, to keep the winding) and the shear `(d[kx] / d[kz],
/// d[ky] / d[kz], 1 / d[kz])`, computed as products with the traversal's
/// `1 / d[kz]` (three divisions per ray in all, not six).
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
        let trav = TravRay::new(ray);
        // 1 / d[kz] is the traversal's inverse direction: no new division.
        let sz = trav.inv_dir[kz];
        WatertightRay {
            trav,
            k: [kx, ky, kz],
            shear: Vec3::new(d[kx] * sz, d[ky] * sz, sz),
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
