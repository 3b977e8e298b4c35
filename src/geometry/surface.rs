//! What the analytic primitives (sphere, plane, axis-aligned box) share:
//! the hit record and the 8-wide rays' validity and packing.

use crate::math::Ray;
use glam::Vec3;
use wide::f32x8;

/// A ray–surface hit: the ray parameter and the unit geometric normal at the
/// hit point (outward for closed surfaces, as stored for planes).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SurfaceHit {
    /// The ray parameter of the hit, in `[tmin, tmax]`, in units of the ray's `dir`.
    pub t: f32,
    /// The unit geometric normal at the hit point.
    pub normal: Vec3,
}

/// The lanes of 8 SoA rays that [`Ray::is_valid`] accepts: finite origin and
/// direction, a non-zero direction, an interval `tmin <= tmax` (so neither
/// is NaN). The primitives' 8-wide tests miss every other lane, as their
/// scalar forms miss every other ray.
#[inline]
pub fn valid8(org: [f32x8; 3], dir: [f32x8; 3], tmin: f32x8, tmax: f32x8) -> f32x8 {
    let zero = f32x8::ZERO;
    let dir_zero = dir[0].simd_eq(zero) & dir[1].simd_eq(zero) & dir[2].simd_eq(zero);
    org[0].is_finite()
        & org[1].is_finite()
        & org[2].is_finite()
        & dir[0].is_finite()
        & dir[1].is_finite()
        & dir[2].is_finite()
        & !dir_zero
        & tmin.simd_le(tmax)
}

/// Pack up to 8 rays into SoA lanes: origins, directions, `tmin`, `tmax`.
/// Missing lanes get an empty interval (`tmin = +inf`, `tmax = -inf`), so no
/// primitive test reports them.
pub fn pack8(rays: &[Ray]) -> ([f32x8; 3], [f32x8; 3], f32x8, f32x8) {
    let mut o = [[0.0f32; 8]; 3];
    let mut d = [[0.0f32; 8]; 3];
    let mut tmin = [f32::INFINITY; 8];
    let mut tmax = [f32::NEG_INFINITY; 8];
    for (i, r) in rays.iter().take(8).enumerate() {
        for a in 0..3 {
            o[a][i] = r.org[a];
            d[a][i] = r.dir[a];
        }
        tmin[i] = r.tmin;
        tmax[i] = r.tmax;
    }
    (
        o.map(f32x8::new),
        d.map(f32x8::new),
        f32x8::new(tmin),
        f32x8::new(tmax),
    )
}
