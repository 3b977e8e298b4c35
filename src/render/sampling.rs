//! Sample positions. With one sample a pixel is sampled at its centre; with
//! `n` samples at the points of the Hammersley set of `n` points
//! (`((i + 1/2) / n, radical inverse of i in base 2)`), deterministic, so
//! the image does not depend on the thread count or the tile order. The
//! next issue's random samplers (jittered, for area lights, lens, time)
//! plug in here.

use glam::Vec2;

/// The base-2 radical inverse of `i` (its bits mirrored after the point).
#[inline]
pub fn radical_inverse2(i: u32) -> f32 {
    (i.reverse_bits() as f64 / 4294967296.0) as f32
}

/// The offset within the pixel of sample `i` of `n`, in `[0, 1)²`.
#[inline]
pub fn pixel_sample(i: u32, n: u32) -> Vec2 {
    if n <= 1 {
        return Vec2::splat(0.5);
    }
    let x = (i as f32 + 0.5) / n as f32;
    let y = radical_inverse2(i) + 0.5 / n as f32;
    Vec2::new(x, y - y.floor())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hammersley_points_are_in_the_pixel() {
        assert_eq!(pixel_sample(0, 1), Vec2::splat(0.5));
        assert_eq!(radical_inverse2(1), 0.5);
        assert_eq!(radical_inverse2(2), 0.25);
        for n in [2, 3, 16, 100] {
            for i in 0..n {
                let s = pixel_sample(i, n);
                assert!(s.x > 0.0 && s.x < 1.0 && s.y >= 0.0 && s.y < 1.0, "{s}");
            }
        }
    }
}
