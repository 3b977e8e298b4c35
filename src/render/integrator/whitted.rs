//! Whitted ray tracing on wavefronts: the integrator ([`Whitted`]), its
//! image loop and its tiles of fixed samples per pixel.
//!
//! The image is cut into tiles of [`TILE`]² pixels; rayon spreads bands of
//! tiles over the threads, each thread with one [`Worker`]. A tile's
//! samples are traced in passes of at most [`MAX_PRIMARY`] primary rays by
//! the shared wavefront loop ([`super::wavefront`]): mirror and refraction
//! rays, point and directional lights, transparent shadows. With a
//! splatting filter each sample is added to the pixels within the filter's
//! reach: the tile's own block, padded by the reach. The tiles' sums are
//! added into the image in tile order ([`Sums`]), whichever thread (or
//! shard, `strahl render --shard`) rendered them.
//!
//! The same integrator runs the distribution path
//! ([`super::distribution`]: lens, time, area lights, glossy reflection,
//! const `DIST`) and adaptive sampling ([`super::adaptive`]).
//!
//! `TRANSPARENT` and `TEXTURES` are const parameters: a scene without
//! transmissive materials compiles to the single any-hit shadow pass with no
//! refraction code; one without textures has no texture lookup.

use super::wavefront::PathState;
use crate::io::part::Shard;
use crate::render::camera::Camera;
use crate::render::film::{Film, Sums, TileSums};
use crate::render::filter::Filter;
use crate::render::motion::MotionLayer;
use crate::render::sampling::{AdaptiveOptions, Sampler, SamplerKind, dim};
use crate::render::tracer::SceneTracer;
use crate::scene::Scene;
use crate::trace::stream::StreamPolicy;
use glam::{Vec2, Vec3};
use rayon::prelude::*;
use std::sync::Mutex;

pub use super::distribution::glossy;
pub use super::wavefront::{
    MAX_CROSSINGS, MAX_PRIMARY, MAX_WAVE, MIN_WEIGHT, OffsetMode, RayCounts, Worker,
};
pub use crate::scene::settings::TILE;

/// A rectangle of the image.
#[derive(Clone, Copy, Debug)]
pub struct Tile {
    /// The left column.
    pub x0: u32,
    /// The top row.
    pub y0: u32,
    /// Width in pixels.
    pub w: u32,
    /// Height in pixels.
    pub h: u32,
}

/// The integrator for one render: the scene, its tracer and the camera.
pub struct Whitted<'a> {
    /// The scene.
    pub scene: &'a Scene,
    /// The static scene's intersector.
    pub tracer: &'a dyn SceneTracer,
    /// The camera, set up for the image size.
    pub camera: Camera,
    /// Image width, in pixels.
    pub width: u32,
    /// Image height, in pixels.
    pub height: u32,
    /// Samples per pixel.
    pub spp: u32,
    /// Reflection and refraction bounces.
    pub max_depth: u32,
    /// Where secondary rays start.
    pub offset: OffsetMode,
    /// How wavefronts are cut into packets or single rays.
    pub policy: StreamPolicy,
    /// The pixel pattern and the random numbers of the distribution effects.
    pub sampler: &'a Sampler,
    /// The reconstruction filter.
    pub filter: Filter,
    /// Adaptive sampling instead of a fixed number of samples per pixel.
    pub adaptive: Option<AdaptiveOptions>,
    /// The moving objects, traced per ray at its time; `None` when nothing moves.
    pub motion: Option<&'a MotionLayer>,
    /// The exposure interval `[open, close]`.
    pub shutter: [f32; 2],
}

impl Whitted<'_> {
    /// Render the image; `progress` is called with 1 after every tile:
    /// [`Whitted::render_tiles`] of every tile, assembled in tile order and
    /// resolved ([`Sums`]).
    pub fn render<const TRANSPARENT: bool, const TEXTURES: bool, const DIST: bool>(
        &self,
        progress: &(dyn Fn(u64) + Sync),
    ) -> (Film, RayCounts) {
        let (tiles, counts) =
            self.render_tiles::<TRANSPARENT, TEXTURES, DIST>(Shard::ALL, progress);
        (
            Sums::assemble(self.width, self.height, &tiles).resolve(),
            counts,
        )
    }

    /// Render the tiles of `shard` (those whose index is `k` mod `n`), in
    /// tile order: each tile's sums over the pixels its samples touch.
    /// `DIST`: every sample draws its lens position, time, light positions
    /// and glossy directions (distribution ray tracing); without it the
    /// pinhole, the shutter's opening and the lights' centres are used and
    /// no random number is drawn. A tile's sums depend on the tile alone,
    /// not on the thread that renders it, nor on the shard.
    pub fn render_tiles<const TRANSPARENT: bool, const TEXTURES: bool, const DIST: bool>(
        &self,
        shard: Shard,
        progress: &(dyn Fn(u64) + Sync),
    ) -> (Vec<TileSums>, RayCounts) {
        let splat = self.adaptive.is_none() && !self.filter.is_pixel_box();
        // Without splatting a pixel's weight is its sample count (the
        // adaptive sampler's pixel is its mean already: weight 1).
        let weight = if self.adaptive.is_some() {
            1.0
        } else {
            self.spp as f32
        };
        self.for_tiles(shard, |id, tile, wk| {
            let sums = if splat {
                let mut block = self.tile_block(id, tile);
                self.render_tile::<TRANSPARENT, TEXTURES, DIST>(tile, wk, Some(&mut block));
                block
            } else {
                match self.adaptive {
                    Some(a) => {
                        self.render_tile_adaptive::<TRANSPARENT, TEXTURES, DIST>(tile, &a, wk)
                    }
                    None => self.render_tile::<TRANSPARENT, TEXTURES, DIST>(tile, wk, None),
                }
                let n = (tile.w * tile.h) as usize;
                TileSums {
                    tile: id,
                    x0: tile.x0,
                    y0: tile.y0,
                    w: tile.w,
                    h: tile.h,
                    sum: wk.accum[..n].to_vec(),
                    wsum: vec![weight; n],
                }
            };
            progress(1);
            sums
        })
    }

    /// `f(id, tile, worker)` for every tile of `shard`, in parallel (one
    /// [`Worker`] per thread), its results in tile order, and the rays the
    /// workers counted.
    pub(super) fn for_tiles<T: Send>(
        &self,
        shard: Shard,
        f: impl Fn(u32, Tile, &mut Worker) -> T + Sync,
    ) -> (Vec<T>, RayCounts) {
        let workers = workers();
        let out = self.for_tiles_with(&workers, shard, f);
        (out, ray_counts(workers))
    }

    /// [`Whitted::for_tiles`] with the workers given (one per thread, kept
    /// from pass to pass with their grown buffers).
    pub(super) fn for_tiles_with<T: Send>(
        &self,
        workers: &[Mutex<Worker>],
        shard: Shard,
        f: impl Fn(u32, Tile, &mut Worker) -> T + Sync,
    ) -> Vec<T> {
        let (w, h) = (self.width, self.height);
        let across = w.div_ceil(TILE);
        let ids: Vec<u32> = (0..self.tile_count())
            .filter(|&i| shard.owns(i))
            .map(|i| i as u32)
            .collect();
        ids.par_iter()
            .map(|&id| {
                let slot = rayon::current_thread_index().unwrap_or(0) % workers.len();
                let mut guard = workers[slot].lock().unwrap_or_else(|e| e.into_inner());
                let (x0, y0) = ((id % across) * TILE, (id / across) * TILE);
                let tile = Tile {
                    x0,
                    y0,
                    w: TILE.min(w - x0),
                    h: TILE.min(h - y0),
                };
                f(id, tile, &mut guard)
            })
            .collect()
    }

    /// Zero sums over what a splatting filter reaches from `tile`: the
    /// tile padded by the filter's reach, clipped to the image.
    pub(super) fn tile_block(&self, id: u32, tile: Tile) -> TileSums {
        let (w, h, reach) = (self.width, self.height, self.filter.reach());
        let (bx, by) = (tile.x0.saturating_sub(reach), tile.y0.saturating_sub(reach));
        TileSums::new(
            id,
            bx,
            by,
            (tile.x0 + tile.w + reach).min(w) - bx,
            (tile.y0 + tile.h + reach).min(h) - by,
        )
    }

    /// The tiles of the image, for progress counts.
    pub fn tile_count(&self) -> u64 {
        self.width.div_ceil(TILE) as u64 * self.height.div_ceil(TILE) as u64
    }

    /// Radiance summed over the samples of each pixel of `tile`, into
    /// `wk.accum`; with a splatting filter, each sample splatted into `block`.
    pub fn render_tile<const TRANSPARENT: bool, const TEXTURES: bool, const DIST: bool>(
        &self,
        tile: Tile,
        wk: &mut Worker,
        mut block: Option<&mut TileSums>,
    ) {
        let npx = (tile.w * tile.h) as usize;
        wk.accum.clear();
        wk.accum.resize(npx, Vec3::ZERO);
        let per_pass = (MAX_PRIMARY / npx).max(1) as u32;
        let mut s0 = 0;
        while s0 < self.spp {
            let s1 = self.spp.min(s0 + per_pass);
            wk.rays.clear();
            wk.paths.clear();
            wk.sample_pos.clear();
            for py in 0..tile.h {
                for px in 0..tile.w {
                    let pixel = py * tile.w + px;
                    let (gx, gy) = (tile.x0 + px, tile.y0 + py);
                    let slot = if block.is_some() {
                        Slot::Sample
                    } else {
                        Slot::Pixel(pixel)
                    };
                    self.push_samples::<DIST>(wk, gx, gy, s0, s1, slot);
                }
            }
            if block.is_some() {
                wk.accum.clear();
                wk.accum.resize(wk.sample_pos.len(), Vec3::ZERO);
            }
            wk.counts.primary += wk.rays.len() as u64;
            self.waves::<TRANSPARENT, TEXTURES, DIST>(wk);
            if let Some(b) = block.as_deref_mut() {
                for (p, l) in wk.sample_pos.iter().zip(&wk.accum) {
                    b.splat(&self.filter, *p, *l);
                }
            }
            s0 = s1;
        }
    }

    /// Push the primary rays of samples `s_lo .. s_hi` of pixel `(gx, gy)`
    /// onto `wk.rays` and `wk.paths`, each with its slot (`slot`). Sobol
    /// samples of the pixel and the lens are drawn 8 at a time (as vectors,
    /// the same values); the other patterns one by one (batched, the random
    /// sampler's loop was 5 % slower).
    #[inline(always)]
    pub(super) fn push_samples<const DIST: bool>(
        &self,
        wk: &mut Worker,
        gx: u32,
        gy: u32,
        s_lo: u32,
        s_hi: u32,
        slot: Slot,
    ) {
        let batched = self.sampler.kind == SamplerKind::Sobol;
        let ior = self.scene.settings.ior;
        let key = self.sampler.key(gx, gy, dim::PIXEL);
        let keys = self.pixel_keys::<DIST>(gx, gy);
        let mut pix = [Vec2::ZERO; 8];
        let mut lens = [Vec2::ZERO; 8];
        let first = wk.rays.len();
        for s in s_lo..s_hi {
            let (ray, time, x, y) = if batched {
                let l = ((s - s_lo) % 8) as usize;
                // (a last group of fewer than 8 draws lanes past `s_hi`
                // too, and does not use them)
                if l == 0 {
                    pix = self.sampler.get_keyed8(key, s, dim::PIXEL);
                    if DIST {
                        lens = self.sampler.get_keyed8(keys.lens, s, dim::LENS);
                    }
                }
                let (x, y) = (gx as f32 + pix[l].x, gy as f32 + pix[l].y);
                let (ray, time) = self.primary_lens_raw::<DIST>(x, y, lens[l], &keys, s);
                (ray, time, x, y)
            } else {
                let o = self.sampler.get_keyed(key, s, dim::PIXEL);
                let (x, y) = (gx as f32 + o.x, gy as f32 + o.y);
                let (ray, time) = self.primary_keyed_raw::<DIST>(x, y, &keys, s);
                (ray, time, x, y)
            };
            let slot = match slot {
                Slot::Pixel(p) => p,
                Slot::Sample => {
                    wk.sample_pos.push(Vec2::new(x, y));
                    wk.sample_pos.len() as u32 - 1
                }
                Slot::SampleOf(p) => {
                    wk.sample_pos.push(Vec2::new(x, y));
                    wk.sample_px.push(p);
                    wk.sample_pos.len() as u32 - 1
                }
            };
            wk.rays.push(ray);
            wk.paths.push(PathState {
                weight: Vec3::ONE,
                pixel: slot,
                ior,
                sigma: 0.0,
                gx,
                gy,
                sample: s,
                time,
            });
        }
        crate::render::camera::normalize_dirs(&mut wk.rays[first..]);
    }
}

/// Where a primary sample's light is added ([`Whitted::push_samples`]).
#[derive(Clone, Copy, Debug)]
pub(super) enum Slot {
    /// To its pixel's slot (the index within the tile).
    Pixel(u32),
    /// To a slot of its own, its film position in `wk.sample_pos`.
    Sample,
    /// To a slot of its own, its film position in `wk.sample_pos` and
    /// its pixel (the index within the tile) in `wk.sample_px`.
    SampleOf(u32),
}

/// One [`Worker`] per thread of the current pool.
pub(super) fn workers() -> Vec<Mutex<Worker>> {
    (0..rayon::current_num_threads())
        .map(|_| Mutex::new(Worker::default()))
        .collect()
}

/// The rays `workers` counted, all together.
pub(super) fn ray_counts(workers: Vec<Mutex<Worker>>) -> RayCounts {
    let mut counts = RayCounts::default();
    for wk in workers {
        counts.add(&wk.into_inner().unwrap_or_else(|e| e.into_inner()).counts);
    }
    counts
}
