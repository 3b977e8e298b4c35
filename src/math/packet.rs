//! Eight rays in SoA (`wide::f32x8` lanes) with a validity mask, and the
//! per-packet setup computed once: inverse directions, the octant when all
//! valid lanes share one, and the watertight test's per-lane axis
//! permutation and shear.
//!
//! Every per-lane quantity is computed exactly as the single-ray setup
//! ([`TravRay`]) computes it, so packet kernels reproduce single-ray answers
//! bit for bit.

use crate::math::{Ray, TravRay};
use wide::{f32x8, u32x8};

/// Lanes in a packet.
pub const LANES: usize = 8;

/// An all-ones / all-zeros lane mask from a bitmask.
#[inline]
pub fn lane_mask(bits: u32) -> f32x8 {
    let bit = u32x8::new([1, 2, 4, 8, 16, 32, 64, 128]);
    let m = (u32x8::splat(bits) & bit).simd_eq(bit);
    f32x8::from_bits(m)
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

/// Eight rays and their traversal setup.
#[derive(Clone, Debug)]
pub struct Packet8 {
    /// Origins: x, y, z, one lane per ray.
    pub org: [f32x8; 3],
    /// Directions: x, y, z, one lane per ray.
    pub dir: [f32x8; 3],
    /// Inverse directions `1 / dir`, `±inf` for `±0`, as in [`TravRay`].
    pub inv: [f32x8; 3],
    /// The start of each lane's interval.
    pub tmin: f32x8,
    /// The end of each lane's interval (the invalid padding lanes hold `-1`).
    pub tmax: f32x8,
    /// Lanes that hold a valid ray ([`Ray::is_valid`]); the others are never
    /// touched.
    pub valid: u32,
    /// Per axis, the lanes whose inverse direction is negative (sign bit set).
    pub neg: [u32; 3],
    /// Watertight test: per lane, the origin permuted to (kx, ky, kz) ...
    pub org_k: [f32x8; 3],
    /// ... the shear (Sx, Sy, Sz) ...
    pub shear: [f32x8; 3],
    /// ... and, for each of kx, ky, kz, the lanes where it is axis 0 ...
    pub k_is0: [f32x8; 3],
    /// ... the lanes where it is axis 1 (where neither mask is set, axis 2).
    pub k_is1: [f32x8; 3],
    /// `[kx, ky, kz]` when every valid lane has the same (a coherent packet:
    /// the watertight test then permutes the triangle's corners once, as
    /// scalars, instead of per lane by blends).
    pub k_uniform: Option<[usize; 3]>,
}

/// The rows of a packet: ox, oy, oz, dx, dy, dz, tmin, tmax.
type Rows = [f32x8; 8];

/// A ray set in structure-of-arrays form, the layout the packet kernels
/// read: the eight columns (ox, oy, oz, dx, dy, dz, tmin, tmax) as vectors
/// of 8 lanes, 32-byte aligned, the last packet padded with lanes that are
/// never valid. Made once from a ray set (untimed in a benchmark, as
/// Embree's rays are converted into its `RTCRayHit8/16` before its timed
/// region); a packet is then eight aligned loads, not a transpose.
#[derive(Clone, Debug, Default)]
pub struct SoaRays {
    len: usize,
    cols: Vec<Rows>,
}

impl SoaRays {
    /// The rays of `rays` in SoA form.
    pub fn new(rays: &[Ray]) -> Self {
        let cols = rays
            .chunks(LANES)
            .map(|c| {
                let row = |i: usize| -> f32x8 {
                    match c.get(i) {
                        Some(r) => f32x8::new([
                            r.org.x, r.org.y, r.org.z, r.dir.x, r.dir.y, r.dir.z, r.tmin, r.tmax,
                        ]),
                        None => f32x8::new(PAD),
                    }
                };
                f32x8::transpose(std::array::from_fn(row))
            })
            .collect();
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

    /// The number of packets (`len / 8`, rounded up).
    pub fn packets(&self) -> usize {
        self.cols.len()
    }

    /// Packet `k`: rays `8k .. 8k + 8` with their setup (the same packet
    /// as [`Packet8::new`] of those rays, bit for bit).
    #[inline]
    pub fn packet(&self, k: usize) -> Packet8 {
        Packet8::from_rows(self.cols[k])
    }
}

/// A lane that is never valid (empty interval).
const PAD: [f32; 8] = [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, -1.0];

impl Packet8 {
    /// Pack up to 8 rays; lanes past `rays.len()` are invalid.
    #[inline]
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
        let aos: Rows = std::array::from_fn(row);
        Self::from_rows(f32x8::transpose(aos))
    }

    /// Pack lanes `start .. start + n` (n <= 8) of SoA arrays
    /// `[ox, oy, oz, dx, dy, dz, tmin, tmax]`.
    #[inline]
    pub fn from_soa(cols: [&[f32]; 8], start: usize, n: usize) -> Self {
        assert!(n <= LANES, "a packet holds at most 8 rays");
        let rows: Rows = std::array::from_fn(|k| {
            if n == LANES {
                f32x8::from(&cols[k][start..start + LANES])
            } else {
                f32x8::new(std::array::from_fn(|l| {
                    if l < n { cols[k][start + l] } else { PAD[k] }
                }))
            }
        });
        Self::from_rows(rows)
    }

    /// The setup, computed 8 lanes at a time with the same IEEE operations
    /// as [`TravRay::new`] per lane.
    #[inline]
    fn from_rows(rows: Rows) -> Self {
        let [ox, oy, oz, dx, dy, dz, tmin, tmax] = rows;
        let zero = f32x8::ZERO;
        let one = f32x8::ONE;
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
        let perm =
            |k: usize, x: f32x8, y: f32x8, z: f32x8| k_is0[k].select(x, k_is1[k].select(y, z));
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
        Packet8 {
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
        let g = |v: &f32x8| v.as_array()[l];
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
    #[inline]
    pub fn trav(&self, l: usize) -> TravRay {
        let g = |v: &[f32x8; 3]| {
            glam::Vec3::new(v[0].as_array()[l], v[1].as_array()[l], v[2].as_array()[l])
        };
        let (org, inv_dir) = (g(&self.org), g(&self.inv));
        TravRay {
            org,
            dir: g(&self.dir),
            inv_dir,
            org_inv: org * inv_dir,
            octant: [0, 1, 2].map(|a| (self.neg[a] >> l & 1) as usize),
            tmin: self.tmin.as_array()[l],
            tmax: self.tmax.as_array()[l],
        }
    }

    /// Lane `l`'s watertight axis permutation `[kx, ky, kz]` and shear
    /// `(Sx, Sy, Sz)`, as the single-ray setup computes them.
    #[inline]
    pub fn shear_lane(&self, l: usize) -> ([usize; 3], glam::Vec3) {
        let bit = |m: &f32x8| m.as_array()[l].to_bits() != 0;
        let k = [0, 1, 2].map(|j| {
            if bit(&self.k_is0[j]) {
                0
            } else if bit(&self.k_is1[j]) {
                1
            } else {
                2
            }
        });
        let s = self.shear.map(|v| v.as_array()[l]);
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
    pub fn permute(&self, k: usize, x: f32x8, y: f32x8, z: f32x8) -> f32x8 {
        self.k_is0[k].select(x, self.k_is1[k].select(y, z))
    }
}
