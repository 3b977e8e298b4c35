//! Where secondary rays start: the hit point pushed off the surface along
//! the geometric normal by an amount that scales with the point's magnitude
//! (Wächter and Binder, "A Fast and Robust Method for Avoiding
//! Self-Intersection", *Ray Tracing Gems* (2019), ch. 6).
//!
//! Each coordinate is moved by a fixed number of units in the last place
//! (`256 * n` ulps, as an integer offset of its bit pattern), so the offset
//! grows with the coordinate exactly as the rounding error of the computed
//! hit point does; near the origin, where ulps vanish, a small fixed
//! offset (`n / 65536`) is used instead. No ray needs a `tmin` epsilon: the
//! offset rays start at `tmin = 0`.

use glam::Vec3;

/// Below this magnitude a coordinate gets the fixed offset.
pub const ORIGIN: f32 = 1.0 / 32.0;
/// The fixed offset near the origin, per unit of normal.
pub const FLOAT_SCALE: f32 = 1.0 / 65536.0;
/// The integer (ulp) offset per unit of normal.
pub const INT_SCALE: f32 = 256.0;

/// `p` moved off the surface to the side of `n` (the geometric normal on
/// the side the new ray leaves to; need not be unit length, but should be
/// about unit length for the offsets above).
#[inline]
pub fn offset_ray_origin(p: Vec3, n: Vec3) -> Vec3 {
    let mut out = [0f32; 3];
    for a in 0..3 {
        out[a] = offset_coord(p[a], n[a]);
    }
    Vec3::from(out)
}

#[inline(always)]
fn offset_coord(p: f32, n: f32) -> f32 {
    if p.abs() < ORIGIN {
        return p + FLOAT_SCALE * n;
    }
    // Truncated towards zero, as the paper's int conversion.
    let of = (INT_SCALE * n) as i32;
    let bits = p.to_bits() as i32;
    // Moving the bit pattern away from zero grows the magnitude: towards +n
    // for a positive coordinate, so subtract for a negative one.
    let moved = if p < 0.0 {
        bits.wrapping_sub(of)
    } else {
        bits.wrapping_add(of)
    };
    f32::from_bits(moved as u32)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn moves_to_the_normal_side_by_ulps() {
        let n = Vec3::new(0.0, 0.0, 1.0);
        for z in [1e5f32, -1e5, 3.0, -3.0, 0.0, 1e-3, -1e-3] {
            let p = Vec3::new(10.0, -10.0, z);
            let q = offset_ray_origin(p, n);
            assert!(q.z > p.z, "{z}: {} !> {}", q.z, p.z);
            assert_eq!(q.x, p.x);
            assert_eq!(q.y, p.y);
            let q = offset_ray_origin(p, -n);
            assert!(q.z < p.z, "{z}");
        }
        // 256 ulps at 1e5 (ulp 2^-7).
        let q = offset_ray_origin(Vec3::splat(1e5), Vec3::Z);
        assert_eq!(q.z - 1e5, 256.0 / 128.0);
    }
}
