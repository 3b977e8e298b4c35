//! The watertight test of Woop, Benthin and Wald (2013): the ray sheared to
//! run along +z, 2D edge functions exact in sign (recomputed in f64 when one
//! is exactly zero); leaf blocks keep the exact vertices and the normal in
//! octahedral form (two floats, from f64), from which `t` comes (the plane
//! equation: accurate on needles, where the paper's barycentric `t` is
//! not). A block is 192 bytes (Embree's `Triangle4v`: 176 with its geometry
//! ids; the unit normal as three floats made it 208); measured against the
//! 208-byte block (2026-12-22, AMD EPYC, bvh8, 2 threads, per CPU-second,
//! alternated runs): bunny -1 to -2 % on primary and shadow rays (the
//! decode), diffuse and random equal; dragon within 1 % on every set.
//! Early exit when no lane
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
    /// The normals `(p1 - p0) × (p2 - p0)` in octahedral form ([`oct_normal`]:
    /// `u`, `v`), from f64: 8 bytes per triangle where the unit vector took 12.
    pub oct: [f32x4; 2],
    /// The triangle numbers; [`super::NO_PRIM`] for a padding lane.
    pub ids: [u32; 4],
}

/// The normal `(p1 - p0) × (p2 - p0)` in octahedral form (Meyer et al.
/// 2010), as the leaf blocks store it: the direction divided by its L1
/// norm, `(u, v) = (nx, ny) / (|nx| + |ny| + |nz|)`, the lower hemisphere
/// folded over the diagonals, computed in f64 (the differences of f32
/// corners are exact there) and rounded to f32 once. Two floats instead of
/// three: the plane's `t` does not need a unit normal, only its direction,
/// which [`oct_decode`] returns to within about 1.5 f32 roundings per
/// component (of a vector of L1 norm 1), even for a needle of a triangle,
/// whose f32 cross product of two nearly parallel edges would lose most of
/// its digits. `[NaN, NaN]` for a zero-area triangle (no plane: every `t`
/// from it is NaN, a miss).
pub fn oct_normal(p: [Vec3; 3]) -> [f32; 2] {
    let (a, b, c) = (p[0].as_dvec3(), p[1].as_dvec3(), p[2].as_dvec3());
    let n: DVec3 = (b - a).cross(c - a);
    let l1 = n.x.abs() + n.y.abs() + n.z.abs();
    if !(l1 > 0.0 && l1.is_finite()) {
        return [f32::NAN; 2];
    }
    let (u, v) = (n.x / l1, n.y / l1);
    let (u, v) = if n.z < 0.0 {
        ((1.0 - v.abs()).copysign(u), (1.0 - u.abs()).copysign(v))
    } else {
        (u, v)
    };
    [u as f32, v as f32]
}

/// The plane normal of an octahedral `(u, v)`: `(u, v, 1 - |u| - |v|)`, the
/// lower hemisphere unfolded; not of unit length (its L1 norm is 1).
/// The same operations as [`oct_decode4`], so the scalar test and the blocks
/// agree bit for bit.
#[inline(always)]
pub fn oct_decode([u, v]: [f32; 2]) -> [f32; 3] {
    let (au, av) = (u.abs(), v.abs());
    let w = (1.0 - au) - av;
    if w < 0.0 {
        [(1.0 - av).copysign(u), (1.0 - au).copysign(v), w]
    } else {
        [u, v, w]
    }
}

/// [`oct_decode`] for four triangles.
#[inline(always)]
fn oct_decode4([u, v]: [f32x4; 2]) -> [f32x4; 3] {
    let one = f32x4::ONE;
    let sign = f32x4::splat(-0.0);
    let (au, av) = (u.abs(), v.abs());
    let w = (one - au) - av;
    let below = w.simd_lt(f32x4::ZERO);
    let x = ((one - av) & !sign) | (u & sign);
    let y = ((one - au) & !sign) | (v & sign);
    [below.select(x, u), below.select(y, v), w]
}

/// The plane normal the watertight test uses for `t`: the octahedral
/// normal, decoded.
pub fn plane_normal(p: [Vec3; 3]) -> [f32; 3] {
    oct_decode(oct_normal(p))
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

/// `t` from the plane: `(n · (p0 - o)) / (n · d)`, with the accurate
/// (decoded octahedral) normal. Its relative error is bounded by a few roundings over the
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
    let (t, den) = plane_t(plane_normal(p), rel[0], r.dir.to_array());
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
            oct: {
                let o: [[f32; 2]; 4] =
                    std::array::from_fn(|i| tris.get(i).map_or([0.0; 2], |(t, _)| oct_normal(*t)));
                [0, 1].map(|a| f32x4::new([o[0][a], o[1][a], o[2][a], o[3][a]]))
            },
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
        let (t, den) = plane_t(oct_decode4(b.oct), rel[0], d);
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
        let n = oct_decode([b.oct[0].as_array()[i], b.oct[1].as_array()[i]]);
        let (t, den) = plane_t(n.map(V::splat), rel0, p.dir);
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

#[cfg(test)]
mod oct_tests {
    use super::*;
    use crate::math::rng::SplitMix64;

    fn corners(rng: &mut SplitMix64) -> [Vec3; 3] {
        let c = |rng: &mut SplitMix64| {
            let s = 10f32.powi((rng.next_f32() * 8.0) as i32 - 4);
            Vec3::new(
                rng.next_f32() - 0.5,
                rng.next_f32() - 0.5,
                rng.next_f32() - 0.5,
            ) * s
        };
        let a = c(rng);
        // needles too: the third corner close to the line of the first two
        let b = a + c(rng);
        let t = rng.next_f32();
        let e = 10f32.powi(-((rng.next_f32() * 7.0) as i32));
        [a, b, a + (b - a) * t + c(rng) * e]
    }

    /// The decoded normal's direction is within 6 u of the f64 one (what
    /// tests/suite/edges.rs's bound on `t` assumes), on both hemispheres and
    /// on needles; the four-lane decode equals the scalar one bit for bit.
    #[test]
    fn octahedral_normals_are_accurate_and_decode_alike() {
        let mut rng = SplitMix64::new(11);
        let u = f64::from(f32::EPSILON) / 2.0;
        let mut worst = 0f64;
        for _ in 0..20_000 {
            let p = corners(&mut rng);
            let (a, b, c) = (p[0].as_dvec3(), p[1].as_dvec3(), p[2].as_dvec3());
            let exact = (b - a).cross(c - a);
            if exact.length() == 0.0 {
                assert!(oct_normal(p)[0].is_nan());
                continue;
            }
            let o = oct_normal(p);
            let n = oct_decode(o);
            let nd = DVec3::new(n[0] as f64, n[1] as f64, n[2] as f64);
            // the error of the direction: the component of the decoded
            // vector off the exact line, and the length's error along it
            // do not matter for t; compare after scaling to L1 norm 1
            let m = exact / (exact.x.abs() + exact.y.abs() + exact.z.abs());
            let rel = (nd - m).length() / m.length();
            worst = worst.max(rel / u);
            let four = oct_decode4([f32x4::splat(o[0]), f32x4::splat(o[1])]);
            for k in 0..3 {
                assert_eq!(four[k].as_array()[0].to_bits(), n[k].to_bits(), "{p:?}");
            }
        }
        eprintln!("octahedral normals: worst direction error {worst:.2} u");
        assert!(worst <= 6.0, "worst relative error {worst} u");
        assert!(worst > 0.5, "the check saw no rounding at all ({worst} u)");
        // both hemispheres and the equator decode to the right signs
        for n in [
            Vec3::X,
            -Vec3::X,
            Vec3::Y,
            -Vec3::Y,
            Vec3::Z,
            -Vec3::Z,
            Vec3::new(1.0, -2.0, -3.0),
        ] {
            let n = n.normalize();
            let t1 = n.any_orthonormal_vector();
            let t2 = n.cross(t1);
            let d = oct_decode(oct_normal([Vec3::ZERO, t1, t2]));
            let d = Vec3::from(d).normalize();
            assert!((d - n).length() < 1e-6, "{n} -> {d}");
        }
    }
}
