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

/// Eight rays and their traversal setup.
#[derive(Clone, Debug)]
pub struct Packet8 {
    pub org: [f32x8; 3],
    pub dir: [f32x8; 3],
    pub inv: [f32x8; 3],
    pub tmin: f32x8,
    pub tmax: f32x8,
    /// Lanes that hold a valid ray ([`Ray::is_valid`]); the others are never
    /// touched.
    pub valid: u32,
    /// The octant of each lane (bit a set: inverse direction negative on axis a).
    pub octant: [u8; LANES],
    /// Watertight test: per lane, the origin permuted to (kx, ky, kz) ...
    pub org_k: [f32x8; 3],
    /// ... the shear (Sx, Sy, Sz) ...
    pub shear: [f32x8; 3],
    /// ... and masks selecting axis 0 / axis 1 for kx, ky, kz (else axis 2).
    pub k_is0: [f32x8; 3],
    pub k_is1: [f32x8; 3],
    /// The scalar setups, for single-ray fallbacks.
    pub trav: [TravRay; LANES],
}

impl Packet8 {
    /// Pack up to 8 rays; lanes past `rays.len()` are invalid.
    pub fn new(rays: &[Ray]) -> Self {
        assert!(rays.len() <= LANES, "a packet holds at most 8 rays");
        let dummy = Ray::new(glam::Vec3::ZERO, glam::Vec3::X, 0.0, -1.0);
        let mut valid = 0;
        let mut trav = [TravRay::new(&dummy); LANES];
        for (i, r) in rays.iter().enumerate() {
            trav[i] = TravRay::new(r);
            valid |= (r.is_valid() as u32) << i;
        }
        let mut a = [[0f32; LANES]; 19];
        let mut k0 = [0u32; 3];
        let mut k1 = [0u32; 3];
        let mut octant = [0u8; LANES];
        for (l, t) in trav.iter().enumerate() {
            let rows = [
                t.org.x, t.org.y, t.org.z, t.dir.x, t.dir.y, t.dir.z, t.inv_dir.x, t.inv_dir.y, t.inv_dir.z, t.tmin,
                t.tmax, t.org[t.k[0]], t.org[t.k[1]], t.org[t.k[2]], t.shear.x, t.shear.y, t.shear.z, 0.0, 0.0,
            ];
            for (row, v) in a.iter_mut().zip(rows) {
                row[l] = v;
            }
            for k in 0..3 {
                k0[k] |= ((t.k[k] == 0) as u32) << l;
                k1[k] |= ((t.k[k] == 1) as u32) << l;
            }
            octant[l] = (t.octant[0] | t.octant[1] << 1 | t.octant[2] << 2) as u8;
        }
        let v = |r: usize| f32x8::new(a[r]);
        Packet8 {
            org: [v(0), v(1), v(2)],
            dir: [v(3), v(4), v(5)],
            inv: [v(6), v(7), v(8)],
            tmin: v(9),
            tmax: v(10),
            valid,
            octant,
            org_k: [v(11), v(12), v(13)],
            shear: [v(14), v(15), v(16)],
            k_is0: k0.map(lane_mask),
            k_is1: k1.map(lane_mask),
            trav,
        }
    }

    /// The lanes of `mask` grouped by octant: `(octant, lanes)` pairs.
    pub fn octant_groups(&self, mask: u32) -> impl Iterator<Item = (u8, u32)> + '_ {
        let mut rest = mask;
        std::iter::from_fn(move || {
            if rest == 0 {
                return None;
            }
            let o = self.octant[rest.trailing_zeros() as usize];
            let mut group = 0;
            let mut m = rest;
            while m != 0 {
                let i = m.trailing_zeros() as usize;
                m &= m - 1;
                if self.octant[i] == o {
                    group |= 1 << i;
                }
            }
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
