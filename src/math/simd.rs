//! A small lanes trait over `f32x4` and `f32x8`, so that kernels over
//! `N`-wide nodes are written once ("width is a type parameter"): the node
//! width `N` picks its vector type through [`Width`].

use std::ops::{Mul, Sub};
use wide::{f32x4, f32x8};

/// The operations the node tests need, on a vector of `f32` lanes.
pub trait Lanes: Copy + Sub<Output = Self> + Mul<Output = Self> {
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
