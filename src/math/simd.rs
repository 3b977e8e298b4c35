//! A small lanes trait over `f32x4` and `f32x8`, so that kernels over
//! `N`-wide nodes are written once ("width is a type parameter"): the node
//! width `N` picks its vector type through [`Width`].

use std::ops::{Mul, Sub};
use wide::{f32x4, f32x8, f32x16};

/// The operations the node tests need, on a vector of `f32` lanes.
pub trait Lanes: Real {
    /// The number of lanes (4 or 8).
    const LANES: usize;
    /// Every lane set to `x`.
    fn splat(x: f32) -> Self;
    /// Load exactly `LANES` values.
    fn load(a: &[f32]) -> Self;
    /// `minps`/`maxps`: the second operand when either is NaN.
    fn fast_min(self, o: Self) -> Self;
    /// `maxps`: the second operand when either is NaN.
    fn fast_max(self, o: Self) -> Self;
    /// Bitmask of lanes with `self <= o`.
    fn le_bits(self, o: Self) -> u32;
    /// Store into the first `LANES` entries.
    fn store(self, out: &mut [f32; 8]);
}

impl Lanes for f32x4 {
    const LANES: usize = 4;
    #[inline(always)]
    fn splat(x: f32) -> Self {
        f32x4::splat(x)
    }
    #[inline(always)]
    fn load(a: &[f32]) -> Self {
        f32x4::new([a[0], a[1], a[2], a[3]])
    }
    #[inline(always)]
    fn fast_min(self, o: Self) -> Self {
        f32x4::fast_min(self, o)
    }
    #[inline(always)]
    fn fast_max(self, o: Self) -> Self {
        f32x4::fast_max(self, o)
    }
    #[inline(always)]
    fn le_bits(self, o: Self) -> u32 {
        self.simd_le(o).to_bitmask()
    }
    #[inline(always)]
    fn store(self, out: &mut [f32; 8]) {
        out[..4].copy_from_slice(self.as_array());
    }
}

impl Lanes for f32x8 {
    const LANES: usize = 8;
    #[inline(always)]
    fn splat(x: f32) -> Self {
        f32x8::splat(x)
    }
    #[inline(always)]
    fn load(a: &[f32]) -> Self {
        f32x8::new([a[0], a[1], a[2], a[3], a[4], a[5], a[6], a[7]])
    }
    #[inline(always)]
    fn fast_min(self, o: Self) -> Self {
        f32x8::fast_min(self, o)
    }
    #[inline(always)]
    fn fast_max(self, o: Self) -> Self {
        f32x8::fast_max(self, o)
    }
    #[inline(always)]
    fn le_bits(self, o: Self) -> u32 {
        self.simd_le(o).to_bitmask()
    }
    #[inline(always)]
    fn store(self, out: &mut [f32; 8]) {
        *out = self.to_array();
    }
}

/// A node width.
pub struct W<const N: usize>;

/// The vector type that tests `N` children at once.
pub trait Width {
    /// The lanes type: `f32x4` for `N = 4`, `f32x8` for `N = 8`.
    type V: Lanes;
}

impl Width for W<4> {
    type V = f32x4;
}

impl Width for W<8> {
    type V = f32x8;
}

/// Arithmetic on one `f32` or a vector of them, so that a triangle test is
/// written once for a single ray (`f32`), a leaf block (`f32x4`) and a
/// packet (`f32x8`) and gives bit-identical answers in all three: every
/// operation, the fused multiply-adds included, rounds the same way per
/// lane. `fmadd` is fused exactly where the build has FMA (`-C
/// target-cpu=native` on any x86 CPU of the last decade), for every type
/// alike; Rust never contracts `a * b + c` by itself.
pub trait Real:
    Copy
    + std::ops::Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + std::ops::Div<Output = Self>
    + std::ops::Neg<Output = Self>
{
    /// Every lane set to `x`.
    fn splat_real(x: f32) -> Self;
    /// `self * b + c`, fused where the build has FMA.
    fn fmadd(self, b: Self, c: Self) -> Self;
    /// `self * b - c`, fused where the build has FMA.
    fn fmsub(self, b: Self, c: Self) -> Self;
}

impl Real for f32 {
    #[inline(always)]
    fn splat_real(x: f32) -> Self {
        x
    }
    #[inline(always)]
    fn fmadd(self, b: Self, c: Self) -> Self {
        if cfg!(target_feature = "fma") {
            self.mul_add(b, c)
        } else {
            self * b + c
        }
    }
    #[inline(always)]
    fn fmsub(self, b: Self, c: Self) -> Self {
        if cfg!(target_feature = "fma") {
            self.mul_add(b, -c)
        } else {
            self * b - c
        }
    }
}

macro_rules! real_vector {
    ($t:ty) => {
        impl Real for $t {
            #[inline(always)]
            fn splat_real(x: f32) -> Self {
                <$t>::splat(x)
            }
            #[inline(always)]
            fn fmadd(self, b: Self, c: Self) -> Self {
                if cfg!(target_feature = "fma") {
                    self.mul_add(b, c)
                } else {
                    self * b + c
                }
            }
            #[inline(always)]
            fn fmsub(self, b: Self, c: Self) -> Self {
                if cfg!(target_feature = "fma") {
                    self.mul_sub(b, c)
                } else {
                    self * b - c
                }
            }
        }
    };
}
real_vector!(f32x4);
real_vector!(f32x8);
real_vector!(f32x16);

/// `a · b` of two 3-vectors, as `a.x b.x` then two fused multiply-adds (the
/// same order for every [`Real`]).
#[inline(always)]
pub fn dot3<R: Real>(a: [R; 3], b: [R; 3]) -> R {
    a[2].fmadd(b[2], a[1].fmadd(b[1], a[0] * b[0]))
}

/// `a × b` of two 3-vectors, each component one product and one fused
/// multiply-subtract (the same for every [`Real`]).
#[inline(always)]
pub fn cross3<R: Real>(a: [R; 3], b: [R; 3]) -> [R; 3] {
    [
        a[1].fmsub(b[2], a[2] * b[1]),
        a[2].fmsub(b[0], a[0] * b[2]),
        a[0].fmsub(b[1], a[1] * b[0]),
    ]
}

#[cfg(test)]
mod real_tests {
    use super::*;

    #[test]
    fn scalar_and_vector_forms_round_alike() {
        // values where a fused and an unfused multiply-add differ
        let (a, b, c) = (1.0f32 + f32::EPSILON, 1.0f32 - f32::EPSILON, -1.0f32);
        let s = a.fmadd(b, c);
        let v4 = f32x4::splat(a).fmadd(f32x4::splat(b), f32x4::splat(c));
        let v8 = f32x8::splat(a).fmadd(f32x8::splat(b), f32x8::splat(c));
        assert_eq!(s.to_bits(), v4.as_array()[0].to_bits());
        assert_eq!(s.to_bits(), v8.as_array()[7].to_bits());
        if cfg!(target_feature = "fma") {
            assert_eq!(s, -f32::EPSILON * f32::EPSILON, "fused: one rounding");
        }
        let x = [0.3f32, -1.7, 2.9];
        let y = [5.1f32, 0.25, -0.6];
        let c1 = cross3(x, y);
        let c4 = cross3(x.map(f32x4::splat), y.map(f32x4::splat));
        for k in 0..3 {
            assert_eq!(c1[k].to_bits(), c4[k].as_array()[2].to_bits());
        }
        assert_eq!(
            dot3(x, y).to_bits(),
            dot3(x.map(f32x8::splat), y.map(f32x8::splat)).as_array()[3].to_bits()
        );
    }
}
