//! Rays in SoA (`wide::f32x8` or `wide::f32x16` lanes) with a validity
//! mask, and the per-packet setup computed once: inverse directions, the
//! octant when all valid lanes share one, and the watertight test's
//! per-lane axis permutation and shear. One generic packet, [`Packet<V>`],
//! for either width ([`PacketLanes`]): [`Packet8`] is the default, and
//! [`Packet16`] the 16-wide option of the wide BVH's triangle kernels.
//!
//! Every per-lane quantity is computed exactly as the single-ray setup
//! ([`TravRay`]) computes it, so packet kernels reproduce single-ray answers
//! bit for bit, at either width.

use crate::math::simd::Real;
use crate::math::{Ray, TravRay};
use std::ops::{BitAnd, BitOr, Not};
use wide::{f32x8, f32x16, u32x8, u32x16};

/// Lanes in a packet.
pub const LANES: usize = 8;

/// The vector of a packet's lanes (`f32x8` or `f32x16`) and its `u32`
/// twin: the operations the packet setup, kernels and leaf tests use, so
/// that each is written once for both widths. Masks are vectors of
/// all-ones / all-zeros lanes, as `wide` makes them; `to_bitmask` gives one
/// bit per lane (16 lanes fit a `u32`).
pub trait PacketLanes:
    Real
    + Send
    + Sync
    + std::fmt::Debug
    + BitAnd<Output = Self>
    + BitOr<Output = Self>
    + Not<Output = Self>
    + 'static
{
    /// Lanes per vector.
    const LANES: usize;
    /// `u32` lanes of the same width.
    type U: Copy + Send + Sync + std::fmt::Debug;
    /// All lanes zero.
    const ZERO: Self;
    /// All lanes one.
    const ONE: Self;
    /// All lanes `x`.
    fn splat(x: f32) -> Self;
    /// Lane `l` from `f(l)`.
    fn from_fn(f: impl FnMut(usize) -> f32) -> Self;
    /// The lanes as a slice.
    fn lanes(&self) -> &[f32];
    /// The lanes as a mutable slice.
    fn lanes_mut(&mut self) -> &mut [f32];
    /// Lane-wise `==` as a mask.
    fn simd_eq(self, o: Self) -> Self;
    /// Lane-wise `<`.
    fn simd_lt(self, o: Self) -> Self;
    /// Lane-wise `<=`.
    fn simd_le(self, o: Self) -> Self;
    /// Lane-wise `>`.
    fn simd_gt(self, o: Self) -> Self;
    /// Lane-wise `>=`.
    fn simd_ge(self, o: Self) -> Self;
    /// `a` where the mask `self` is set, else `b`.
    fn select(self, a: Self, b: Self) -> Self;
    /// One bit per lane: the sign bits.
    fn to_bitmask(self) -> u32;
    /// The finite lanes, as a mask.
    fn is_finite(self) -> Self;
    /// `|x|`.
    fn abs(self) -> Self;
    /// `minps`: the second operand when either is NaN.
    fn fast_min(self, o: Self) -> Self;
    /// `maxps`: the second operand when either is NaN.
    fn fast_max(self, o: Self) -> Self;
    /// The mask of the lanes whose bit is set in `bits`.
    fn lane_mask(bits: u32) -> Self;
    /// The smallest lane (no NaN in the input).
    fn hmin(self) -> f32;
    /// The largest lane (no NaN in the input).
    fn hmax(self) -> f32;
    /// The bits as `u32` lanes.
    fn to_bits(self) -> Self::U;
    /// `u32` lanes, all `x`.
    fn u_splat(x: u32) -> Self::U;
    /// The mask of the lanes with `a < b` (unsigned).
    fn u_lt(a: Self::U, b: Self::U) -> Self;
    /// `a` where `mask` is set, else `b`.
    fn u_select(mask: Self, a: Self::U, b: Self::U) -> Self::U;
    /// The `u32` lanes as a slice.
    fn u_lanes(u: &Self::U) -> &[u32];
    /// The `u32` lanes as a mutable slice.
    fn u_lanes_mut(u: &mut Self::U) -> &mut [u32];
}

macro_rules! packet_lanes {
    ($f:ident, $u:ident, $n:expr) => {
        impl PacketLanes for $f {
            const LANES: usize = $n;
            type U = $u;
            const ZERO: Self = $f::ZERO;
            const ONE: Self = $f::ONE;
            #[inline(always)]
            fn splat(x: f32) -> Self {
                $f::splat(x)
            }
            #[inline(always)]
            fn from_fn(f: impl FnMut(usize) -> f32) -> Self {
                $f::new(std::array::from_fn(f))
            }
            #[inline(always)]
            fn lanes(&self) -> &[f32] {
                self.as_array()
            }
            #[inline(always)]
            fn lanes_mut(&mut self) -> &mut [f32] {
                self.as_mut_array()
            }
            #[inline(always)]
            fn simd_eq(self, o: Self) -> Self {
                $f::simd_eq(self, o)
            }
            #[inline(always)]
            fn simd_lt(self, o: Self) -> Self {
                $f::simd_lt(self, o)
            }
            #[inline(always)]
            fn simd_le(self, o: Self) -> Self {
                $f::simd_le(self, o)
            }
            #[inline(always)]
            fn simd_gt(self, o: Self) -> Self {
                $f::simd_gt(self, o)
            }
            #[inline(always)]
            fn simd_ge(self, o: Self) -> Self {
                $f::simd_ge(self, o)
            }
            #[inline(always)]
            fn select(self, a: Self, b: Self) -> Self {
                $f::select(self, a, b)
            }
            #[inline(always)]
            fn to_bitmask(self) -> u32 {
                $f::to_bitmask(self) as u32
            }
            #[inline(always)]
            fn is_finite(self) -> Self {
                $f::is_finite(self)
            }
            #[inline(always)]
            fn abs(self) -> Self {
                $f::abs(self)
            }
            #[inline(always)]
            fn fast_min(self, o: Self) -> Self {
                $f::fast_min(self, o)
            }
            #[inline(always)]
            fn fast_max(self, o: Self) -> Self {
                $f::fast_max(self, o)
            }
            #[inline(always)]
            fn lane_mask(bits: u32) -> Self {
                // lane l's bit, as a constant (not built per call)
                const BIT: [u32; $n] = {
                    let mut a = [0u32; $n];
                    let mut l = 0;
                    while l < $n {
                        a[l] = 1 << l;
                        l += 1;
                    }
                    a
                };
                let bit = $u::new(BIT);
                $f::from_bits(($u::splat(bits) & bit).simd_eq(bit))
            }
            #[inline(always)]
            fn hmin(self) -> f32 {
                self.hmin_h()
            }
            #[inline(always)]
            fn hmax(self) -> f32 {
                self.hmax_h()
            }
            #[inline(always)]
            fn to_bits(self) -> $u {
                $f::to_bits(self)
            }
            #[inline(always)]
            fn u_splat(x: u32) -> $u {
                $u::splat(x)
            }
            #[inline(always)]
            fn u_lt(a: $u, b: $u) -> Self {
                $f::from_bits(a.simd_lt(b))
            }
            #[inline(always)]
            fn u_select(mask: Self, a: $u, b: $u) -> $u {
                mask.to_bits().select(a, b)
            }
            #[inline(always)]
            fn u_lanes(u: &$u) -> &[u32] {
                u.as_array()
            }
            #[inline(always)]
            fn u_lanes_mut(u: &mut $u) -> &mut [u32] {
                u.as_mut_array()
            }
        }
    };
}
packet_lanes!(f32x8, u32x8, 8);
packet_lanes!(f32x16, u32x16, 16);

/// Horizontal minimum and maximum of a packet vector (no NaN in the input).
trait Horizontal {
    fn hmin_h(self) -> f32;
    fn hmax_h(self) -> f32;
}

impl Horizontal for f32x8 {
    #[inline(always)]
    fn hmin_h(self) -> f32 {
        hmin(self)
    }
    #[inline(always)]
    fn hmax_h(self) -> f32 {
        hmax(self)
    }
}

impl Horizontal for f32x16 {
    #[inline(always)]
    fn hmin_h(self) -> f32 {
        #[cfg(target_feature = "avx512f")]
        // SAFETY: the `avx512f` target feature is enabled for this build.
        unsafe {
            std::arch::x86_64::_mm512_reduce_min_ps(self.into())
        }
        #[cfg(not(target_feature = "avx512f"))]
        {
            let (lo, hi) = halves(self);
            hmin(lo.fast_min(hi))
        }
    }
    #[inline(always)]
    fn hmax_h(self) -> f32 {
        #[cfg(target_feature = "avx512f")]
        // SAFETY: the `avx512f` target feature is enabled for this build.
        unsafe {
            std::arch::x86_64::_mm512_reduce_max_ps(self.into())
        }
        #[cfg(not(target_feature = "avx512f"))]
        {
            let (lo, hi) = halves(self);
            hmax(lo.fast_max(hi))
        }
    }
}

/// The low and high 8 lanes.
#[cfg(not(target_feature = "avx512f"))]
#[inline(always)]
fn halves(v: f32x16) -> (f32x8, f32x8) {
    let a = v.to_array();
    (
        f32x8::new(std::array::from_fn(|l| a[l])),
        f32x8::new(std::array::from_fn(|l| a[l + 8])),
    )
}

/// An all-ones / all-zeros lane mask from a bitmask.
#[inline]
pub fn lane_mask(bits: u32) -> f32x8 {
    <f32x8 as PacketLanes>::lane_mask(bits)
}

/// The smallest lane (no NaN in the input: callers select `inf` into the
/// lanes that do not count).
#[inline(always)]
pub fn hmin(v: f32x8) -> f32 {
    #[cfg(target_feature = "avx")]
    {
        use std::arch::x86_64::*;
        let x: __m256 = v.into();
        // SAFETY: the `avx` target feature is enabled for this build.
        unsafe {
            let m = _mm_min_ps(_mm256_castps256_ps128(x), _mm256_extractf128_ps(x, 1));
            let m = _mm_min_ps(m, _mm_movehl_ps(m, m));
            _mm_cvtss_f32(_mm_min_ss(m, _mm_shuffle_ps(m, m, 1)))
        }
    }
    #[cfg(not(target_feature = "avx"))]
    {
        let a = v.to_array();
        a.iter()
            .fold(f32::INFINITY, |m, &x| if x < m { x } else { m })
    }
}

/// The largest lane (no NaN in the input).
#[inline(always)]
pub fn hmax(v: f32x8) -> f32 {
    #[cfg(target_feature = "avx")]
    {
        use std::arch::x86_64::*;
        let x: __m256 = v.into();
        // SAFETY: the `avx` target feature is enabled for this build.
        unsafe {
            let m = _mm_max_ps(_mm256_castps256_ps128(x), _mm256_extractf128_ps(x, 1));
            let m = _mm_max_ps(m, _mm_movehl_ps(m, m));
            _mm_cvtss_f32(_mm_max_ss(m, _mm_shuffle_ps(m, m, 1)))
        }
    }
    #[cfg(not(target_feature = "avx"))]
    {
        let a = v.to_array();
        a.iter()
            .fold(f32::NEG_INFINITY, |m, &x| if x > m { x } else { m })
    }
}

/// Eight rays and their traversal setup (the default packet).
pub type Packet8 = Packet<f32x8>;

/// Sixteen rays and their traversal setup (the 16-wide option).
pub type Packet16 = Packet<f32x16>;

/// `V::LANES` rays (8 or 16) and their traversal setup.
#[derive(Clone, Debug)]
pub struct Packet<V: PacketLanes> {
    /// Origins: x, y, z, one lane per ray.
    pub org: [V; 3],
    /// Directions: x, y, z, one lane per ray.
    pub dir: [V; 3],
    /// Inverse directions `1 / dir`, `±inf` for `±0`, as in [`TravRay`].
    pub inv: [V; 3],
    /// The start of each lane's interval.
    pub tmin: V,
    /// The end of each lane's interval (the invalid padding lanes hold `-1`).
    pub tmax: V,
    /// Lanes that hold a valid ray ([`Ray::is_valid`]); the others are never
    /// touched.
    pub valid: u32,
    /// Per axis, the lanes whose inverse direction is negative (sign bit set).
    pub neg: [u32; 3],
    /// Watertight test: per lane, the origin permuted to (kx, ky, kz) ...
    pub org_k: [V; 3],
    /// ... the shear (Sx, Sy, Sz) ...
    pub shear: [V; 3],
    /// ... and, for each of kx, ky, kz, the lanes where it is axis 0 ...
    pub k_is0: [V; 3],
    /// ... the lanes where it is axis 1 (where neither mask is set, axis 2).
    pub k_is1: [V; 3],
    /// `[kx, ky, kz]` when every valid lane has the same (a coherent packet:
    /// the watertight test then permutes the triangle's corners once, as
    /// scalars, instead of per lane by blends).
    pub k_uniform: Option<[usize; 3]>,
}

/// The rows of a packet: ox, oy, oz, dx, dy, dz, tmin, tmax.
type Rows<V> = [V; 8];

/// A ray set in structure-of-arrays form, the layout the packet kernels
/// read: the eight columns (ox, oy, oz, dx, dy, dz, tmin, tmax) as vectors
/// of `V::LANES` lanes (8 by default, or 16), aligned, the last packet
/// padded with lanes that are never valid. Made once from a ray set (untimed in a benchmark, as
/// Embree's rays are converted into its `RTCRayHit8/16` before its timed
/// region); a packet is then eight aligned loads, not a transpose.
#[derive(Clone, Debug, Default)]
pub struct SoaRays<V: PacketLanes = f32x8> {
    len: usize,
    cols: Vec<Rows<V>>,
}

impl<V: PacketLanes> SoaRays<V> {
    /// The rays of `rays` in SoA form.
    pub fn new(rays: &[Ray]) -> Self {
        let cols = rays.chunks(V::LANES).map(rows_of).collect();
        SoaRays {
            len: rays.len(),
            cols,
        }
    }

    /// The number of rays.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether there is no ray.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// The number of packets (`len / V::LANES`, rounded up).
    pub fn packets(&self) -> usize {
        self.cols.len()
    }

    /// Packet `k`: rays `k V::LANES ..` with their setup (the same packet
    /// as [`Packet::new`] of those rays, bit for bit).
    #[inline]
    pub fn packet(&self, k: usize) -> Packet<V> {
        Packet::from_rows(self.cols[k])
    }
}

/// Up to `V::LANES` rays as the eight SoA rows of a packet (padded).
#[inline]
fn rows_of<V: PacketLanes>(rays: &[Ray]) -> Rows<V> {
    let col = |k: usize| {
        V::from_fn(|l| match rays.get(l) {
            Some(r) => [
                r.org.x, r.org.y, r.org.z, r.dir.x, r.dir.y, r.dir.z, r.tmin, r.tmax,
            ][k],
            None => PAD[k],
        })
    };
    std::array::from_fn(col)
}

/// A lane that is never valid (empty interval).
const PAD: [f32; 8] = [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, -1.0];

impl Packet8 {
    /// Pack up to 8 rays; lanes past `rays.len()` are invalid.
    #[inline(always)]
    pub fn new(rays: &[Ray]) -> Self {
        assert!(rays.len() <= LANES, "a packet holds at most 8 rays");
        let row = |i: usize| -> f32x8 {
            match rays.get(i) {
                // Ray is repr(C): [ox, oy, oz, dx, dy, dz, tmin, tmax].
                Some(r) => f32x8::new([
                    r.org.x, r.org.y, r.org.z, r.dir.x, r.dir.y, r.dir.z, r.tmin, r.tmax,
                ]),
                None => f32x8::new(PAD),
            }
        };
        let aos: Rows<f32x8> = std::array::from_fn(row);
        Self::from_rows(f32x8::transpose(aos))
    }
}

impl Packet16 {
    /// Pack up to 16 rays; lanes past `rays.len()` are invalid.
    #[inline]
    pub fn new(rays: &[Ray]) -> Self {
        assert!(rays.len() <= 16, "a packet holds at most 16 rays");
        Self::from_rows(rows_of(rays))
    }
}

impl<V: PacketLanes> Packet<V> {
    /// Pack lanes `start .. start + n` (n <= `V::LANES`) of SoA arrays
    /// `[ox, oy, oz, dx, dy, dz, tmin, tmax]`.
    #[inline]
    pub fn from_soa(cols: [&[f32]; 8], start: usize, n: usize) -> Self {
        assert!(n <= V::LANES, "too many rays for a packet");
        let rows: Rows<V> = std::array::from_fn(|k| {
            V::from_fn(|l| if l < n { cols[k][start + l] } else { PAD[k] })
        });
        Self::from_rows(rows)
    }

    /// The setup, computed `V::LANES` lanes at a time with the same IEEE
    /// operations as [`TravRay::new`] per lane.
    #[inline(always)]
    fn from_rows(rows: Rows<V>) -> Self {
        let [ox, oy, oz, dx, dy, dz, tmin, tmax] = rows;
        let zero = V::ZERO;
        let one = V::ONE;
        let inv = [one / dx, one / dy, one / dz];
        let dir_zero = dx.simd_eq(zero) & dy.simd_eq(zero) & dz.simd_eq(zero);
        let ok = ox.is_finite()
            & oy.is_finite()
            & oz.is_finite()
            & dx.is_finite()
            & dy.is_finite()
            & dz.is_finite()
            & !dir_zero
            & tmin.simd_le(tmax);
        // kz: the largest |d| component (ties to the lower axis, as TravRay).
        let (ax, ay, az) = (dx.abs(), dy.abs(), dz.abs());
        let m0 = ax.simd_ge(ay) & ax.simd_ge(az);
        let m1 = !m0 & ay.simd_ge(az);
        let m2 = !m0 & !m1;
        let d_kz = m0.select(dx, m1.select(dy, dz));
        let neg = d_kz.simd_lt(zero);
        let pos = !neg;
        // kx = kz + 1, ky = kz + 2 (mod 3), swapped when d[kz] < 0.
        let kx0 = (m1 & neg) | (m2 & pos);
        let kx1 = (m0 & pos) | (m2 & neg);
        let ky0 = (m1 & pos) | (m2 & neg);
        let ky1 = (m0 & neg) | (m2 & pos);
        let k_is0 = [kx0, ky0, m0];
        let k_is1 = [kx1, ky1, m1];
        let perm = |k: usize, x: V, y: V, z: V| k_is0[k].select(x, k_is1[k].select(y, z));
        let inv_kz = m0.select(inv[0], m1.select(inv[1], inv[2]));
        let shear = [
            perm(0, dx, dy, dz) * inv_kz,
            perm(1, dx, dy, dz) * inv_kz,
            inv_kz,
        ];
        let org_k = [
            perm(0, ox, oy, oz),
            perm(1, ox, oy, oz),
            perm(2, ox, oy, oz),
        ];
        let valid = ok.to_bitmask();
        let k_of = |j: usize| {
            let (b0, b1) = (k_is0[j].to_bitmask() & valid, k_is1[j].to_bitmask() & valid);
            match (b0, b1) {
                _ if valid == 0 => None,
                (b, 0) if b == valid => Some(0),
                (0, b) if b == valid => Some(1),
                (0, 0) => Some(2),
                _ => None,
            }
        };
        let k_uniform = match (k_of(0), k_of(1), k_of(2)) {
            (Some(x), Some(y), Some(z)) => Some([x, y, z]),
            _ => None,
        };
        Packet {
            org: [ox, oy, oz],
            dir: [dx, dy, dz],
            neg: [
                inv[0].to_bitmask(),
                inv[1].to_bitmask(),
                inv[2].to_bitmask(),
            ],
            inv,
            tmin,
            tmax,
            valid,
            org_k,
            shear,
            k_is0,
            k_is1,
            k_uniform,
        }
    }

    /// Lane `l` as a ray.
    #[inline]
    pub fn ray(&self, l: usize) -> Ray {
        let g = |v: &V| v.lanes()[l];
        Ray::new(
            glam::Vec3::new(g(&self.org[0]), g(&self.org[1]), g(&self.org[2])),
            glam::Vec3::new(g(&self.dir[0]), g(&self.dir[1]), g(&self.dir[2])),
            g(&self.tmin),
            g(&self.tmax),
        )
    }

    /// Lane `l`'s single-ray setup (for single-ray fallbacks), read from the
    /// packet's own setup: no division. The inverse directions were computed
    /// by the same IEEE operations as [`TravRay::new`], so the fields are
    /// bit-identical to a fresh setup of the lane's ray.
    #[inline(always)]
    pub fn trav(&self, l: usize) -> TravRay {
        let g = |v: &[V; 3]| glam::Vec3::new(v[0].lanes()[l], v[1].lanes()[l], v[2].lanes()[l]);
        let (org, inv_dir) = (g(&self.org), g(&self.inv));
        TravRay {
            org,
            dir: g(&self.dir),
            inv_dir,
            org_inv: org * inv_dir,
            octant: [0, 1, 2].map(|a| (self.neg[a] >> l & 1) as usize),
            tmin: self.tmin.lanes()[l],
            tmax: self.tmax.lanes()[l],
        }
    }

    /// Lane `l`'s watertight axis permutation `[kx, ky, kz]` and shear
    /// `(Sx, Sy, Sz)`, as the single-ray setup computes them.
    #[inline(always)]
    pub fn shear_lane(&self, l: usize) -> ([usize; 3], glam::Vec3) {
        let bit = |m: &V| m.lanes()[l].to_bits() != 0;
        let k = [0, 1, 2].map(|j| {
            if bit(&self.k_is0[j]) {
                0
            } else if bit(&self.k_is1[j]) {
                1
            } else {
                2
            }
        });
        let s = self.shear.map(|v| v.lanes()[l]);
        (k, glam::Vec3::from_array(s))
    }

    /// The octant of lane `l` (bit a set: inverse direction negative on axis a).
    #[inline]
    pub fn octant(&self, l: usize) -> u8 {
        ((self.neg[0] >> l & 1) | (self.neg[1] >> l & 1) << 1 | (self.neg[2] >> l & 1) << 2) as u8
    }

    /// The lanes of `mask` grouped by octant: `(octant, lanes)` pairs.
    pub fn octant_groups(&self, mask: u32) -> impl Iterator<Item = (u8, u32)> + '_ {
        let mut rest = mask;
        std::iter::from_fn(move || {
            if rest == 0 {
                return None;
            }
            let o = self.octant(rest.trailing_zeros() as usize);
            let pick = |a: usize| {
                if o >> a & 1 != 0 {
                    self.neg[a]
                } else {
                    !self.neg[a]
                }
            };
            let group = rest & pick(0) & pick(1) & pick(2);
            rest &= !group;
            Some((o, group))
        })
    }

    /// Component `k` (one of kx, ky, kz) of a broadcast point, per lane.
    #[inline(always)]
    pub fn permute(&self, k: usize, x: V, y: V, z: V) -> V {
        self.k_is0[k].select(x, self.k_is1[k].select(y, z))
    }
}
