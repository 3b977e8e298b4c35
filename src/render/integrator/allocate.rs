//! Variance allocation (`[render] allocation = "variance"`, `strahl render
//! --allocation variance`): `spp` samples per pixel *on average*, shared
//! among the pixels by the noise each one shows, instead of `spp` in every
//! pixel.
//!
//! 1. A pilot pass traces `pilot` samples in every pixel and keeps, per
//!    pixel, the sum and the sum of squares of its samples' radiance.
//! 2. Each pixel's noise is the standard deviation of one sample *as the
//!    film shows it*: per channel the samples' variance times the square of
//!    the film encoding's slope at the pixel's mean (the sRGB curve is
//!    steep in the dark; the card's linear mapping has one slope), summed
//!    over the channels. A pilot of a few samples can miss a rare event (a
//!    pixel whose few light samples all saw the light), so the noise image
//!    is dilated (the largest value over each pixel's 3 x 3 neighbourhood),
//!    and every pixel keeps a floor of 2 % of the noise's 90th percentile.
//! 3. The budget `spp * pixels` is shared so that pixel `p` gets
//!    `n_p = clamp(c * sigma_p, pilot, cap)` samples: for independent
//!    samples the image's mean squared error `sum sigma_p^2 / n_p` is
//!    least under a fixed total when `n_p` is proportional to `sigma_p`;
//!    `c` is found by bisection so that the `n_p` sum to the budget, the
//!    counts are rounded with the remainder carried from pixel to pixel in
//!    image order, and the total is then exactly the budget. `cap` is
//!    [`ALLOCATION_MAX_FACTOR`] times `spp`.
//! 4. A second pass traces samples `pilot .. n_p` of every pixel, and the
//!    two passes' sums are added: each pixel is the mean of its own `n_p`
//!    samples, the pilot's included (the estimate is that of a pixel with
//!    `n_p` samples; the count depends on the pilot's values, a bias far
//!    below the noise it removes).
//!
//! Samples are the first `n_p` of the pixel's sequence, so the sampler must
//! be progressive: Sobol (its power-of-two prefixes are nets; the index
//! shuffle spans `cap` samples) or random; the stratified patterns are
//! made for one count and are refused. Everything is a function of the
//! pilot image, which does not depend on the thread count: images are the
//! same bit for bit on any number of threads. The allocation needs the
//! whole image's pilot, so it is not split into shards.
//!
//! ## Measured
//! The card (scenes/card.toml, 512 x 512, Sobol), RMSE in 8-bit units
//! against a 1024-spp jitter render, 2 threads, best of 3 (AMD EPYC,
//! 2026-12-22): uniform 24 spp 1.455 in 0.556 s; variance allocation at
//! 24 spp 0.891, at 11 spp 1.429 in 0.370 s, at 10 spp 1.537 in 0.347 s.
//! The business-card program's own error is 1.523 (its 64 random samples,
//! 7.3 s on one thread): strahl reaches it at about 11 spp on average
//! instead of 24. At equal samples the allocation costs more time per
//! sample (the noisy pixels are the mirror spheres, whose samples trace
//! 2.4 rays each against the image's 2.0), which is why the time gain is
//! 1.5x where the sample gain is 2.2x.
//!
//! Dead ends, measured on the card the same way:
//! - No dilation: at 10 spp RMSE 2.47 against 1.54 (the pilot's few
//!   samples miss a penumbra or a reflection's edge, and the pixel keeps
//!   the pilot's error); a 5 x 5 or 7 x 7 dilation: 1.67 / 1.78 (the
//!   samples spread too thin).
//! - A pilot of 2 (1.48 at 11 spp, and outliers of 59 levels) or of 8
//!   (1.74): 4 is the default from 11 spp on ([`Allocation::pilot_for`]).
//! - The floor (then 2 % of the mean noise): 0 % and 10 % within 0.001 of
//!   it. It is now 2 % of the 90th percentile, so that one outlier does
//!   not lift every pixel's floor (the unit test's pixel of noise 1e6 had
//!   the flat half at 12 of a mean 16 samples).
//! - Samples shared by the noise over the square root of each pixel's
//!   cost (rays per sample, counted in the pilot: the optimum for a fixed
//!   time rather than a fixed sample count): 8 % faster at equal spp and
//!   3 % more error, the same error at equal time within 1 %; not kept.
//! - Samples by a power of the noise, `sigma^g` (for a quasi-random
//!   sequence whose error falls faster than `n^-1/2` the optimum has
//!   `g < 1`): g = 0.7 / 0.8 / 0.9 / 1.15 against 1 at 10, 11, 16 and 24
//!   spp within -1 % to +2 % of the error, no consistent sign; g = 1
//!   kept.
//!
//! [`ALLOCATION_MAX_FACTOR`]: crate::scene::settings::ALLOCATION_MAX_FACTOR
//! [`Allocation::pilot_for`]: crate::scene::settings::Allocation::pilot_for

use super::wavefront::Worker;
use super::whitted::{MAX_PRIMARY, RayCounts, Slot, Tile, Whitted, ray_counts, workers};
use crate::io::part::Shard;
use crate::render::film::TileSums;
use crate::scene::{Encoding, FilmSettings};
use glam::Vec3;
use rayon::prelude::*;

/// How variance allocation shared the samples.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Spread {
    /// Samples per pixel of the pilot pass.
    pub pilot: u32,
    /// The fewest samples a pixel got.
    pub min: u32,
    /// The most samples a pixel got.
    pub max: u32,
    /// The most samples a pixel could get.
    pub cap: u32,
    /// The samples of each pixel, row by row from the top.
    #[serde(skip)]
    pub counts: Vec<u32>,
}

/// A pixel's pilot samples: the sum and the sum of squares of their
/// radiance, per channel.
#[derive(Clone, Copy, Debug, Default)]
pub struct Moments {
    /// Samples summed.
    pub n: u32,
    /// Sum of the samples' radiance.
    pub sum: Vec3,
    /// Sum of their squares.
    pub sq: Vec3,
}

/// The share of the noise's 90th percentile every pixel keeps as a floor.
pub const NOISE_FLOOR: f32 = 0.02;

/// The slope of the film's 8-bit value in linear radiance at `x`
/// (one channel).
#[inline]
fn slope(film: &FilmSettings, x: f32) -> f32 {
    let e = film.exposure;
    match film.encoding {
        Encoding::Linear => 255.0 * e,
        Encoding::Srgb => {
            // The curve's slope at the exposed value, within [0, 1] (past
            // 1 the pixel saturates; its slope at 1 keeps a pixel whose
            // samples straddle 1 from being left at the pilot).
            let v = (x * e).clamp(0.0, 1.0);
            let d = if v <= 0.003_130_8 {
                12.92
            } else {
                1.055 / 2.4 * v.powf(1.0 / 2.4 - 1.0)
            };
            255.0 * e * d
        }
    }
}

/// The standard deviation of one sample of the pixel whose pilot samples
/// are `m`, in 8-bit film units (0 for fewer than 2 samples).
pub fn noise(film: &FilmSettings, m: &Moments) -> f32 {
    if m.n < 2 {
        return 0.0;
    }
    let n = m.n as f32;
    let mean = m.sum / n;
    let var = ((m.sq - m.sum * mean) / (n - 1.0)).max(Vec3::ZERO);
    let k = Vec3::new(
        slope(film, mean.x),
        slope(film, mean.y),
        slope(film, mean.z),
    );
    let s = (var * k * k).element_sum().sqrt();
    if s.is_finite() { s } else { 0.0 }
}

/// `sigma` (a `w x h` image, row by row) with each pixel the largest value
/// of its 3 x 3 neighbourhood (clipped at the border).
pub fn dilate(sigma: &[f32], w: usize, h: usize) -> Vec<f32> {
    assert_eq!(sigma.len(), w * h);
    // Rows in parallel, each row's values its own: the same on any
    // number of threads.
    let mut rows = vec![0f32; w * h];
    rows.par_chunks_mut(w.max(1))
        .zip(sigma.par_chunks(w.max(1)))
        .for_each(|(out, r)| {
            for (x, o) in out.iter_mut().enumerate() {
                let (a, b) = (x.saturating_sub(1), (x + 1).min(w - 1));
                *o = r[a..=b].iter().fold(0f32, |m, v| m.max(*v));
            }
        });
    let mut out = vec![0f32; w * h];
    out.par_chunks_mut(w.max(1)).enumerate().for_each(|(y, o)| {
        let (a, b) = (y.saturating_sub(1), (y + 1).min(h - 1));
        for (x, v) in o.iter_mut().enumerate() {
            *v = (a..=b).fold(0f32, |m, yy| m.max(rows[yy * w + x]));
        }
    });
    out
}

/// The samples of each pixel for a budget of `spp` per pixel on average:
/// `clamp(c * sigma_p, pilot, cap)` with `c` such that they sum to
/// `spp * sigma.len()` exactly (see the module doc), `sigma` the pixels'
/// noise (non-negative), `pilot <= spp <= cap`. All pixels get `spp` where
/// no pixel shows noise.
pub fn allocate(sigma: &[f32], spp: u32, pilot: u32, cap: u32) -> Vec<u32> {
    assert!(pilot <= spp && spp <= cap);
    let n = sigma.len();
    let budget = spp as u64 * n as u64;
    let mean = sigma.iter().map(|&s| s as f64).sum::<f64>() / n.max(1) as f64;
    if mean.is_nan() || mean <= 0.0 || !mean.is_finite() {
        return vec![spp; n];
    }
    // The floor from the 90th percentile rather than the mean: one pixel's
    // outlier in the pilot (a firefly) would lift the mean and with it the
    // floor of every pixel, flattening the shares.
    let floor = {
        let mut v = sigma.to_vec();
        let k = (n * 9 / 10).min(n - 1);
        v.select_nth_unstable_by(k, |a, b| a.total_cmp(b));
        NOISE_FLOOR as f64 * v[k].max(0.0) as f64
    };
    let (lo_n, hi_n) = (pilot as f64, cap as f64);
    let target = |c: f64, s: f32| (c * (s as f64 + floor)).clamp(lo_n, hi_n);
    // The sum in fixed chunks, in parallel, the chunks' sums added in
    // order: the same total on any number of threads.
    let total = |c: f64| {
        let parts: Vec<f64> = sigma
            .par_chunks(1 << 14)
            .map(|ch| ch.iter().map(|&s| target(c, s)).sum::<f64>())
            .collect();
        parts.iter().sum::<f64>()
    };
    // Bisection on c: total(0) = pilot * n <= budget <= cap * n = total(inf).
    let want = budget as f64;
    let (mut lo, mut hi) = (0.0f64, 1.0 / mean);
    while total(hi) < want {
        hi *= 2.0;
    }
    // Until the total is within half a sample of the budget (the rest is
    // the exact fix below), at most 100 halvings.
    let mut at_hi = total(hi);
    for _ in 0..100 {
        if at_hi - want < 0.5 {
            break;
        }
        let mid = 0.5 * (lo + hi);
        let at = total(mid);
        if at < want {
            lo = mid;
        } else {
            (hi, at_hi) = (mid, at);
        }
    }
    // Round in image order with the remainder carried, then make the total
    // exact (the bisection leaves it within a sample or two).
    let mut carry = 0.5f64;
    let mut out: Vec<u32> = sigma
        .iter()
        .map(|&s| {
            let x = target(hi, s) + carry;
            let k = x.floor().clamp(lo_n, hi_n);
            carry = x - k;
            k as u32
        })
        .collect();
    let mut sum: u64 = out.iter().map(|&k| k as u64).sum();
    for k in out.iter_mut() {
        if sum < budget && *k < cap {
            let add = (cap - *k).min((budget - sum).min(u32::MAX as u64) as u32);
            *k += add;
            sum += add as u64;
        } else if sum > budget && *k > pilot {
            let sub = (*k - pilot).min((sum - budget).min(u32::MAX as u64) as u32);
            *k -= sub;
            sum -= sub as u64;
        }
        if sum == budget {
            break;
        }
    }
    debug_assert_eq!(sum, budget);
    out
}

impl Spread {
    /// The counts as an 8-bit grey image (row by row, RGB): each pixel's
    /// samples over the most any pixel got.
    pub fn map_rgb8(&self) -> Vec<u8> {
        let top = self.max.max(1) as f32;
        self.counts
            .iter()
            .flat_map(|&k| {
                let g = (k as f32 / top * 255.0 + 0.5) as u8;
                [g, g, g]
            })
            .collect()
    }
}

impl Whitted<'_> {
    /// The tiles of `shard` ([`Whitted::render_tiles`]), or with `alloc`
    /// = `(pilot, cap)` the whole image under variance allocation
    /// ([`Whitted::render_allocated`], its spread into `spread`).
    pub fn render_part<const TRANSPARENT: bool, const TEXTURES: bool, const DIST: bool>(
        &self,
        shard: Shard,
        alloc: Option<(u32, u32)>,
        progress: &(dyn Fn(u64) + Sync),
        spread: &mut Option<Spread>,
    ) -> (Vec<TileSums>, RayCounts) {
        match alloc {
            Some((pilot, cap)) => {
                self.render_allocated::<TRANSPARENT, TEXTURES, DIST>(pilot, cap, progress, spread)
            }
            None => self.render_tiles::<TRANSPARENT, TEXTURES, DIST>(shard, progress),
        }
    }

    /// The whole image under variance allocation (module doc): the pilot
    /// pass of `pilot` samples per pixel, the counts, the second pass; the
    /// tiles' sums in tile order, the rays counted, and how the samples
    /// were shared (into `spread`). `cap`: the most samples of a pixel.
    pub fn render_allocated<const TRANSPARENT: bool, const TEXTURES: bool, const DIST: bool>(
        &self,
        pilot: u32,
        cap: u32,
        progress: &(dyn Fn(u64) + Sync),
        spread: &mut Option<Spread>,
    ) -> (Vec<TileSums>, RayCounts) {
        let (w, h) = (self.width as usize, self.height as usize);
        let film = &self.scene.film;
        // The workers (and their grown buffers) serve both passes, and each
        // tile's noise is computed in the pilot's parallel loop (with the
        // dilation in parallel rows: card 11 spp, 2 threads, 8 alternated
        // runs, sorted times 0.362 / 0.385 / 0.475 s (min / median / max)
        // -> 0.353 / 0.366 / 0.421 s; images identical).
        let workers = workers();
        // 1. The pilot, with each pixel's noise.
        let pilots = self.for_tiles_with(&workers, Shard::ALL, |id, tile, wk| {
            let mut sums = self.tile_sums(id, tile);
            let mut m = vec![Moments::default(); (tile.w * tile.h) as usize];
            self.render_tile_ranges::<TRANSPARENT, TEXTURES, DIST>(
                tile,
                wk,
                &|_| (0, pilot),
                &mut sums,
                Some(&mut m),
            );
            let sigma: Vec<f32> = m.iter().map(|m| noise(film, m)).collect();
            (tile, sums, sigma)
        });
        // 2. The noise image and the counts.
        let mut sigma = vec![0f32; w * h];
        for (tile, _, s) in &pilots {
            for py in 0..tile.h as usize {
                let row = (tile.y0 as usize + py) * w + tile.x0 as usize;
                sigma[row..row + tile.w as usize]
                    .copy_from_slice(&s[py * tile.w as usize..(py + 1) * tile.w as usize]);
            }
        }
        let n = allocate(&dilate(&sigma, w, h), self.spp, pilot, cap);
        *spread = Some(Spread {
            pilot,
            min: n.iter().copied().min().unwrap_or(pilot),
            max: n.iter().copied().max().unwrap_or(pilot),
            cap,
            counts: n.clone(),
        });
        // 3. The rest of each pixel's samples.
        let n = &n;
        let rest = self.for_tiles_with(&workers, Shard::ALL, |id, tile, wk| {
            let mut sums = self.tile_sums(id, tile);
            let range = |p: u32| {
                let (px, py) = (
                    (tile.x0 + p % tile.w) as usize,
                    (tile.y0 + p / tile.w) as usize,
                );
                (pilot, n[py * w + px])
            };
            self.render_tile_ranges::<TRANSPARENT, TEXTURES, DIST>(
                tile, wk, &range, &mut sums, None,
            );
            progress(1);
            sums
        });
        let counts = ray_counts(workers);
        // 4. Both passes' sums.
        let tiles = pilots
            .into_iter()
            .zip(rest)
            .map(|((_, mut a, _), b)| {
                for (x, y) in a.sum.iter_mut().zip(&b.sum) {
                    *x += *y;
                }
                for (x, y) in a.wsum.iter_mut().zip(&b.wsum) {
                    *x += *y;
                }
                a
            })
            .collect();
        (tiles, counts)
    }

    /// Zero sums for `tile`: its pixels, or with a splatting filter what
    /// the filter reaches from them.
    fn tile_sums(&self, id: u32, tile: Tile) -> TileSums {
        if self.filter.is_pixel_box() {
            TileSums::new(id, tile.x0, tile.y0, tile.w, tile.h)
        } else {
            self.tile_block(id, tile)
        }
    }

    /// Samples `range(p)` of each pixel `p` of `tile` (its index within the
    /// tile), in passes of at most [`MAX_PRIMARY`] primary rays in pixel
    /// order, added to `sums` (each sample with weight 1 to its pixel, or
    /// splatted by the filter), and with `moments` each pixel's samples'
    /// moments.
    fn render_tile_ranges<const TRANSPARENT: bool, const TEXTURES: bool, const DIST: bool>(
        &self,
        tile: Tile,
        wk: &mut Worker,
        range: &dyn Fn(u32) -> (u32, u32),
        sums: &mut TileSums,
        mut moments: Option<&mut [Moments]>,
    ) {
        let npx = tile.w * tile.h;
        let splat = !self.filter.is_pixel_box();
        // Without moments or a splatting filter a sample's light goes
        // straight to its pixel's slot, as in a uniform tile (the second
        // pass: 0.71-0.77 -> 0.69 s on the card at 11 spp, 1 thread, against
        // a slot per sample).
        let direct = moments.is_none() && !splat;
        let mut p = 0;
        let mut s = range(0).0;
        while p < npx {
            wk.rays.clear();
            wk.paths.clear();
            wk.sample_pos.clear();
            wk.sample_px.clear();
            while p < npx && wk.rays.len() < MAX_PRIMARY {
                let hi = range(p).1;
                let end = hi.min(s.saturating_add((MAX_PRIMARY - wk.rays.len()) as u32));
                if s < end {
                    let (gx, gy) = (tile.x0 + p % tile.w, tile.y0 + p / tile.w);
                    let slot = if direct {
                        sums.wsum[p as usize] += (end - s) as f32;
                        Slot::Pixel(p)
                    } else {
                        Slot::SampleOf(p)
                    };
                    self.push_samples::<DIST>(wk, gx, gy, s, end, slot);
                }
                s = end;
                if s >= hi {
                    p += 1;
                    if p < npx {
                        s = range(p).0;
                    }
                }
            }
            if wk.rays.is_empty() {
                continue;
            }
            wk.accum.clear();
            wk.accum.resize(
                if direct { npx as usize } else { wk.rays.len() },
                Vec3::ZERO,
            );
            wk.counts.primary += wk.rays.len() as u64;
            self.waves::<TRANSPARENT, TEXTURES, DIST>(wk);
            if direct {
                for (x, v) in sums.sum.iter_mut().zip(&wk.accum) {
                    *x += *v;
                }
                continue;
            }
            let n = wk.sample_px.len();
            let (vals, pxs) = (&wk.accum[..n], &wk.sample_px[..n]);
            if splat {
                for (p, v) in wk.sample_pos[..n].iter().zip(vals) {
                    sums.splat(&self.filter, *p, *v);
                }
            }
            // A pixel's samples are consecutive: summed in registers per
            // run, then added once (added sample by sample, each addition
            // waited on the last one's store: 5 ns a sample).
            let mut k = 0;
            while k < n {
                let px = pxs[k];
                let (mut sum, mut sq, k0) = (Vec3::ZERO, Vec3::ZERO, k);
                while k < n && pxs[k] == px {
                    let v = vals[k];
                    sum += v;
                    sq += v * v;
                    k += 1;
                }
                let c = (k - k0) as u32;
                if let Some(m) = moments.as_deref_mut() {
                    let m = &mut m[px as usize];
                    m.n += c;
                    m.sum += sum;
                    m.sq += sq;
                }
                if !splat {
                    sums.sum[px as usize] += sum;
                    sums.wsum[px as usize] += c as f32;
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::render::film::srgb_encode;

    #[test]
    fn the_counts_sum_to_the_budget_and_follow_the_noise() {
        // A flat half (no noise) and a noisy half, one pixel very noisy.
        let mut sigma = vec![0f32; 64 * 64];
        for (i, s) in sigma.iter_mut().enumerate() {
            if i % 64 >= 32 {
                *s = 1.0 + (i % 7) as f32;
            }
        }
        sigma[100] = 1e6;
        for (spp, pilot) in [(16u32, 4u32), (24, 8), (7, 2), (64, 16), (16, 16)] {
            let cap = spp * 16;
            let n = allocate(&sigma, spp, pilot, cap);
            assert_eq!(
                n.iter().map(|&k| k as u64).sum::<u64>(),
                spp as u64 * sigma.len() as u64,
                "spp {spp}"
            );
            assert!(n.iter().all(|&k| (pilot..=cap).contains(&k)), "spp {spp}");
            if pilot < spp {
                assert_eq!(n[100], cap, "the noisiest pixel is capped");
                // The flat half (only the floor of the noise) stays below
                // every noisy pixel and near the pilot; the noisy half takes
                // more, growing with the noise.
                let flat = (0..n.len()).filter(|i| i % 64 < 32 && *i != 100);
                let noisy = (0..n.len()).filter(|i| i % 64 >= 32);
                let flat_max = flat.map(|i| n[i]).max().unwrap();
                let noisy_min = noisy.map(|i| n[i]).min().unwrap();
                assert!(flat_max <= noisy_min, "spp {spp}: {flat_max} {noisy_min}");
                assert!(flat_max <= pilot + spp / 4, "spp {spp}: {flat_max}");
                // (noise 7, 2 and 1 at pixels 97, 99, 98)
                assert!(
                    n[97] > n[99] && n[99] > n[98],
                    "spp {spp}: {:?}",
                    &n[96..104]
                );
            } else {
                assert!(n.iter().all(|&k| k == spp));
            }
        }
        // No noise anywhere: uniform.
        assert_eq!(allocate(&[0.0; 10], 8, 2, 128), vec![8; 10]);
        // Uniform noise: uniform (within the rounding of one sample).
        let n = allocate(&[3.0; 100], 10, 2, 160);
        assert!(n.iter().all(|&k| k == 10), "{n:?}");
    }

    #[test]
    fn dilation_takes_the_neighbourhoods_largest() {
        let mut s = vec![0f32; 5 * 4];
        s[2 * 5 + 2] = 3.0;
        s[0] = 1.0;
        let d = dilate(&s, 5, 4);
        for y in 0..4 {
            for x in 0..5 {
                let want = if (1..=3).contains(&x) && (1..=3).contains(&y) {
                    3.0
                } else if x <= 1 && y <= 1 {
                    1.0
                } else {
                    0.0
                };
                assert_eq!(d[y * 5 + x], want, "{x} {y}");
            }
        }
    }

    #[test]
    fn noise_is_the_sample_deviation_on_the_film() {
        let film = FilmSettings {
            encoding: Encoding::Linear,
            exposure: 0.5,
            offset: 13.0,
            wrap: false,
        };
        // Samples 0 and 1 in one channel: deviation sqrt(1/2) in radiance.
        let m = Moments {
            n: 2,
            sum: Vec3::new(1.0, 0.0, 0.0),
            sq: Vec3::new(1.0, 0.0, 0.0),
        };
        let want = 0.5f32.sqrt() * 255.0 * 0.5;
        assert!((noise(&film, &m) - want).abs() < 1e-3 * want);
        assert_eq!(noise(&film, &Moments { n: 1, ..m }), 0.0);
        // sRGB: the same spread reads larger in the dark than in the light.
        let srgb = FilmSettings {
            encoding: Encoding::Srgb,
            exposure: 1.0,
            ..film
        };
        let at = |c: f32| Moments {
            n: 2,
            sum: Vec3::splat(2.0 * c),
            sq: Vec3::splat((c - 0.01).powi(2) + (c + 0.01).powi(2)),
        };
        assert!(noise(&srgb, &at(0.05)) > 2.0 * noise(&srgb, &at(0.8)));
        // Against the curve's difference quotient.
        let (c, e) = (0.3f32, 1e-3f32);
        let dq = (srgb_encode(c + e) - srgb_encode(c - e)) / (2.0 * e) * 255.0;
        assert!((slope(&srgb, c) - dq).abs() < 1e-2 * dq);
    }
}
