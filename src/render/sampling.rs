//! Sample positions: the lecture's per-pixel supersampling patterns
//! (Gumhold, "Primärstrahlen Supersampling") and the random numbers of
//! distribution ray tracing.
//!
//! - `grid`: regular, the pixel cut into `nx x ny = n` cells (`nx` the
//!   largest divisor of `n` not above `sqrt n`), a sample at each centre;
//! - `random`: uniform, independent (it clumps);
//! - `poisson`: Poisson disk, random with a minimum distance (no clumping):
//!   a bank of patterns made by dart throwing on the torus, one picked per
//!   pixel and shifted toroidally (a shift keeps toroidal distances);
//! - `jitter`: one uniform sample in each cell of the grid;
//! - `hammersley`: the Hammersley set (the default, deterministic and
//!   low-discrepancy; what 1-sample and Whitted renders used before);
//! - `adaptive`: not a per-pixel pattern but the lecture's adaptive
//!   refinement of a coarse grid ([`crate::render::integrator::adaptive`]).
//! - `sobol`: the first two dimensions of the Sobol sequence (a (0,2)-sequence:
//!   every power-of-two prefix is a (0,m,2)-net), Owen-scrambled (nested
//!   uniform scrambling by Laine and Karras's hash) and with the sample
//!   index shuffled by the same scramble, under a key of the pixel and
//!   dimension (Burley, "Practical Hash-based Owen Scrambling", JCGT 2020).
//!   Where `spp` is a power of two every pixel's samples of every dimension
//!   are a (0,m,2)-net (one point in each elementary interval of area
//!   1/spp); the scramble keeps the net's stratification, where a
//!   Cranley-Patterson shift (Hammersley's padding here) moves strata across
//!   the torus' seam, and its error falls faster for smooth integrands.
//!
//! Every number is a function of `(seed, pixel, sample, dimension)`: no
//! state, so images do not depend on thread count or tile order.
//! Dimension 0 is the position in the pixel; the others (lens, time, light,
//! glossy lobe, per bounce) use the same pattern with the sample index
//! permuted per pixel and dimension (Kensler 2013), so that the strata of
//! different dimensions are not correlated ("padding", as in Cook's
//! distribution ray tracing).

use crate::error::{Error, Result};
use glam::Vec2;
use wide::u32x8;

pub use crate::scene::settings::{AdaptiveOptions, Interpolation, MAX_FINER, SamplerKind};

/// Dimensions of the sample vector (each a 2D pattern).
pub mod dim {
    /// The position in the pixel.
    pub const PIXEL: u32 = 0;
    /// The position on the lens.
    pub const LENS: u32 = 1;
    /// The time in the shutter interval (`x`).
    pub const TIME: u32 = 2;
    /// The first of the per-bounce dimensions: bounce `d` uses
    /// `BOUNCE + d * PER_BOUNCE + k`.
    pub const BOUNCE: u32 = 3;
    /// Per bounce: the glossy lobe, then one per light.
    pub const PER_BOUNCE: u32 = 64;
    /// The glossy lobe's direction.
    pub const GLOSS: u32 = 0;
    /// The first light's position (one dimension per light).
    pub const LIGHT: u32 = 1;

    /// The dimension of purpose `k` at bounce `depth`.
    #[inline]
    pub fn bounce(depth: u32, k: u32) -> u32 {
        BOUNCE + depth * PER_BOUNCE + k
    }
}

/// Poisson-disk patterns kept per sampler.
const POISSON_BANK: usize = 32;

/// The per-pixel sample pattern of one render.
#[derive(Clone, Debug)]
pub struct Sampler {
    /// The pattern.
    pub kind: SamplerKind,
    /// Samples per pixel.
    pub spp: u32,
    /// The seed of the random numbers.
    pub seed: u64,
    /// Grid and jitter cells: `nx * ny = spp`.
    pub nx: u32,
    /// Grid and jitter rows (`ny = spp / nx`).
    pub ny: u32,
    /// Poisson disk: the patterns and their (toroidal) minimum distance.
    poisson: Vec<Vec<Vec2>>,
    /// The smallest toroidal distance of two points of a Poisson pattern.
    pub poisson_radius: f32,
    /// Hammersley and grid: the `spp` points of the pattern
    /// ([`hammersley`]`(i, spp)`, the cell centres), computed once instead
    /// of per sample (two divisions and the conversions each, and the
    /// radical inverse or the cell's row and column).
    points: Vec<Vec2>,
    /// `x % spp` without a division ([`FastMod`]), for [`permute`].
    modn: FastMod,
    /// Sobol: the index bits of the power-of-two block that holds `spp`
    /// samples (`2^m - 1` for the least `2^m >= spp`).
    block_mask: u32,
}

/// `x % d` for 32-bit `x` by multiplications (Lemire, Kaser and Kurz,
/// "Faster Remainder by Direct Computation", 2019: exact for every `x` and
/// `d > 0` in 32 bits), a mask for a power of two `d`.
#[derive(Clone, Copy, Debug)]
pub struct FastMod {
    d: u32,
    m: u64,
}

impl FastMod {
    /// The remainder of division by `d` (at least 1).
    pub fn new(d: u32) -> Self {
        let d = d.max(1);
        FastMod {
            d,
            m: (u64::MAX / d as u64).wrapping_add(1),
        }
    }

    /// `x % d`.
    #[inline(always)]
    pub fn rem(&self, x: u32) -> u32 {
        if self.d.is_power_of_two() {
            x & (self.d - 1)
        } else {
            let low = self.m.wrapping_mul(x as u64);
            ((low as u128 * self.d as u128) >> 64) as u32
        }
    }
}

impl Sampler {
    /// The sampler of `kind` with `spp` samples per pixel (at least one) under `seed`.
    pub fn new(kind: SamplerKind, spp: u32, seed: u64) -> Result<Self> {
        if spp == 0 {
            return Err(Error::invalid(
                "a sampler needs at least one sample per pixel",
            ));
        }
        let nx = (1..=spp)
            .take_while(|d| d * d <= spp)
            .filter(|d| spp.is_multiple_of(*d))
            .last()
            .unwrap_or(1);
        let mut s = Sampler {
            kind,
            spp,
            seed,
            nx,
            ny: spp / nx,
            poisson: Vec::new(),
            poisson_radius: 0.0,
            points: Vec::new(),
            modn: FastMod::new(spp),
            block_mask: spp.checked_next_power_of_two().map_or(u32::MAX, |p| p - 1),
        };
        match kind {
            SamplerKind::Hammersley => s.points = (0..spp).map(|i| hammersley(i, spp)).collect(),
            SamplerKind::Grid => s.points = (0..spp).map(|i| s.grid_point(i)).collect(),
            _ => {}
        }
        if kind == SamplerKind::Poisson {
            let bank = POISSON_BANK.min((1 << 16) / spp as usize).max(1);
            let mut r = f32::INFINITY;
            for b in 0..bank {
                let (pts, rb) = poisson_pattern(spp as usize, hash3(seed, 0x9e37, b as u64));
                r = r.min(rb);
                s.poisson.push(pts);
            }
            s.poisson_radius = r;
        }
        Ok(s)
    }

    /// The 2D sample `s` (of `spp`) of dimension `d` for pixel `(px, py)`,
    /// in `[0, 1)²`: [`Sampler::get_keyed`] under [`Sampler::key`].
    #[inline]
    pub fn get(&self, px: u32, py: u32, s: u32, d: u32) -> Vec2 {
        self.get_keyed(self.key(px, py, d), s, d)
    }

    /// The key of pixel `(px, py)` and dimension `d` ([`pixel_key`] under
    /// the sampler's seed): the same for every sample of the pixel, so a
    /// caller drawing several samples of one pixel computes it once.
    #[inline]
    pub fn key(&self, px: u32, py: u32, d: u32) -> u64 {
        let k = pixel_key(self.seed, px, py, d);
        if self.kind == SamplerKind::Sobol && sobol_joint(d).is_some() {
            // One index shuffle (the key's low word) for the pixel, the lens
            // and the first light: their coordinates are one 6D Sobol point.
            (k & !0xffff_ffff) | (pixel_key(self.seed, px, py, dim::PIXEL) & 0xffff_ffff)
        } else {
            k
        }
    }

    /// The sample index `s` of dimension `d` permuted per pixel and
    /// dimension (Kensler 2013); dimension 0 keeps the pattern's order.
    #[inline(always)]
    fn index(&self, key: u64, s: u32, d: u32) -> u32 {
        if d == dim::PIXEL {
            s
        } else {
            let s = if s < self.spp { s } else { s % self.spp };
            permute_mod(s, self.spp, key as u32, self.modn)
        }
    }

    /// Point `i` of the Hammersley set: the table's, or computed past it.
    #[inline(always)]
    fn hammersley_point(&self, i: u32) -> Vec2 {
        match self.points.get(i as usize) {
            Some(p) => *p,
            None => hammersley(i, self.spp),
        }
    }

    /// The centre of grid cell `i` (row-major, `nx` across).
    #[inline(always)]
    fn grid_point(&self, i: u32) -> Vec2 {
        let (cx, cy) = (i % self.nx, i / self.nx);
        Vec2::new(
            (cx as f32 + 0.5) / self.nx as f32,
            (cy as f32 + 0.5) / self.ny as f32,
        )
    }

    /// [`Sampler::get`] with the key of the pixel and dimension given
    /// (`key` is [`Sampler::key`]`(px, py, d)`). Always inlined: in a
    /// caller's loop over one pixel's samples the key's seeds and the
    /// pattern's dispatch stay out of the loop (card, 1 thread, medians of
    /// 7 alternated runs: Sobol 24 spp 1.03 -> 1.00 s, Hammersley 0.98 ->
    /// 0.97, random 16 spp 0.53 -> 0.52; 54 KB more code).
    #[inline(always)]
    pub fn get_keyed(&self, key: u64, s: u32, d: u32) -> Vec2 {
        match self.kind {
            SamplerKind::Hammersley => {
                if d == dim::PIXEL {
                    self.hammersley_point(s)
                } else {
                    // Cranley–Patterson rotation per pixel and dimension.
                    let p = self.hammersley_point(self.index(key, s, d));
                    toroidal(p + unit2(key, 0x51ed))
                }
            }
            SamplerKind::Grid => {
                let i = self.index(key, s, d);
                match self.points.get(i as usize) {
                    Some(p) => *p,
                    None => self.grid_point(i),
                }
            }
            SamplerKind::Jitter => {
                let i = self.index(key, s, d);
                let (cx, cy) = (i % self.nx, i / self.nx);
                let u = unit2(key, s as u64 + 1);
                Vec2::new(
                    below_one((cx as f32 + u.x) / self.nx as f32),
                    below_one((cy as f32 + u.y) / self.ny as f32),
                )
            }
            SamplerKind::Poisson => {
                let i = self.index(key, s, d);
                let bank = &self.poisson;
                let pat = &bank[(key >> 7) as usize % bank.len()];
                toroidal(pat[i as usize] + unit2(key, 0x7a11))
            }
            SamplerKind::Random | SamplerKind::Adaptive => unit2(key, s as u64 + 1),
            SamplerKind::Sobol => {
                let (ks, kx, ky) = sobol_seeds(key);
                let i = self.sobol_index(s, ks);
                // The coordinates with their digits mirrored (the scramble's
                // domain): the index itself for the first dimension.
                let [rx, ry] = sobol_pair(d).map(|k| match k {
                    0 => i,
                    _ => sobol_dir_bytes(i, &SOBOL_BYTES[k]),
                });
                // Both words in one: two scalar hash chains side by side (as
                // a pair of vector lanes, the compiler's choice, each
                // multiplication's latency was 10 cycles instead of 3: the
                // sampler took 27 % of the card's time instead of 6 %).
                let xy = (laine_karras(rx, kx).reverse_bits() as u64) << 32
                    | laine_karras(ry, ky).reverse_bits() as u64;
                Vec2::new(unit_u32((xy >> 32) as u32), unit_u32(xy as u32))
            }
        }
    }

    /// Sample `s` shuffled within the power-of-two block of `spp`
    /// (`shuffle` is the key's scramble): the first `2^m >= spp` samples
    /// map onto a permutation of `0..2^m`, so that a power-of-two `spp`
    /// takes a whole net.
    #[inline(always)]
    fn sobol_index(&self, s: u32, shuffle: u32) -> u32 {
        let mask = self.block_mask;
        (s & !mask) | (owen_scramble(s, shuffle) & mask)
    }

    /// Samples `s0 .. s0 + 8` of dimension `d` under `key`: eight
    /// [`Sampler::get_keyed`] calls, bit for bit (unit test
    /// `eight_samples_are_eight_single_ones`); the Sobol pattern computes
    /// them 8 lanes at a time (its hashes are integer multiplications, its
    /// result an exact conversion).
    #[inline(always)]
    pub fn get_keyed8(&self, key: u64, s0: u32, d: u32) -> [Vec2; 8] {
        if self.kind != SamplerKind::Sobol {
            return std::array::from_fn(|l| self.get_keyed(key, s0 + l as u32, d));
        }
        let (ks, kx, ky) = sobol_seeds(key);
        let s = u32x8::splat(s0) + u32x8::new([0, 1, 2, 3, 4, 5, 6, 7]);
        let mask = u32x8::splat(self.block_mask);
        let i = (s & !mask) | (reverse8(laine_karras8(reverse8(s), ks)) & mask);
        let last = s0.saturating_add(7);
        let bits = 32 - (last | self.block_mask).leading_zeros();
        let dir = |v: &[u32; 32]| {
            let mut r = u32x8::ZERO;
            for (k, &vk) in v.iter().enumerate().take(bits as usize) {
                let bit = u32x8::splat(1 << k);
                r ^= (i & bit).simd_eq(bit).select(u32x8::splat(vk), u32x8::ZERO);
            }
            r
        };
        let [rx, ry] = sobol_pair(d).map(|k| match k {
            0 => i,
            _ => dir(&SOBOL_REV[k]),
        });
        let x = unit8(reverse8(laine_karras8(rx, kx)));
        let y = unit8(reverse8(laine_karras8(ry, ky)));
        std::array::from_fn(|l| Vec2::new(x[l], y[l]))
    }

    /// A 1D sample in `[0, 1)` (stratified along one axis where the
    /// pattern is: grid, jitter, Poisson and Hammersley strata in `n`).
    #[inline]
    pub fn get1(&self, px: u32, py: u32, s: u32, d: u32) -> f32 {
        self.get1_keyed(self.key(px, py, d), s)
    }

    /// [`Sampler::get1`] with the key of the pixel and dimension given.
    #[inline]
    pub fn get1_keyed(&self, key: u64, s: u32) -> f32 {
        let n = self.spp;
        let u = unit2(key, s as u64 + 1).x;
        let i = || {
            let s = if s < n { s } else { s % n };
            permute_mod(s, n, key as u32, self.modn)
        };
        match self.kind {
            SamplerKind::Grid => (i() as f32 + 0.5) / n as f32,
            SamplerKind::Random | SamplerKind::Adaptive => u,
            SamplerKind::Sobol => {
                let (ks, kx, _) = sobol_seeds(key);
                unit_u32(owen_scramble(sobol0(self.sobol_index(s, ks)), kx))
            }
            _ => below_one((i() as f32 + u) / n as f32),
        }
    }
}

/// The three scramble seeds of a pixel's dimension: the index shuffle's
/// and the two coordinates'.
#[inline(always)]
fn sobol_seeds(key: u64) -> (u32, u32, u32) {
    // The key is a 64-bit hash already: its halves, and a third word mixed
    // from both by one multiplication (a full mix here was on the sample's
    // critical path).
    let (lo, hi) = (key as u32, (key >> 32) as u32);
    (
        lo,
        hi,
        (lo ^ hi.rotate_left(13)).wrapping_mul(0x9e37_79b9) ^ hi >> 7,
    )
}

/// The Sobol dimensions of the shared point that sample dimension `d`
/// takes (the lens: 2 and 3, the first light at the first hit: 4 and 5),
/// `None` for the padded dimensions (each its own shuffle).
#[inline(always)]
fn sobol_joint(d: u32) -> Option<[usize; 2]> {
    match d {
        dim::LENS => Some([2, 3]),
        SOBOL_LIGHT => Some([4, 5]),
        _ => None,
    }
}

/// The Sobol dimensions sample dimension `d` is drawn from: its shared
/// ones ([`sobol_joint`]), else the first two.
#[inline(always)]
fn sobol_pair(d: u32) -> [usize; 2] {
    sobol_joint(d).unwrap_or([0, 1])
}

/// The first dimension of the Sobol sequence (van der Corput's): the index's
/// bits mirrored, as a 0.32 fixed-point fraction.
#[inline(always)]
pub fn sobol0(i: u32) -> u32 {
    i.reverse_bits()
}

/// The second dimension of the Sobol sequence (generator matrix: Pascal's
/// triangle mod 2), as a 0.32 fixed-point fraction: the loop the tables are
/// checked against.
#[cfg(test)]
fn sobol1(mut i: u32) -> u32 {
    let (mut v, mut r) = (1u32 << 31, 0u32);
    while i != 0 {
        if i & 1 != 0 {
            r ^= v;
        }
        i >>= 1;
        v ^= v >> 1;
    }
    r
}

/// Point `i` of a Sobol dimension from its direction numbers.
#[cfg(test)]
fn sobol_dir(i: u32, v: &[u32; 32]) -> u32 {
    sobol_dir_bits(i, v, 32 - i.leading_zeros())
}

/// [`sobol_dir`] over the low `bits` bits of `i` (its others zero), without
/// a branch on any bit: a loop that ran while bits were left, testing each,
/// mispredicted on every other bit of the shuffled (random) index and cost
/// the sampler about 30 cycles a sample.
#[cfg(test)]
#[inline(always)]
fn sobol_dir_bits(i: u32, v: &[u32; 32], bits: u32) -> u32 {
    let mut r = 0u32;
    for (k, vk) in v.iter().enumerate().take(bits as usize) {
        r ^= vk & 0u32.wrapping_sub((i >> k) & 1);
    }
    r
}

/// The direction numbers of a Sobol dimension (Joe and Kuo's
/// new-joe-kuo-6.21201: primitive polynomial of degree `s` with inner
/// coefficients `a`, initial numbers `m`).
const fn sobol_directions<const S: usize>(s: usize, a: u32, m: [u32; S]) -> [u32; 32] {
    let mut v = [0u32; 32];
    let mut k = 0;
    while k < 32 {
        v[k] = if k < s {
            m[k] << (31 - k)
        } else {
            let mut x = v[k - s] ^ (v[k - s] >> s);
            let mut j = 1;
            while j < s {
                if (a >> (s - 1 - j)) & 1 != 0 {
                    x ^= v[k - j];
                }
                j += 1;
            }
            x
        };
        k += 1;
    }
    v
}

/// Sobol's third and fourth dimensions (the lens' coordinates, with the
/// pixel's first two: one 4D point).
const SOBOL2: [u32; 32] = sobol_directions(2, 1, [1, 3]);
const SOBOL3: [u32; 32] = sobol_directions(3, 1, [1, 3, 1]);
const SOBOL4: [u32; 32] = sobol_directions(3, 2, [1, 1, 1]);
const SOBOL5: [u32; 32] = sobol_directions(4, 1, [1, 1, 3, 3]);

/// The direction numbers of Sobol's first six dimensions with their bits
/// mirrored: `sobol_dir(i, &SOBOL_REV[d])` is dimension `d`'s point with
/// its digits mirrored, the domain the Owen scramble works in.
const SOBOL_REV: [[u32; 32]; 6] = {
    let dims = [
        sobol_directions(1, 0, [1]),
        sobol_directions(1, 0, [1]),
        SOBOL2,
        SOBOL3,
        SOBOL4,
        SOBOL5,
    ];
    let mut out = [[0u32; 32]; 6];
    let mut d = 0;
    while d < 6 {
        let mut k = 0;
        while k < 32 {
            out[d][k] = if d == 0 {
                1 << k
            } else {
                dims[d][k].reverse_bits()
            };
            k += 1;
        }
        d += 1;
    }
    out
};
/// [`SOBOL_REV`] by bytes: entry `[d][j][b]` is the XOR of dimension `d`'s
/// mirrored direction numbers `8j .. 8j + 8` selected by the bits of `b`,
/// so that a point is four lookups ([`sobol_dir_bytes`]) instead of a
/// loop over the index's bits (24 KB, computed at compile time).
static SOBOL_BYTES: [[[u32; 256]; 4]; 6] = {
    let mut out = [[[0u32; 256]; 4]; 6];
    let mut d = 0;
    while d < 6 {
        let mut j = 0;
        while j < 4 {
            let mut b = 0;
            while b < 256 {
                let mut r = 0u32;
                let mut t = 0;
                while t < 8 {
                    if (b >> t) & 1 != 0 {
                        r ^= SOBOL_REV[d][8 * j + t];
                    }
                    t += 1;
                }
                out[d][j][b] = r;
                b += 1;
            }
            j += 1;
        }
        d += 1;
    }
    out
};

/// Point `i` of the dimension whose byte tables are `t` (mirrored digits):
/// the XOR of the direction numbers of `i`'s set bits, bit for bit the
/// loop over the bits it replaced (XOR is exact), by one lookup per byte; the high half only where it is not zero (a
/// branch that goes one way for every sample below 2^16). The loop ran
/// over the bits of the sample count's power-of-two block. Card, Sobol,
/// 1 thread, AMD EPYC, 5 alternated runs against the loop: 24 spp 1.044
/// -> 1.018 s; variance allocation at 12 spp (a block of 256) 0.83 ->
/// 0.80 s; images identical.
#[inline(always)]
fn sobol_dir_bytes(i: u32, t: &[[u32; 256]; 4]) -> u32 {
    let r = t[0][(i & 0xff) as usize] ^ t[1][((i >> 8) & 0xff) as usize];
    if i >> 16 == 0 {
        r
    } else {
        r ^ t[2][((i >> 16) & 0xff) as usize] ^ t[3][(i >> 24) as usize]
    }
}

/// The first light's position at the first hit: Sobol's fifth and sixth
/// dimensions, with the pixel's and the lens' one 6D point.
const SOBOL_LIGHT: u32 = dim::BOUNCE + dim::LIGHT;

/// Laine and Karras's hash (as refined by Burley 2020): a permutation of
/// 32-bit words in which each bit depends only on the bits below it.
#[inline(always)]
fn laine_karras(mut x: u32, seed: u32) -> u32 {
    x = x.wrapping_add(seed);
    x ^= x.wrapping_mul(0x6c50_b47c);
    x ^= x.wrapping_mul(0xb82f_1e52);
    x ^= x.wrapping_mul(0xc7af_e638);
    x ^= x.wrapping_mul(0x8d22_f6e6);
    x
}

/// [`laine_karras`], 8 lanes.
#[inline(always)]
fn laine_karras8(x: u32x8, seed: u32) -> u32x8 {
    let mut x = x + u32x8::splat(seed);
    x ^= x * u32x8::splat(0x6c50_b47c);
    x ^= x * u32x8::splat(0xb82f_1e52);
    x ^= x * u32x8::splat(0xc7af_e638);
    x ^= x * u32x8::splat(0x8d22_f6e6);
    x
}

/// `u32::reverse_bits`, 8 lanes (swaps of halves, bytes, nibbles, pairs, bits).
#[inline(always)]
fn reverse8(x: u32x8) -> u32x8 {
    let swap =
        |x: u32x8, m: u32, k: i32| ((x >> k) & u32x8::splat(m)) | ((x & u32x8::splat(m)) << k);
    let x = (x >> 16i32) | (x << 16i32);
    let x = swap(x, 0x00ff_00ff, 8);
    let x = swap(x, 0x0f0f_0f0f, 4);
    let x = swap(x, 0x3333_3333, 2);
    swap(x, 0x5555_5555, 1)
}

/// [`unit_u32`], 8 lanes (each top 24 bits converted exactly).
#[inline(always)]
fn unit8(x: u32x8) -> [f32; 8] {
    let top: u32x8 = x >> 8i32;
    top.to_array().map(|v| v as f32 * (1.0 / 16_777_216.0))
}

/// Nested uniform (Owen) scrambling of a 0.32 fixed-point fraction: each
/// digit flipped by a hash of the digits before it.
#[inline(always)]
pub fn owen_scramble(x: u32, seed: u32) -> u32 {
    laine_karras(x.reverse_bits(), seed).reverse_bits()
}

/// A 0.32 fixed-point fraction as an `f32` in `[0, 1)` (its top 24 bits).
#[inline(always)]
fn unit_u32(x: u32) -> f32 {
    (x >> 8) as f32 * (1.0 / 16_777_216.0)
}

/// Shirley and Chiu's concentric map of the unit square onto the unit disk
/// (area-preserving, strata stay compact).
#[inline]
pub fn concentric_disk(u: Vec2) -> Vec2 {
    let a = 2.0 * u - Vec2::ONE;
    if a.x == 0.0 && a.y == 0.0 {
        return Vec2::ZERO;
    }
    let (r, phi) = if a.x.abs() > a.y.abs() {
        (a.x, std::f32::consts::FRAC_PI_4 * (a.y / a.x))
    } else {
        (
            a.y,
            std::f32::consts::FRAC_PI_2 - std::f32::consts::FRAC_PI_4 * (a.x / a.y),
        )
    };
    Vec2::new(r * phi.cos(), r * phi.sin())
}

/// The largest `f32` below one for values that rounded up to it.
#[inline]
fn below_one(x: f32) -> f32 {
    x.min(1.0 - f32::EPSILON / 2.0)
}

#[inline]
fn toroidal(p: Vec2) -> Vec2 {
    Vec2::new(below_one(p.x - p.x.floor()), below_one(p.y - p.y.floor()))
}

/// The base-2 radical inverse of `i` (its bits mirrored after the point).
#[inline]
pub fn radical_inverse2(i: u32) -> f32 {
    (i.reverse_bits() as f64 / 4294967296.0) as f32
}

/// Point `i` of the `n`-point Hammersley set, shifted by half a stratum;
/// the pixel centre for `n = 1`.
#[inline]
pub fn hammersley(i: u32, n: u32) -> Vec2 {
    if n <= 1 {
        return Vec2::splat(0.5);
    }
    let x = (i as f32 + 0.5) / n as f32;
    let y = radical_inverse2(i) + 0.5 / n as f32;
    Vec2::new(x, y - y.floor())
}

/// The offset within the pixel of sample `i` of `n` of the default
/// (Hammersley) pattern, in `[0, 1)²`.
#[inline]
pub fn pixel_sample(i: u32, n: u32) -> Vec2 {
    hammersley(i, n)
}

pub use crate::math::rng::mix64;

/// A hash of three words (the key of a pixel, a sample, a dimension).
#[inline]
pub fn hash3(a: u64, b: u64, c: u64) -> u64 {
    mix64(a ^ mix64(b.wrapping_add(0x9e37_79b9_7f4a_7c15) ^ mix64(c)))
}

/// The key of a pixel and dimension under a seed.
#[inline]
pub fn pixel_key(seed: u64, px: u32, py: u32, d: u32) -> u64 {
    hash3(seed, ((px as u64) << 32) | py as u64, d as u64)
}

/// Two uniform numbers in `[0, 1)` from a key and a counter.
#[inline]
pub fn unit2(key: u64, ctr: u64) -> Vec2 {
    let h = mix64(key ^ ctr.wrapping_mul(0xd6e8_feb8_6659_fd93));
    Vec2::new(
        (h >> 40) as f32 * (1.0 / 16_777_216.0),
        ((h >> 16) & 0xff_ffff) as f32 * (1.0 / 16_777_216.0),
    )
}

/// A random permutation of `0..l` evaluated at `i` (Kensler, "Correlated
/// Multi-Jittered Sampling", 2013): cycle-walking a hash on the next power
/// of two.
#[inline]
pub fn permute(i: u32, l: u32, p: u32) -> u32 {
    permute_mod(i, l, p, FastMod::new(l))
}

/// [`permute`] with the final `% l` by `modl` (a [`FastMod`] of `l`).
#[inline]
fn permute_mod(mut i: u32, l: u32, p: u32, modl: FastMod) -> u32 {
    if l <= 1 {
        return 0;
    }
    let mut w = l - 1;
    w |= w >> 1;
    w |= w >> 2;
    w |= w >> 4;
    w |= w >> 8;
    w |= w >> 16;
    loop {
        i ^= p;
        i = i.wrapping_mul(0xe170_893d);
        i ^= p >> 16;
        i ^= (i & w) >> 4;
        i ^= p >> 8;
        i = i.wrapping_mul(0x0929_eb3f);
        i ^= p >> 23;
        i ^= (i & w) >> 1;
        i = i.wrapping_mul(1 | p >> 27);
        i = i.wrapping_mul(0x6935_fa69);
        i ^= (i & w) >> 11;
        i = i.wrapping_mul(0x74dc_b303);
        i ^= (i & w) >> 2;
        i = i.wrapping_mul(0x9e50_1cc3);
        i ^= (i & w) >> 2;
        i = i.wrapping_mul(0xc860_a3df);
        i &= w;
        i ^= i >> 5;
        if i < l {
            break;
        }
    }
    modl.rem(i.wrapping_add(p))
}

/// The distance of `a` and `b` on the unit torus.
#[inline]
pub fn toroidal_distance(a: Vec2, b: Vec2) -> f32 {
    let d = (a - b).abs();
    Vec2::new(d.x.min(1.0 - d.x), d.y.min(1.0 - d.y)).length()
}

/// `n` points on the unit torus, no two closer than the returned radius:
/// dart throwing (candidates rejected when closer than `r` to a placed
/// point, found through a grid of cells of side `>= r`), starting at 0.75
/// of the hexagonal packing radius and shrinking by 5% whenever 64 darts in
/// a row fail.
pub fn poisson_pattern(n: usize, seed: u64) -> (Vec<Vec2>, f32) {
    if n == 1 {
        return (vec![unit2(seed, 1)], 1.0);
    }
    let hex = (2.0 / (3f32.sqrt() * n as f32)).sqrt();
    let mut r = 0.75 * hex;
    let mut ctr = 0u64;
    'attempt: loop {
        let g = ((1.0 / r).floor() as usize).clamp(1, 1024);
        let mut cells: Vec<Vec<u32>> = vec![Vec::new(); g * g];
        let mut pts: Vec<Vec2> = Vec::with_capacity(n);
        let cell = |p: Vec2| {
            (
                ((p.x * g as f32) as usize).min(g - 1),
                ((p.y * g as f32) as usize).min(g - 1),
            )
        };
        while pts.len() < n {
            let mut placed = false;
            for _ in 0..64 {
                ctr += 1;
                let c = unit2(seed, ctr);
                let (cx, cy) = cell(c);
                let mut ok = true;
                'near: for dy in -1i64..=1 {
                    for dx in -1i64..=1 {
                        let x = (cx as i64 + dx).rem_euclid(g as i64) as usize;
                        let y = (cy as i64 + dy).rem_euclid(g as i64) as usize;
                        for &k in &cells[y * g + x] {
                            if toroidal_distance(pts[k as usize], c) < r {
                                ok = false;
                                break 'near;
                            }
                        }
                    }
                }
                if ok {
                    cells[cy * g + cx].push(pts.len() as u32);
                    pts.push(c);
                    placed = true;
                    break;
                }
            }
            if !placed {
                r *= 0.95;
                continue 'attempt;
            }
        }
        return (pts, r);
    }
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

    /// The sampler as it was before the Hammersley table, the lazy
    /// permutation and the keyed forms: every value computed from scratch.
    fn direct(sm: &Sampler, px: u32, py: u32, s: u32, d: u32) -> Vec2 {
        let n = sm.spp;
        let key = pixel_key(sm.seed, px, py, d);
        let i = if d == dim::PIXEL {
            s
        } else {
            permute_ref(s % n, n, key as u32)
        };
        match sm.kind {
            SamplerKind::Hammersley if d == dim::PIXEL => hammersley(i, n),
            SamplerKind::Hammersley => toroidal(hammersley(i, n) + unit2(key, 0x51ed)),
            SamplerKind::Grid => Vec2::new(
                ((i % sm.nx) as f32 + 0.5) / sm.nx as f32,
                ((i / sm.nx) as f32 + 0.5) / sm.ny as f32,
            ),
            SamplerKind::Jitter => {
                let u = unit2(key, s as u64 + 1);
                Vec2::new(
                    below_one(((i % sm.nx) as f32 + u.x) / sm.nx as f32),
                    below_one(((i / sm.nx) as f32 + u.y) / sm.ny as f32),
                )
            }
            SamplerKind::Poisson => {
                let pat = &sm.poisson[(key >> 7) as usize % sm.poisson.len()];
                toroidal(pat[i as usize] + unit2(key, 0x7a11))
            }
            SamplerKind::Random | SamplerKind::Adaptive => unit2(key, s as u64 + 1),
            SamplerKind::Sobol => {
                // the lens and the first light shuffle as the pixel does
                let key = if d == dim::LENS || d == SOBOL_LIGHT {
                    let shared = pixel_key(sm.seed, px, py, dim::PIXEL);
                    (key >> 32 << 32) | (shared & 0xffff_ffff)
                } else {
                    key
                };
                let (ks, kx, ky) = sobol_seeds(key);
                let m = n.next_power_of_two() - 1;
                let i = (s & !m) | (owen_scramble(s, ks) & m);
                let (x, y) = match d {
                    dim::LENS => (sobol_dir(i, &SOBOL2), sobol_dir(i, &SOBOL3)),
                    SOBOL_LIGHT => (sobol_dir(i, &SOBOL4), sobol_dir(i, &SOBOL5)),
                    _ => (sobol_matrix(i, 0), sobol_matrix(i, 1)),
                };
                Vec2::new(
                    ((owen_scramble(x, kx) >> 8) as f64 / 16_777_216.0) as f32,
                    ((owen_scramble(y, ky) >> 8) as f64 / 16_777_216.0) as f32,
                )
            }
        }
    }

    /// Dimension `d` (0 or 1) of the Sobol sequence from its generator
    /// matrix: the identity (mirrored) for the first, Pascal's triangle mod
    /// 2 for the second (digit `r` of point `i` is the parity of the sum
    /// over the index's bits `c` of `binomial(c, r)`).
    fn sobol_matrix(i: u32, d: u32) -> u32 {
        let mut x = 0u32;
        for r in 0..32u32 {
            let mut bit = 0u32;
            for c in 0..32u32 {
                let entry = if d == 0 {
                    (r == c) as u32
                } else {
                    ((c & r) == r) as u32
                };
                bit ^= entry & (i >> c) & 1;
            }
            x |= bit << (31 - r);
        }
        x
    }

    fn direct1(sm: &Sampler, px: u32, py: u32, s: u32, d: u32) -> f32 {
        let n = sm.spp;
        let key = pixel_key(sm.seed, px, py, d);
        let i = permute_ref(s % n, n, key as u32);
        let u = unit2(key, s as u64 + 1).x;
        match sm.kind {
            SamplerKind::Grid => (i as f32 + 0.5) / n as f32,
            SamplerKind::Random | SamplerKind::Adaptive => u,
            SamplerKind::Sobol => {
                let (ks, kx, _) = sobol_seeds(sm.key(px, py, d));
                let m = n.next_power_of_two() - 1;
                let i = (s & !m) | (owen_scramble(s, ks) & m);
                ((owen_scramble(sobol_matrix(i, 0), kx) >> 8) as f64 / 16_777_216.0) as f32
            }
            _ => below_one((i as f32 + u) / n as f32),
        }
    }

    /// Power-of-two `spp`: every pixel's samples of every dimension are a
    /// (0,m,2)-net (one point in each elementary interval of area 1/spp, of
    /// every shape), and stratified in 1D; other `spp` take the first
    /// samples of the next power's net (no two in one of its 1D strata).
    /// The scramble differs by pixel and dimension, the index shuffle too.
    #[test]
    fn sobol_samples_are_nets() {
        for spp in [1u32, 2, 4, 8, 16, 64, 256, 3, 12, 24, 100] {
            let sm = Sampler::new(SamplerKind::Sobol, spp, 5).unwrap();
            let m = spp.next_power_of_two().trailing_zeros();
            let full = spp.is_power_of_two();
            for (px, py) in [(0, 0), (7, 3), (511, 200)] {
                for d in [dim::PIXEL, dim::TIME, dim::bounce(1, dim::LIGHT)] {
                    let pts: Vec<Vec2> = (0..spp).map(|s| sm.get(px, py, s, d)).collect();
                    assert!(
                        pts.iter()
                            .all(|p| p.x >= 0.0 && p.x < 1.0 && p.y >= 0.0 && p.y < 1.0)
                    );
                    for a in 0..=m {
                        let (nx, ny) = (1u32 << a, 1u32 << (m - a));
                        let mut count = vec![0u32; 1 << m];
                        for p in &pts {
                            let (cx, cy) = ((p.x * nx as f32) as u32, (p.y * ny as f32) as u32);
                            count[(cy * nx + cx) as usize] += 1;
                        }
                        if full {
                            assert!(
                                count.iter().all(|&c| c == 1),
                                "spp {spp} d {d} {nx}x{ny}: {count:?}"
                            );
                        } else if a == 0 || a == m {
                            assert!(
                                count.iter().all(|&c| c <= 1),
                                "spp {spp} d {d} {nx}x{ny}: {count:?}"
                            );
                        }
                    }
                    let mut c1 = vec![0u32; 1 << m];
                    for s in 0..spp {
                        c1[(sm.get1(px, py, s, d) * (1 << m) as f32) as usize] += 1;
                    }
                    assert!(c1.iter().all(|&c| c <= 1), "1D strata {c1:?}");
                }
            }
        }
        // Decorrelated: two dimensions (and two pixels) do not repeat one
        // another's points.
        let sm = Sampler::new(SamplerKind::Sobol, 16, 5).unwrap();
        let seq = |px, d| (0..16).map(|s| sm.get(px, 0, s, d)).collect::<Vec<_>>();
        assert_ne!(seq(0, dim::LENS), seq(0, dim::TIME));
        assert_ne!(seq(0, dim::LENS), seq(1, dim::LENS));
        assert_ne!(seq(0, dim::PIXEL), seq(1, dim::PIXEL));
    }

    /// The smallest `t` for which `pts` (`2^m` points, coordinates in
    /// `[0, 1)`) is a (t,m,s)-net: every box of `2^a_1 x .. x 2^a_s`
    /// dyadic intervals with `a_1 + .. + a_s = m - t` holds `2^t` points.
    fn net_t(pts: &[Vec<f32>], m: u32) -> u32 {
        let s = pts[0].len();
        fn splits(s: usize, total: u32, out: &mut Vec<Vec<u32>>, cur: &mut Vec<u32>) {
            if cur.len() == s - 1 {
                cur.push(total);
                out.push(cur.clone());
                cur.pop();
                return;
            }
            for a in 0..=total {
                cur.push(a);
                splits(s, total - a, out, cur);
                cur.pop();
            }
        }
        (0..=m)
            .find(|&t| {
                let mut shapes = Vec::new();
                splits(s, m - t, &mut shapes, &mut Vec::new());
                shapes.iter().all(|a| {
                    let mut count = std::collections::HashMap::new();
                    for p in pts {
                        let cell: Vec<u32> = (0..s)
                            .map(|k| (p[k] * (1u32 << a[k]) as f32) as u32)
                            .collect();
                        *count.entry(cell).or_insert(0u32) += 1;
                    }
                    count.len() == 1 << (m - t) && count.values().all(|&c| c == 1 << t)
                })
            })
            .unwrap_or(m)
    }

    /// The pixel's, the lens' and the first light's samples are one 6D
    /// Sobol point per sample (one index shuffle): its projections are nets
    /// of Sobol's quality (t = the sum of the primitive polynomials' degrees
    /// less one over the dimensions: 0 for the pixel, at most 1 + 2 for the
    /// lens, 3 for pixel and lens, 8 for all six), each coordinate
    /// stratified alone (t = 0), whatever the scramble.
    #[test]
    fn sobol_pixel_lens_and_light_are_one_point() {
        let m = 8;
        for seed in [5u64, 6] {
            let sm = Sampler::new(SamplerKind::Sobol, 1 << m, seed).unwrap();
            for (px, py) in [(0, 0), (300, 17)] {
                let dims = [dim::PIXEL, dim::LENS, dim::BOUNCE + dim::LIGHT];
                let keys = dims.map(|d| sm.key(px, py, d));
                let pts: Vec<Vec<f32>> = (0..1u32 << m)
                    .map(|s| {
                        let mut v = Vec::new();
                        for (k, d) in keys.iter().zip(dims) {
                            let p = sm.get_keyed(*k, s, d);
                            v.extend([p.x, p.y]);
                        }
                        v
                    })
                    .collect();
                let proj = |ks: &[usize]| -> Vec<Vec<f32>> {
                    pts.iter()
                        .map(|p| ks.iter().map(|&k| p[k]).collect())
                        .collect()
                };
                for k in 0..6 {
                    assert_eq!(net_t(&proj(&[k]), m), 0, "coordinate {k} is not stratified");
                }
                assert_eq!(net_t(&proj(&[0, 1]), m), 0);
                assert!(net_t(&proj(&[2, 3]), m) <= 3);
                assert!(net_t(&proj(&[4, 5]), m) <= 5);
                assert!(net_t(&proj(&[0, 1, 2, 3]), m) <= 3);
                assert!(net_t(&proj(&[0, 1, 2, 3, 4, 5]), m) <= 8);
                // and the three are not the same 2D pattern shifted
                assert_ne!(proj(&[0, 1]), proj(&[2, 3]));
            }
        }
    }

    /// The digit-by-digit forms: the loop's second Sobol dimension is the
    /// generator matrix's, and the Owen scramble is a bijection that keeps
    /// each prefix of digits a function of the same prefix (nested).
    #[test]
    fn sobol_generators_and_the_scramble() {
        let mut x = 0x2545_f491u32;
        for i in (0..4096u32).chain((0..4096).map(|_| {
            x ^= x << 13;
            x ^= x >> 17;
            x ^= x << 5;
            x
        })) {
            assert_eq!(sobol0(i), sobol_matrix(i, 0), "sobol0({i})");
            assert_eq!(sobol1(i), sobol_matrix(i, 1), "sobol1({i})");
            assert_eq!(sobol_dir(i, &SOBOL_REV[0]), i);
            assert_eq!(sobol_dir(i, &SOBOL_REV[1]), sobol1(i).reverse_bits());
            // The byte tables give the loop's points, every dimension.
            for d in 0..6 {
                assert_eq!(
                    sobol_dir_bytes(i, &SOBOL_BYTES[d]),
                    sobol_dir(i, &SOBOL_REV[d]),
                    "dimension {d}, index {i}"
                );
            }
            assert_eq!(
                sobol_dir(i, &SOBOL_REV[3]),
                sobol_dir(i, &SOBOL3).reverse_bits()
            );
        }
        for seed in [0u32, 1, 0xdead_beef] {
            let mut seen = vec![false; 1 << 12];
            for v in 0..1u32 << 12 {
                let f = v << 20;
                let g = owen_scramble(f, seed);
                // the top 12 digits depend only on the top 12 digits
                assert_eq!(g >> 20, owen_scramble(f | 0xf_ffff, seed) >> 20);
                assert!(!seen[(g >> 20) as usize]);
                seen[(g >> 20) as usize] = true;
            }
        }
    }

    /// [`permute`] with its final remainder a division.
    fn permute_ref(i: u32, l: u32, p: u32) -> u32 {
        if l <= 1 {
            return 0;
        }
        let mut w = l - 1;
        w |= w >> 1;
        w |= w >> 2;
        w |= w >> 4;
        w |= w >> 8;
        w |= w >> 16;
        let mut i = i;
        loop {
            i ^= p;
            i = i.wrapping_mul(0xe170_893d);
            i ^= p >> 16;
            i ^= (i & w) >> 4;
            i ^= p >> 8;
            i = i.wrapping_mul(0x0929_eb3f);
            i ^= p >> 23;
            i ^= (i & w) >> 1;
            i = i.wrapping_mul(1 | p >> 27);
            i = i.wrapping_mul(0x6935_fa69);
            i ^= (i & w) >> 11;
            i = i.wrapping_mul(0x74dc_b303);
            i ^= (i & w) >> 2;
            i = i.wrapping_mul(0x9e50_1cc3);
            i ^= (i & w) >> 2;
            i = i.wrapping_mul(0xc860_a3df);
            i &= w;
            i ^= i >> 5;
            if i < l {
                break;
            }
        }
        (i.wrapping_add(p)) % l
    }

    #[test]
    fn fast_remainder_is_the_remainder() {
        let mut x = 0x1234_5678u32;
        for d in [
            1u32,
            2,
            3,
            5,
            7,
            12,
            16,
            24,
            100,
            1000,
            65535,
            65536,
            u32::MAX,
        ] {
            let m = FastMod::new(d);
            for k in [0u32, 1, d - 1, d, d.wrapping_add(1), u32::MAX, u32::MAX - 1] {
                assert_eq!(m.rem(k), k % d, "{k} % {d}");
            }
            for _ in 0..10_000 {
                x = x.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
                assert_eq!(m.rem(x), x % d, "{x} % {d}");
            }
        }
    }

    /// The table, the lazy permutation, the fast remainder and the keyed
    /// forms give every sampler's values bit for bit as computed directly.
    #[test]
    fn keyed_samples_equal_the_direct_ones() {
        let kinds = [
            SamplerKind::Hammersley,
            SamplerKind::Grid,
            SamplerKind::Random,
            SamplerKind::Poisson,
            SamplerKind::Jitter,
            SamplerKind::Adaptive,
            SamplerKind::Sobol,
        ];
        for kind in kinds {
            for spp in [1u32, 2, 3, 16, 24, 64] {
                let sm = Sampler::new(kind, spp, 77).unwrap();
                for (px, py) in [(0, 0), (5, 9), (511, 3)] {
                    for d in [dim::PIXEL, dim::LENS, dim::TIME, dim::bounce(2, dim::LIGHT)] {
                        let key = sm.key(px, py, d);
                        // Past spp too: the index wraps for d > 0.
                        for s in 0..spp + 2 {
                            // A Poisson pattern has spp points.
                            if kind == SamplerKind::Poisson && d == dim::PIXEL && s >= spp {
                                continue;
                            }
                            let want = direct(&sm, px, py, s, d);
                            let got = sm.get_keyed(key, s, d);
                            assert_eq!(
                                got.to_array().map(f32::to_bits),
                                want.to_array().map(f32::to_bits),
                                "{kind:?} {spp} {d} {s}"
                            );
                            assert_eq!(sm.get(px, py, s, d), got);
                            let (w1, g1) = (direct1(&sm, px, py, s, d), sm.get1_keyed(key, s));
                            assert_eq!(g1.to_bits(), w1.to_bits(), "{kind:?} {spp} {d} {s}");
                            assert_eq!(sm.get1(px, py, s, d).to_bits(), g1.to_bits());
                        }
                    }
                }
            }
        }
    }

    /// The 8-lane form is eight single samples, bit for bit, for every
    /// pattern (past `spp` too).
    #[test]
    fn eight_samples_are_eight_single_ones() {
        for kind in SamplerKind::ALL.iter().copied() {
            for spp in [1u32, 3, 8, 24, 64, 1000] {
                let sm = Sampler::new(kind, spp, 9).unwrap();
                for d in [
                    dim::PIXEL,
                    dim::LENS,
                    dim::TIME,
                    dim::BOUNCE + dim::LIGHT,
                    dim::bounce(2, 5),
                ] {
                    let key = sm.key(4, 7, d);
                    for s0 in [0u32, 5, 8, 16, spp.saturating_sub(3), spp + 11] {
                        if kind == SamplerKind::Poisson && d == dim::PIXEL && s0 + 8 > spp {
                            continue;
                        }
                        let got = sm.get_keyed8(key, s0, d);
                        for (l, g) in got.iter().enumerate() {
                            let want = sm.get_keyed(key, s0 + l as u32, d);
                            assert_eq!(
                                g.to_array().map(f32::to_bits),
                                want.to_array().map(f32::to_bits),
                                "{kind:?} spp {spp} d {d} s {}",
                                s0 + l as u32
                            );
                        }
                    }
                }
            }
        }
    }

    #[test]
    fn permute_is_a_permutation() {
        for l in [1u32, 2, 3, 7, 64, 100, 1000] {
            for p in [0u32, 1, 0xdead_beef] {
                let mut seen = vec![false; l as usize];
                for i in 0..l {
                    let j = permute(i, l, p) as usize;
                    assert!(!seen[j], "l {l} p {p}: {j} twice");
                    seen[j] = true;
                }
            }
        }
    }
}
