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
use crate::render::accel::{Query, SceneTracer, Surf};
use crate::render::camera::Camera;
use crate::render::film::Film;
use crate::render::offset::offset_ray_origin;
use crate::render::sampling::pixel_sample;
use crate::render::shading::{phong, reflect, refract};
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
    /// Pixel index within the tile.
    pixel: u32,
    /// Refractive index of the medium the ray travels in.
    ior: f32,
    /// Absorption of that medium.
    sigma: f32,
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
    counts: RayCounts,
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
}

impl Whitted<'_> {
    /// Render the image; `progress` is called with 1 after every tile.
    pub fn render<const TRANSPARENT: bool, const TEXTURES: bool>(
        &self,
        progress: &(dyn Fn(u64) + Sync),
    ) -> (Film, RayCounts) {
        let (w, h) = (self.width, self.height);
        let mut film = Film::new(w, h);
        let workers: Vec<Mutex<Worker>> = (0..rayon::current_num_threads())
            .map(|_| Mutex::new(Worker::default()))
            .collect();
        let band_len = w as usize * TILE as usize;
        film.pixels
            .par_chunks_mut(band_len)
            .enumerate()
            .for_each(|(b, band)| {
                let slot = rayon::current_thread_index().unwrap_or(0) % workers.len();
                let mut guard = workers[slot].lock().unwrap_or_else(|e| e.into_inner());
                let wk = &mut *guard;
                let y0 = b as u32 * TILE;
                let th = TILE.min(h - y0);
                let inv_spp = 1.0 / self.spp as f32;
                for x0 in (0..w).step_by(TILE as usize) {
                    let tile = Tile {
                        x0,
                        y0,
                        w: TILE.min(w - x0),
                        h: th,
                    };
                    self.render_tile::<TRANSPARENT, TEXTURES>(tile, wk);
                    for py in 0..tile.h as usize {
                        for px in 0..tile.w as usize {
                            band[py * w as usize + x0 as usize + px] =
                                wk.accum[py * tile.w as usize + px] * inv_spp;
                        }
                    }
                    progress(1);
                }
            });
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

    /// Radiance summed over the samples of each pixel of `tile`, into `wk.accum`.
    pub fn render_tile<const TRANSPARENT: bool, const TEXTURES: bool>(
        &self,
        tile: Tile,
        wk: &mut Worker,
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
            for py in 0..tile.h {
                for px in 0..tile.w {
                    let pixel = py * tile.w + px;
                    for s in s0..s1 {
                        let o = pixel_sample(s, self.spp);
                        let x = (tile.x0 + px) as f32 + o.x;
                        let y = (tile.y0 + py) as f32 + o.y;
                        wk.rays.push(self.camera.ray(x, y, Vec2::ZERO));
                        wk.paths.push(PathState {
                            weight: Vec3::ONE,
                            pixel,
                            ior,
                            sigma: 0.0,
                        });
                    }
                }
            }
            wk.counts.primary += wk.rays.len() as u64;
            self.waves::<TRANSPARENT, TEXTURES>(wk);
            s0 = s1;
        }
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
    fn waves<const TRANSPARENT: bool, const TEXTURES: bool>(&self, wk: &mut Worker) {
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
                        let Some(ls) = light.sample(p, Vec2::ZERO) else {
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
                                        pixel: st.pixel,
                                        ior: n2,
                                        sigma: sigma2,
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
                            wk.next_rays.push(self.spawn(p, ng, v_r, f32::INFINITY));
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
                    pixel: st.pixel,
                    dist: at,
                    last: at,
                    light: st.light,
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
