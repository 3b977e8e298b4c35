//! Whitted ray tracing on wavefronts: the integrator ([`Whitted`]), its
//! image loop and its tiles of fixed samples per pixel.
//!
//! The image is cut into tiles of [`TILE`]² pixels; rayon spreads bands of
//! tiles over the threads, each thread with one [`Worker`]. A tile's
//! samples are traced in passes of at most [`MAX_PRIMARY`] primary rays by
//! the shared wavefront loop ([`super::wavefront`]): mirror and refraction
//! rays, point and directional lights, transparent shadows. With a
//! splatting filter each sample is added to the pixels within the filter's
//! reach (a band's block, summed in band order).
//!
//! The same integrator runs the distribution path
//! ([`super::distribution`]: lens, time, area lights, glossy reflection,
//! const `DIST`) and adaptive sampling ([`super::adaptive`]).
//!
//! `TRANSPARENT` and `TEXTURES` are const parameters: a scene without
//! transmissive materials compiles to the single any-hit shadow pass with no
//! refraction code; one without textures has no texture lookup.

use super::wavefront::PathState;
use crate::render::camera::Camera;
use crate::render::film::Film;
use crate::render::filter::Filter;
use crate::render::motion::MotionLayer;
use crate::render::sampling::{AdaptiveOptions, Sampler, dim};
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

/// A padded block of the image: weighted sums of splatted samples.
pub struct Splat {
    /// Image coordinates of element 0.
    x0: i64,
    y0: i64,
    w: usize,
    h: usize,
    sum: Vec<Vec3>,
    wsum: Vec<f32>,
}

impl Splat {
    fn new(x0: i64, y0: i64, w: usize, h: usize) -> Self {
        Splat {
            x0,
            y0,
            w,
            h,
            sum: vec![Vec3::ZERO; w * h],
            wsum: vec![0.0; w * h],
        }
    }

    /// Add the sample `l` at film position `p` to every pixel within the
    /// filter's radius.
    #[inline]
    fn add(&mut self, f: &Filter, p: Vec2, l: Vec3) {
        let r = f.radius;
        let (xa, xb) = (
            (p.x - 0.5 - r).ceil() as i64,
            (p.x - 0.5 + r).floor() as i64,
        );
        let (ya, yb) = (
            (p.y - 0.5 - r).ceil() as i64,
            (p.y - 0.5 + r).floor() as i64,
        );
        for y in ya.max(self.y0)..=yb.min(self.y0 + self.h as i64 - 1) {
            let wy = f.eval1(y as f32 + 0.5 - p.y);
            if wy <= 0.0 {
                continue;
            }
            let row = (y - self.y0) as usize * self.w;
            for x in xa.max(self.x0)..=xb.min(self.x0 + self.w as i64 - 1) {
                let w = wy * f.eval1(x as f32 + 0.5 - p.x);
                if w > 0.0 {
                    let k = row + (x - self.x0) as usize;
                    self.sum[k] += l * w;
                    self.wsum[k] += w;
                }
            }
        }
    }
}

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
    /// Render the image; `progress` is called with 1 after every tile.
    /// `DIST`: every sample draws its lens position, time, light positions
    /// and glossy directions (distribution ray tracing); without it the
    /// pinhole, the shutter's opening and the lights' centres are used and
    /// no random number is drawn.
    pub fn render<const TRANSPARENT: bool, const TEXTURES: bool, const DIST: bool>(
        &self,
        progress: &(dyn Fn(u64) + Sync),
    ) -> (Film, RayCounts) {
        let (w, h) = (self.width, self.height);
        let mut film = Film::new(w, h);
        let workers: Vec<Mutex<Worker>> = (0..rayon::current_num_threads())
            .map(|_| Mutex::new(Worker::default()))
            .collect();
        let band_len = w as usize * TILE as usize;
        let splat = self.adaptive.is_none() && !self.filter.is_pixel_box();
        if !splat {
            let scale = if self.adaptive.is_some() {
                1.0
            } else {
                1.0 / self.spp as f32
            };
            film.pixels
                .par_chunks_mut(band_len)
                .enumerate()
                .for_each(|(b, band)| {
                    let slot = rayon::current_thread_index().unwrap_or(0) % workers.len();
                    let mut guard = workers[slot].lock().unwrap_or_else(|e| e.into_inner());
                    let wk = &mut *guard;
                    let y0 = b as u32 * TILE;
                    let th = TILE.min(h - y0);
                    for x0 in (0..w).step_by(TILE as usize) {
                        let tile = Tile {
                            x0,
                            y0,
                            w: TILE.min(w - x0),
                            h: th,
                        };
                        match self.adaptive {
                            Some(a) => self
                                .render_tile_adaptive::<TRANSPARENT, TEXTURES, DIST>(tile, &a, wk),
                            None => self.render_tile::<TRANSPARENT, TEXTURES, DIST>(tile, wk, None),
                        }
                        for py in 0..tile.h as usize {
                            for px in 0..tile.w as usize {
                                band[py * w as usize + x0 as usize + px] =
                                    wk.accum[py * tile.w as usize + px] * scale;
                            }
                        }
                        progress(1);
                    }
                });
        } else {
            // Splatting filters: each band of tiles fills a block padded by
            // the filter's reach; the blocks are summed in band order, so
            // the image does not depend on the thread count.
            let reach = self.filter.reach() as i64;
            let bands = h.div_ceil(TILE) as usize;
            let blocks: Vec<Splat> = (0..bands)
                .into_par_iter()
                .map(|b| {
                    let slot = rayon::current_thread_index().unwrap_or(0) % workers.len();
                    let mut guard = workers[slot].lock().unwrap_or_else(|e| e.into_inner());
                    let wk = &mut *guard;
                    let y0 = b as u32 * TILE;
                    let th = TILE.min(h - y0);
                    let mut block = Splat::new(
                        -reach,
                        y0 as i64 - reach,
                        w as usize + 2 * reach as usize,
                        th as usize + 2 * reach as usize,
                    );
                    for x0 in (0..w).step_by(TILE as usize) {
                        let tile = Tile {
                            x0,
                            y0,
                            w: TILE.min(w - x0),
                            h: th,
                        };
                        self.render_tile::<TRANSPARENT, TEXTURES, DIST>(tile, wk, Some(&mut block));
                        progress(1);
                    }
                    block
                })
                .collect();
            let mut all = Splat::new(0, 0, w as usize, h as usize);
            for bl in &blocks {
                for y in 0..bl.h {
                    let iy = bl.y0 + y as i64;
                    if iy < 0 || iy >= h as i64 {
                        continue;
                    }
                    for x in 0..bl.w {
                        let ix = bl.x0 + x as i64;
                        if ix < 0 || ix >= w as i64 {
                            continue;
                        }
                        let k = iy as usize * w as usize + ix as usize;
                        all.sum[k] += bl.sum[y * bl.w + x];
                        all.wsum[k] += bl.wsum[y * bl.w + x];
                    }
                }
            }
            for (p, (s, ws)) in film.pixels.iter_mut().zip(all.sum.iter().zip(&all.wsum)) {
                *p = if *ws > 0.0 { *s / *ws } else { Vec3::ZERO };
            }
        }
        let mut counts = RayCounts::default();
        for wk in workers {
            counts.add(&wk.into_inner().unwrap_or_else(|e| e.into_inner()).counts);
        }
        (film, counts)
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
        mut block: Option<&mut Splat>,
    ) {
        let npx = (tile.w * tile.h) as usize;
        wk.accum.clear();
        wk.accum.resize(npx, Vec3::ZERO);
        let per_pass = (MAX_PRIMARY / npx).max(1) as u32;
        let ior = self.scene.settings.ior;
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
                    for s in s0..s1 {
                        let o = self.sampler.get(gx, gy, s, dim::PIXEL);
                        let x = gx as f32 + o.x;
                        let y = gy as f32 + o.y;
                        let (ray, time) = self.primary::<DIST>(x, y, gx, gy, s);
                        let slot = if block.is_some() {
                            wk.sample_pos.push(Vec2::new(x, y));
                            wk.sample_pos.len() as u32 - 1
                        } else {
                            pixel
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
                    b.add(&self.filter, *p, *l);
                }
            }
            s0 = s1;
        }
    }
}
