//! Whitted ray tracing on wavefronts.
//!
//! The image is cut into tiles of [`TILE`]² pixels; rayon spreads bands of
//! tiles over the threads, each thread with one [`Worker`] (its buffers and
//! bumpalo arena, reused from tile to tile: no allocation per ray or per
//! tile once they have grown). Per tile, instead of recursing per pixel:
//!
//! 1. the primary rays of all its pixel samples form a wavefront, each ray
//!    with its weight (throughput), its pixel and the medium it travels in
//!    (refractive index and absorption);
//! 2. the wavefront is traced for closest hits, as packets of 8
//!    neighbouring rays in tile order by default (the policy is a
//!    [`StreamPolicy`]: packets where measured coherent, sorted, single);
//! 3. each hit is shaded: ambient `r_a L_a`, and for every light in front
//!    of the surface a shadow ray carrying the unblocked contribution
//!    `w L_i (r_d <n,l> + r_s <v_r,l>^s)`; a reflection ray with weight
//!    `w r_r` and a refraction ray with weight `w r_t` (Snell's law with
//!    the index of the medium the ray is in; total internal reflection
//!    moves `r_t` to the reflection ray) go to the next wavefront;
//! 4. the shadow wavefront, grouped by light so that packets go to one
//!    light, is traced: one any-hit pass, or, where the
//!    scene has transmissive materials, the lecture's transparent shadows:
//!    closest hits repeated through transmissive surfaces, each crossing
//!    multiplying the contribution by `r_t` and each exit from a volume by
//!    `exp(-sigma * len)` of the length inside, so that an object crossed
//!    once in and once out gives `V = r_t² exp(-len sigma)`, and several
//!    objects multiply (no refraction of shadow rays);
//! 5. the next wavefront is traced, until the depth limit or until it is empty.
//!
//! Secondary rays start at the hit point offset along the geometric normal
//! ([`crate::render::offset`]), at `tmin = 0`. Every contribution is added
//! to its pixel in wavefront order, which does not depend on the thread
//! count: images are bitwise identical for any number of threads.
//!
//! `TRANSPARENT` and `TEXTURES` are const parameters: a scene without
//! transmissive materials compiles to the single any-hit shadow pass with no
//! refraction code; one without textures has no texture lookup.

use crate::math::{Hit, Ray};
use crate::render::camera::Camera;
use crate::render::film::Film;
use crate::render::filter::Filter;
use crate::render::lights::basis;
use crate::render::motion::MotionLayer;
use crate::render::offset::offset_ray_origin;
use crate::render::sampling::{AdaptiveOptions, Interpolation, Sampler, dim};
use crate::render::shading::{phong, reflect, refract};
use crate::render::tracer::{Query, SceneTracer, Surf};
use crate::scene::{Background, Scene};
use crate::trace::stream::StreamPolicy;
use bumpalo::Bump;
use glam::{Vec2, Vec3};
use rayon::prelude::*;
use std::sync::Mutex;

/// The side of a tile, in pixels.
pub const TILE: u32 = 16;
/// The most primary rays in one pass over a tile (a tile's samples are
/// split into passes of at most this many).
pub const MAX_PRIMARY: usize = 4096;
/// Transmissive surfaces a shadow ray is followed through before it counts
/// as blocked.
pub const MAX_CROSSINGS: u32 = 16;
/// Secondary rays whose weight is below this in every channel are not
/// spawned; shadow rays whose contribution falls below it are dropped.
pub const MIN_WEIGHT: f32 = 1e-4;
/// The largest wavefront of a tile pass; rays beyond it are dropped (and
/// counted), which bounds memory for scenes whose rays split at every bounce.
pub const MAX_WAVE: usize = 1 << 20;

/// How secondary rays avoid hitting the surface they leave.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum OffsetMode {
    /// Wächter and Binder 2019: the origin moved off the surface by ulps.
    Robust,
    /// The origin at the hit point and `tmin` a global epsilon (the
    /// classic remedy, for comparison: it fails far from the origin).
    Epsilon(f32),
}

/// Rays traced, by kind.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct RayCounts {
    pub primary: u64,
    /// Every shadow ray traced, including the continuations of transparent
    /// shadow rays past a transmissive surface.
    pub shadow: u64,
    pub reflection: u64,
    pub refraction: u64,
    /// Rays not spawned because a wavefront reached [`MAX_WAVE`].
    pub dropped: u64,
}

impl RayCounts {
    pub fn total(&self) -> u64 {
        self.primary + self.shadow + self.reflection + self.refraction
    }

    pub fn add(&mut self, o: &RayCounts) {
        self.primary += o.primary;
        self.shadow += o.shadow;
        self.reflection += o.reflection;
        self.refraction += o.refraction;
        self.dropped += o.dropped;
    }
}

/// A ray of the radiance wavefront: what it carries besides the ray.
#[derive(Clone, Copy, Debug)]
struct PathState {
    weight: Vec3,
    /// The slot its light is added to: the pixel within the tile (box
    /// filter), the sample of the pass (other filters), the node (adaptive).
    pixel: u32,
    /// Refractive index of the medium the ray travels in.
    ior: f32,
    /// Absorption of that medium.
    sigma: f32,
    /// The image pixel (adaptive: the lattice node) and the sample, which
    /// key the sample's random numbers; and the sample's time.
    gx: u32,
    gy: u32,
    sample: u32,
    time: f32,
}

/// A ray of the shadow wavefront.
#[derive(Clone, Copy, Debug)]
struct ShadowState {
    /// The contribution if the rest of the segment is clear.
    contrib: Vec3,
    pixel: u32,
    /// Distance from the shading point to the current origin.
    dist: f32,
    /// Distance from the shading point to the last transmissive crossing.
    last: f32,
    /// The light the ray goes to.
    light: u32,
    /// The time of the sample (moving occluders).
    time: f32,
}

/// One thread's buffers, reused from tile to tile.
#[derive(Default)]
pub struct Worker {
    arena: Bump,
    rays: Vec<Ray>,
    paths: Vec<PathState>,
    next_rays: Vec<Ray>,
    next_paths: Vec<PathState>,
    hits: Vec<Hit>,
    surfs: Vec<Surf>,
    occluded: Vec<bool>,
    shadow_rays: Vec<Ray>,
    shadows: Vec<ShadowState>,
    next_shadow_rays: Vec<Ray>,
    next_shadows: Vec<ShadowState>,
    accum: Vec<Vec3>,
    /// Film positions of the pass's samples (filters other than the pixel box).
    sample_pos: Vec<Vec2>,
    /// Adaptive sampling: node values and states, cells, node slots.
    nodes: Vec<Vec3>,
    node_state: Vec<u8>,
    cells: Vec<[u32; 3]>,
    next_cells: Vec<[u32; 3]>,
    finals: Vec<[u32; 3]>,
    queue: Vec<u32>,
    tile_px: Vec<Vec3>,
    counts: RayCounts,
}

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
    pub x0: u32,
    pub y0: u32,
    pub w: u32,
    pub h: u32,
}

/// The integrator for one render: the scene, its tracer and the camera.
pub struct Whitted<'a> {
    pub scene: &'a Scene,
    pub tracer: &'a dyn SceneTracer,
    pub camera: Camera,
    pub width: u32,
    pub height: u32,
    pub spp: u32,
    pub max_depth: u32,
    pub offset: OffsetMode,
    /// How wavefronts are cut into packets or single rays.
    pub policy: StreamPolicy,
    /// The pixel pattern and the random numbers of the distribution effects.
    pub sampler: &'a Sampler,
    pub filter: Filter,
    /// Adaptive sampling instead of a fixed number of samples per pixel.
    pub adaptive: Option<AdaptiveOptions>,
    /// The moving objects, traced per ray at its time; `None` when nothing moves.
    pub motion: Option<&'a MotionLayer>,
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

    /// The time of a sample for the 1D sample `u`.
    #[inline]
    fn time(&self, u: f32) -> f32 {
        let [a, b] = self.shutter;
        a + (b - a) * u
    }

    /// The primary ray of sample `s` at film position `(x, y)` of pixel
    /// (or adaptive node) `(gx, gy)`, and its time.
    #[inline]
    fn primary<const DIST: bool>(&self, x: f32, y: f32, gx: u32, gy: u32, s: u32) -> (Ray, f32) {
        if !DIST {
            return (self.camera.ray(x, y, Vec2::ZERO), self.shutter[0]);
        }
        let lens = self.sampler.get(gx, gy, s, dim::LENS);
        let time = self.time(self.sampler.get1(gx, gy, s, dim::TIME));
        (self.camera.ray(x, y, lens), time)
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

    /// The lecture's adaptive sampling of one tile: rays through the nodes
    /// of a grid of cells of `a.start` pixels; a cell is refined into four
    /// where its corners differ by more than the threshold (constant
    /// interpolation) or where the ray through its centre differs from the
    /// bilinear interpolation of the corners by more (bilinear), down to
    /// cells of `1 / 2^a.finer` pixel. Each pixel gets the mean of the
    /// interpolant over it, into `wk.accum`. Nodes are traced a level at a
    /// time, as one wavefront; a node on the tile's border is traced by
    /// both tiles (with the same random numbers: they are keyed by the
    /// node's position in the image).
    pub fn render_tile_adaptive<const TRANSPARENT: bool, const TEXTURES: bool, const DIST: bool>(
        &self,
        tile: Tile,
        a: &AdaptiveOptions,
        wk: &mut Worker,
    ) {
        let f = a.finer;
        let unit = 1.0 / (1u32 << f) as f32;
        let s0 = a.start << f;
        let (lw, lh) = (tile.w << f, tile.h << f);
        let (nx, ny) = (lw.div_ceil(s0) * s0 + 1, lh.div_ceil(s0) * s0 + 1);
        let nn = (nx * ny) as usize;
        wk.nodes.clear();
        wk.nodes.resize(nn, Vec3::ZERO);
        wk.node_state.clear();
        wk.node_state.resize(nn, 0);
        wk.cells.clear();
        wk.finals.clear();
        for cy in (0..lh).step_by(s0 as usize) {
            for cx in (0..lw).step_by(s0 as usize) {
                wk.cells.push([cx, cy, s0]);
            }
        }
        let ior = self.scene.settings.ior;
        let bilinear = a.interpolation == Interpolation::Bilinear;
        let (gx0, gy0) = (tile.x0 << f, tile.y0 << f);
        while !wk.cells.is_empty() {
            // -- the nodes this level needs: corners, and centres (bilinear)
            wk.queue.clear();
            for &[x, y, s] in &wk.cells {
                let mut need = |x: u32, y: u32, q: &mut Vec<u32>| {
                    let k = (y * nx + x) as usize;
                    if wk.node_state[k] == 0 {
                        wk.node_state[k] = 1;
                        q.push(k as u32);
                    }
                };
                for (dx, dy) in [(0, 0), (s, 0), (0, s), (s, s)] {
                    need(x + dx, y + dy, &mut wk.queue);
                }
                if bilinear && s > 1 {
                    need(x + s / 2, y + s / 2, &mut wk.queue);
                }
            }
            if !wk.queue.is_empty() {
                wk.rays.clear();
                wk.paths.clear();
                for (slot, &k) in wk.queue.iter().enumerate() {
                    let (lx, ly) = (k % nx, k / nx);
                    let (gx, gy) = (gx0 + lx, gy0 + ly);
                    let x = gx as f32 * unit;
                    let y = gy as f32 * unit;
                    let (ray, time) = self.primary::<DIST>(x, y, gx, gy, 0);
                    wk.rays.push(ray);
                    wk.paths.push(PathState {
                        weight: Vec3::ONE,
                        pixel: slot as u32,
                        ior,
                        sigma: 0.0,
                        gx,
                        gy,
                        sample: 0,
                        time,
                    });
                }
                wk.accum.clear();
                wk.accum.resize(wk.queue.len(), Vec3::ZERO);
                wk.counts.primary += wk.rays.len() as u64;
                self.waves::<TRANSPARENT, TEXTURES, DIST>(wk);
                for (slot, &k) in wk.queue.iter().enumerate() {
                    wk.nodes[k as usize] = wk.accum[slot];
                }
            }
            // -- refine or keep each cell
            wk.next_cells.clear();
            for &[x, y, s] in &wk.cells {
                let at = |x: u32, y: u32| wk.nodes[(y * nx + x) as usize];
                let c = [at(x, y), at(x + s, y), at(x, y + s), at(x + s, y + s)];
                let split = s > 1
                    && if bilinear {
                        let mean = (c[0] + c[1] + c[2] + c[3]) * 0.25;
                        (at(x + s / 2, y + s / 2) - mean).abs().max_element() > a.threshold
                    } else {
                        let lo = c[0].min(c[1]).min(c[2]).min(c[3]);
                        let hi = c[0].max(c[1]).max(c[2]).max(c[3]);
                        (hi - lo).max_element() > a.threshold
                    };
                if split {
                    let h = s / 2;
                    for (dx, dy) in [(0, 0), (h, 0), (0, h), (h, h)] {
                        // Cells wholly outside the tile are not needed.
                        if x + dx < lw && y + dy < lh {
                            wk.next_cells.push([x + dx, y + dy, h]);
                        }
                    }
                } else {
                    wk.finals.push([x, y, s]);
                }
            }
            std::mem::swap(&mut wk.cells, &mut wk.next_cells);
        }
        // -- the mean of the interpolant over each pixel
        let npx = (tile.w * tile.h) as usize;
        wk.tile_px.clear();
        wk.tile_px.resize(npx, Vec3::ZERO);
        let p = 1u32 << f;
        let inv_area = 1.0 / (p * p) as f32;
        for &[x, y, s] in &wk.finals {
            let at = |x: u32, y: u32| wk.nodes[(y * nx + x) as usize];
            let c = [at(x, y), at(x + s, y), at(x, y + s), at(x + s, y + s)];
            if s <= p {
                // Inside one pixel: its area share of the cell's mean (the
                // mean of a bilinear patch is the mean of its corners).
                let (px, py) = (x / p, y / p);
                if px < tile.w && py < tile.h {
                    let w = (s * s) as f32 * inv_area;
                    wk.tile_px[(py * tile.w + px) as usize] +=
                        (c[0] + c[1] + c[2] + c[3]) * (0.25 * w);
                }
                continue;
            }
            // Whole pixels: the interpolant at each pixel's centre (the mean
            // of a bilinear patch over a rectangle is its value at the centre).
            let mean = (c[0] + c[1] + c[2] + c[3]) * 0.25;
            for py in y / p..((y + s) / p).min(tile.h) {
                for px in x / p..((x + s) / p).min(tile.w) {
                    let v = if bilinear {
                        let u = ((px * p - x) as f32 + 0.5 * p as f32) / s as f32;
                        let t = ((py * p - y) as f32 + 0.5 * p as f32) / s as f32;
                        (c[0] * (1.0 - u) + c[1] * u) * (1.0 - t)
                            + (c[2] * (1.0 - u) + c[3] * u) * t
                    } else {
                        mean
                    };
                    wk.tile_px[(py * tile.w + px) as usize] = v;
                }
            }
        }
        wk.accum.clear();
        wk.accum.extend_from_slice(&wk.tile_px);
    }

    /// The new ray from `p` on the side of the geometric normal `n`.
    #[inline]
    fn spawn(&self, p: Vec3, n: Vec3, dir: Vec3, tmax: f32) -> Ray {
        match self.offset {
            OffsetMode::Robust => Ray::new(offset_ray_origin(p, n), dir, 0.0, tmax),
            OffsetMode::Epsilon(e) => Ray::new(p, dir, e, tmax),
        }
    }

    #[inline]
    fn background(&self, d: Vec3) -> Vec3 {
        match self.scene.background {
            Background::Color(c) => c,
            Background::Sky {
                zenith,
                horizon,
                up,
                exponent,
            } => zenith + (horizon - zenith) * (1.0 - d.dot(up)).max(0.0).powf(exponent),
        }
    }

    /// Trace the wavefront in `wk.rays` and its descendants.
    fn waves<const TRANSPARENT: bool, const TEXTURES: bool, const DIST: bool>(
        &self,
        wk: &mut Worker,
    ) {
        let sc = self.scene;
        let mut depth = 0;
        let mut coherent = true;
        while !wk.rays.is_empty() {
            let n = wk.rays.len();
            wk.hits.clear();
            wk.hits.resize(n, Hit::MISS);
            wk.surfs.clear();
            wk.surfs.resize(n, Surf::MISS);
            self.tracer.closest(
                &mut Query {
                    arena: &mut wk.arena,
                    policy: self.policy,
                },
                &wk.rays,
                coherent,
                &mut wk.hits,
                &mut wk.surfs,
            );
            if let Some(m) = self.motion {
                for i in 0..n {
                    if let Some(s) = m.trace::<false>(&wk.rays[i], wk.paths[i].time, wk.surfs[i].t)
                    {
                        wk.surfs[i] = s;
                    }
                }
            }
            wk.next_rays.clear();
            wk.next_paths.clear();
            wk.shadow_rays.clear();
            wk.shadows.clear();
            let spawn = depth < self.max_depth;
            for i in 0..n {
                let ray = wk.rays[i];
                let st = wk.paths[i];
                let s = wk.surfs[i];
                let px = st.pixel as usize;
                if !s.is_hit() {
                    if !(TRANSPARENT && st.sigma > 0.0) {
                        wk.accum[px] += st.weight * self.background(ray.dir);
                    }
                    continue;
                }
                let mat = &sc.materials[s.material as usize];
                let mut w = st.weight;
                if TRANSPARENT && st.sigma > 0.0 {
                    w *= (-st.sigma * s.t).exp();
                }
                let p = ray.at(s.t);
                let front = ray.dir.dot(s.ng) < 0.0;
                let (ng, ns) = if front { (s.ng, s.ns) } else { (-s.ng, -s.ns) };
                let (ka, kd) = match mat.texture {
                    Some(t) if TEXTURES => {
                        let c = sc.textures[t as usize].eval(p);
                        (mat.ambient * c, mat.diffuse * c)
                    }
                    _ => (mat.ambient, mat.diffuse),
                };
                wk.accum[px] += w * ka * sc.settings.ambient;
                let mut v_r = reflect(ray.dir, ns);
                if v_r.dot(ng) <= 0.0 {
                    v_r = reflect(ray.dir, ng);
                }
                // -- local illumination: one shadow ray per light in front
                if kd != Vec3::ZERO || mat.specular != Vec3::ZERO {
                    for (li, light) in sc.lights.iter().enumerate() {
                        let u = if DIST && light.is_area() {
                            let d =
                                dim::bounce(depth, dim::LIGHT + li as u32 % (dim::PER_BOUNCE - 1));
                            self.sampler.get(st.gx, st.gy, st.sample, d)
                        } else {
                            Vec2::ZERO
                        };
                        let Some(ls) = light.sample(p, u) else {
                            continue;
                        };
                        if ng.dot(ls.dir) <= 0.0 {
                            continue;
                        }
                        let c = w
                            * ls.radiance
                            * phong(kd, mat.specular, mat.shininess, ns, ls.dir, v_r);
                        if c.max_element() <= 0.0 {
                            continue;
                        }
                        wk.shadow_rays.push(self.spawn(p, ng, ls.dir, ls.dist));
                        wk.shadows.push(ShadowState {
                            contrib: c,
                            pixel: st.pixel,
                            dist: 0.0,
                            last: 0.0,
                            light: li as u32,
                            time: st.time,
                        });
                    }
                }
                if !spawn {
                    continue;
                }
                // -- secondary rays: refraction, then reflection
                let mut kr = mat.mirror;
                if TRANSPARENT && mat.transmission > 0.0 {
                    let wt = w * mat.transmission;
                    // A plane is a thin sheet: straight through, same medium.
                    let next = if !s.closed {
                        Some((ray.dir, st.ior, st.sigma))
                    } else {
                        let (n2, sigma2) = if front {
                            (mat.ior, mat.absorption)
                        } else {
                            (sc.settings.ior, 0.0)
                        };
                        refract(ray.dir, ns, st.ior / n2).map(|d| (d.normalize(), n2, sigma2))
                    };
                    match next {
                        Some((d, n2, sigma2)) => {
                            if wt.max_element() >= MIN_WEIGHT {
                                if wk.next_rays.len() < MAX_WAVE {
                                    wk.next_rays.push(self.spawn(p, -ng, d, f32::INFINITY));
                                    wk.next_paths.push(PathState {
                                        weight: wt,
                                        ior: n2,
                                        sigma: sigma2,
                                        ..st
                                    });
                                    wk.counts.refraction += 1;
                                } else {
                                    wk.counts.dropped += 1;
                                }
                            }
                        }
                        // Total internal reflection.
                        None => kr += mat.transmission,
                    }
                }
                if kr > 0.0 {
                    let wr = w * kr;
                    if wr.max_element() >= MIN_WEIGHT {
                        if wk.next_rays.len() < MAX_WAVE {
                            let dir = if DIST && mat.gloss > 0.0 {
                                let u = self.sampler.get(
                                    st.gx,
                                    st.gy,
                                    st.sample,
                                    dim::bounce(depth, dim::GLOSS),
                                );
                                glossy(v_r, ng, mat.gloss, u)
                            } else {
                                v_r
                            };
                            wk.next_rays.push(self.spawn(p, ng, dir, f32::INFINITY));
                            wk.next_paths.push(PathState { weight: wr, ..st });
                            wk.counts.reflection += 1;
                        } else {
                            wk.counts.dropped += 1;
                        }
                    }
                }
            }
            group_by_light(wk, sc.lights.len());
            self.shadow_pass::<TRANSPARENT>(wk);
            std::mem::swap(&mut wk.rays, &mut wk.next_rays);
            std::mem::swap(&mut wk.paths, &mut wk.next_paths);
            depth += 1;
            coherent = false;
        }
    }

    /// Trace `wk.shadow_rays` and add the contributions that get through.
    fn shadow_pass<const TRANSPARENT: bool>(&self, wk: &mut Worker) {
        if !TRANSPARENT {
            let n = wk.shadow_rays.len();
            if n == 0 {
                return;
            }
            wk.counts.shadow += n as u64;
            wk.hits.clear();
            wk.hits.resize(n, Hit::MISS);
            wk.occluded.clear();
            wk.occluded.resize(n, false);
            self.tracer.occluded(
                &mut Query {
                    arena: &mut wk.arena,
                    policy: self.policy,
                },
                &wk.shadow_rays,
                false,
                &mut wk.hits,
                &mut wk.occluded,
            );
            if let Some(m) = self.motion {
                for i in 0..n {
                    if !wk.occluded[i] {
                        let r = &wk.shadow_rays[i];
                        wk.occluded[i] = m.trace::<true>(r, wk.shadows[i].time, r.tmax).is_some();
                    }
                }
            }
            for (st, &blocked) in wk.shadows.iter().zip(&wk.occluded) {
                if !blocked {
                    wk.accum[st.pixel as usize] += st.contrib;
                }
            }
            return;
        }
        // -- transparent shadows: through transmissive surfaces, in order
        let mats = &self.scene.materials;
        for _ in 0..MAX_CROSSINGS {
            let n = wk.shadow_rays.len();
            if n == 0 {
                return;
            }
            wk.counts.shadow += n as u64;
            wk.hits.clear();
            wk.hits.resize(n, Hit::MISS);
            wk.surfs.clear();
            wk.surfs.resize(n, Surf::MISS);
            self.tracer.closest(
                &mut Query {
                    arena: &mut wk.arena,
                    policy: self.policy,
                },
                &wk.shadow_rays,
                false,
                &mut wk.hits,
                &mut wk.surfs,
            );
            if let Some(m) = self.motion {
                for i in 0..n {
                    let r = &wk.shadow_rays[i];
                    if let Some(s) = m.trace::<false>(r, wk.shadows[i].time, wk.surfs[i].t) {
                        wk.surfs[i] = s;
                    }
                }
            }
            wk.next_shadow_rays.clear();
            wk.next_shadows.clear();
            for i in 0..n {
                let st = wk.shadows[i];
                let s = wk.surfs[i];
                if !s.is_hit() {
                    wk.accum[st.pixel as usize] += st.contrib;
                    continue;
                }
                let m = &mats[s.material as usize];
                if m.transmission <= 0.0 {
                    continue;
                }
                let ray = wk.shadow_rays[i];
                let at = st.dist + s.t;
                let exiting = ray.dir.dot(s.ng) > 0.0;
                let mut c = st.contrib * m.transmission;
                if s.closed && exiting && m.absorption > 0.0 {
                    c *= (-m.absorption * (at - st.last)).exp();
                }
                if c.max_element() < MIN_WEIGHT * 1e-2 {
                    continue;
                }
                let side = if exiting { s.ng } else { -s.ng };
                wk.next_shadow_rays
                    .push(self.spawn(ray.at(s.t), side, ray.dir, ray.tmax - s.t));
                wk.next_shadows.push(ShadowState {
                    contrib: c,
                    dist: at,
                    last: at,
                    ..st
                });
            }
            std::mem::swap(&mut wk.shadow_rays, &mut wk.next_shadow_rays);
            std::mem::swap(&mut wk.shadows, &mut wk.next_shadows);
        }
        // Past MAX_CROSSINGS: blocked.
        wk.shadow_rays.clear();
        wk.shadows.clear();
    }
}

/// Order the shadow wavefront by light (stably, in pixel order within each
/// light), so that runs of 8 go to one light and trace as coherent packets.
fn group_by_light(wk: &mut Worker, lights: usize) {
    if lights < 2 || wk.shadows.is_empty() {
        return;
    }
    let mut start = [0usize; 64];
    if lights > start.len() {
        return;
    }
    for st in &wk.shadows {
        start[st.light as usize] += 1;
    }
    let mut sum = 0;
    for c in start.iter_mut().take(lights) {
        let n = *c;
        *c = sum;
        sum += n;
    }
    let n = wk.shadows.len();
    let filler = ShadowState {
        contrib: Vec3::ZERO,
        pixel: 0,
        dist: 0.0,
        last: 0.0,
        light: 0,
        time: 0.0,
    };
    wk.next_shadow_rays.clear();
    wk.next_shadow_rays
        .resize(n, Ray::new(Vec3::ZERO, Vec3::X, 0.0, 0.0));
    wk.next_shadows.clear();
    wk.next_shadows.resize(n, filler);
    for (r, st) in wk.shadow_rays.iter().zip(&wk.shadows) {
        let k = &mut start[st.light as usize];
        wk.next_shadow_rays[*k] = *r;
        wk.next_shadows[*k] = *st;
        *k += 1;
    }
    std::mem::swap(&mut wk.shadow_rays, &mut wk.next_shadow_rays);
    std::mem::swap(&mut wk.shadows, &mut wk.next_shadows);
}

/// A direction drawn about the mirror direction `v_r` from the Phong lobe
/// `cos^e` (the lecture's "diffuse Spiegelung": the secondary ray's
/// direction chosen at random about the ideal mirror direction), for the
/// sample `u` in `[0, 1)²`: `cos θ = u.x^(1/(e+1))`, `φ = 2π u.y`. A
/// direction below the surface (normal `ng`) falls back to `v_r`.
#[inline]
pub fn glossy(v_r: Vec3, ng: Vec3, e: f32, u: Vec2) -> Vec3 {
    let w = v_r.normalize();
    let (t1, t2) = basis(w);
    let cos = u.x.powf(1.0 / (e + 1.0));
    let sin = (1.0 - cos * cos).max(0.0).sqrt();
    let phi = std::f32::consts::TAU * u.y;
    let d = (t1 * (sin * phi.cos()) + t2 * (sin * phi.sin()) + w * cos).normalize();
    if d.dot(ng) > 0.0 { d } else { w }
}
