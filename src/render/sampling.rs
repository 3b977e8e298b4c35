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
        pixel_key(self.seed, px, py, d)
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
    /// (`key` is [`Sampler::key`]`(px, py, d)`).
    #[inline]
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
        }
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
            _ => below_one((i() as f32 + u) / n as f32),
        }
    }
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
        }
    }

    fn direct1(sm: &Sampler, px: u32, py: u32, s: u32, d: u32) -> f32 {
        let n = sm.spp;
        let key = pixel_key(sm.seed, px, py, d);
        let i = permute_ref(s % n, n, key as u32);
        let u = unit2(key, s as u64 + 1).x;
        match sm.kind {
            SamplerKind::Grid => (i as f32 + 0.5) / n as f32,
            SamplerKind::Random | SamplerKind::Adaptive => u,
            _ => below_one((i as f32 + u) / n as f32),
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
