//! Möller–Trumbore (1997), the fast test: the edges precomputed in the leaf
//! blocks; not watertight (a ray through a shared edge can slip between the
//! two triangles' rounded edge functions).

use super::{TriangleTest, ids_of, lane, pad_mask, soa};
use crate::math::packet::Packet8;
use crate::math::{Ray, TravRay};
use glam::Vec3;
use wide::{f32x4, f32x8};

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

impl TriangleTest for Fast {
    const NAME: &'static str = "fast";
    type Block = FastBlock;
    type Ray1 = FastRay;

    #[inline(always)]
    fn setup(ray: &Ray) -> FastRay {
        FastRay(TravRay::new(ray))
    }

    #[inline]
    fn intersect(r: &FastRay, p: [Vec3; 3], tmax: f32) -> Option<(f32, f32, f32)> {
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
        r: &FastRay,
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
