//! Small math types: rays, boxes, intervals.

pub mod aabb;
pub mod packet;
pub mod ray;
pub mod rng;
pub mod simd;

pub use aabb::Aabb;
pub use ray::{Hit, Ray, TravRay};

/// The bits of `x` made monotone as an unsigned integer: negative values
/// flipped, the sign bit set on the others, so that integer order is
/// [`f32::total_cmp`]'s order (sort keys from floats).
#[inline(always)]
pub fn ordered_bits(x: f32) -> u32 {
    let b = x.to_bits();
    if b >> 31 != 0 { !b } else { b | 0x8000_0000 }
}

#[cfg(test)]
mod tests {
    #[test]
    fn ordered_bits_order_as_total_cmp() {
        let xs = [
            f32::NEG_INFINITY,
            -1e30,
            -2.5,
            -f32::MIN_POSITIVE,
            -1e-45,
            -0.0,
            0.0,
            1e-45,
            f32::MIN_POSITIVE,
            0.25,
            7.5,
            f32::INFINITY,
        ];
        for a in xs {
            for b in xs {
                assert_eq!(
                    super::ordered_bits(a).cmp(&super::ordered_bits(b)),
                    a.total_cmp(&b),
                    "{a} {b}"
                );
            }
        }
    }
}
