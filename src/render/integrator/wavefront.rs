//! The shared wavefront loop of the integrator ([`Whitted`], with or
//! without the distribution effects): per tile pass, instead of recursing
//! per pixel,
//!
//! 1. the primary rays of the pass (all samples of the tile's pixels, or
//!    the nodes of an adaptive level) form a wavefront, each ray with its
//!    weight (throughput), its slot and the medium it travels in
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
//! to its slot in wavefront order, which does not depend on the thread
//! count: images are bitwise identical for any number of threads.
//!
//! Each thread has one [`Worker`]: its buffers and bumpalo arena, reused
//! from tile to tile (no allocation per ray or per tile once they have
//! grown).
//!
//! ## Dead end: shading 8 hits at a time
//!
//! Tried (2026-12-17): the shading loop's arithmetic in `f32x8` over chunks
//! of 8 hits (the records loaded as vectors and transposed: rays, surfaces
//! with `repr(C)` and the normals first, path states, materials; hit
//! points, the normals turned to the ray, the mirror direction, the offset
//! origins, each light's sample, the facing test, Phong with a vector
//! square-and-multiply for whole exponents, the contribution), then per hit
//! in wavefront order the slot additions and the pushes of the new rays.
//! Bit for bit the scalar loop's images on every scene of scenes/. Timed
//! against the scalar loop, user CPU seconds, 1 thread, medians of 5-7
//! alternated runs (Intel Xeon, AVX-512, load 1.4-1.7): card 16 spp 0.560
//! against 0.560 (the first form, gathering lane by lane into arrays and
//! loading them as vectors, was 11 % slower: store-forwarding stalls),
//! whitted-pov 0.520 against 0.510, bunny 1024² 4 spp 0.810 against 0.830.
//! The arithmetic was not what the loop waits on: the gathers of the
//! array-of-structs records and the per-hit pushes of rays and states (32
//! and 36-48 bytes each) remain, and the profile stayed flat. Reverted; the
//! next step is the wavefronts themselves in SoA (issue 15), so that the
//! gathers and pushes become vector loads and compress-stores.
//!
//! ## Dead end: the lights' samples in a loop of their own
//!
//! Tried (2026-12-22): every lit hit's `Light::sample` (a square root and
//! divisions, which the profile of the bunny render, one point light,
//! showed the shading loop waiting on: a third of its samples) computed in
//! a tight loop before the shading loop, as the distribution path's sample
//! positions are. Images identical; bunny-mitsuba.toml 1 thread, 6
//! alternated runs on a noisy AMD EPYC: fastest 1.76 s before, 1.84 s
//! after; the card under variance allocation 0.64 against 0.66 s. The
//! stored samples (32 bytes per hit and light) cost what the overlap won.
//! Reverted.
//!
//! [`StreamPolicy`]: crate::trace::stream::StreamPolicy

use super::distribution::light_dim;
use super::whitted::Whitted;
use crate::math::{Hit, Ray};
use crate::render::offset::offset_ray_origin;
use crate::render::sampling::SamplerKind;
use crate::render::shading::{phong, reflect, refract, spec_pow};
use crate::render::tracer::{Query, Surf};
use crate::scene::Background;
use bumpalo::Bump;
use glam::{Vec2, Vec3};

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
    /// Camera rays (adaptive sampling: one per lattice node traced).
    pub primary: u64,
    /// Every shadow ray traced, including the continuations of transparent
    /// shadow rays past a transmissive surface.
    pub shadow: u64,
    /// Mirror (and glossy) reflection rays.
    pub reflection: u64,
    /// Refraction rays.
    pub refraction: u64,
    /// Rays not spawned because a wavefront reached [`MAX_WAVE`].
    pub dropped: u64,
}

impl RayCounts {
    /// Every ray traced (the dropped ones were not).
    pub fn total(&self) -> u64 {
        self.primary + self.shadow + self.reflection + self.refraction
    }

    /// Add `o`'s counts.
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
pub(super) struct PathState {
    pub(super) weight: Vec3,
    /// The slot its light is added to: the pixel within the tile (box
    /// filter), the sample of the pass (other filters), the node (adaptive).
    pub(super) pixel: u32,
    /// Refractive index of the medium the ray travels in.
    pub(super) ior: f32,
    /// Absorption of that medium.
    pub(super) sigma: f32,
    /// The image pixel (adaptive: the lattice node) and the sample, which
    /// key the sample's random numbers; and the sample's time.
    pub(super) gx: u32,
    pub(super) gy: u32,
    pub(super) sample: u32,
    pub(super) time: f32,
}

/// A ray of the shadow wavefront.
#[derive(Clone, Copy, Debug)]
pub(super) struct ShadowState {
    /// The contribution if the rest of the segment is clear.
    pub(super) contrib: Vec3,
    pub(super) pixel: u32,
    /// Distance from the shading point to the current origin.
    pub(super) dist: f32,
    /// Distance from the shading point to the last transmissive crossing.
    pub(super) last: f32,
    /// The light the ray goes to.
    pub(super) light: u32,
    /// The time of the sample (moving occluders).
    pub(super) time: f32,
}

/// One thread's buffers, reused from tile to tile.
#[derive(Default)]
pub struct Worker {
    pub(super) arena: Bump,
    pub(super) rays: Vec<Ray>,
    pub(super) paths: Vec<PathState>,
    pub(super) next_rays: Vec<Ray>,
    pub(super) next_paths: Vec<PathState>,
    pub(super) hits: Vec<Hit>,
    pub(super) surfs: Vec<Surf>,
    pub(super) occluded: Vec<bool>,
    pub(super) shadow_rays: Vec<Ray>,
    pub(super) shadows: Vec<ShadowState>,
    pub(super) next_shadow_rays: Vec<Ray>,
    pub(super) next_shadows: Vec<ShadowState>,
    pub(super) accum: Vec<Vec3>,
    /// Distribution: the light samples of the wavefront's hits, `lights`
    /// per ray (drawn before shading, in one tight loop).
    pub(super) light_u: Vec<Vec2>,
    /// Film positions of the pass's samples (filters other than the pixel box).
    pub(super) sample_pos: Vec<Vec2>,
    /// Variance allocation: the pixel (index within the tile) of each
    /// sample slot.
    pub(super) sample_px: Vec<u32>,
    /// Adaptive sampling: node values and states, cells, node slots.
    pub(super) nodes: Vec<Vec3>,
    /// The nodes' values as the split test reads them, where it encodes
    /// them ([`crate::scene::settings::Interpolation::encodes`]).
    pub(super) enc_nodes: Vec<Vec3>,
    pub(super) node_state: Vec<u8>,
    pub(super) cells: Vec<[u32; 3]>,
    pub(super) next_cells: Vec<[u32; 3]>,
    pub(super) finals: Vec<[u32; 3]>,
    pub(super) queue: Vec<u32>,
    pub(super) tile_px: Vec<Vec3>,
    pub(super) counts: RayCounts,
}

impl Whitted<'_> {
    /// The new ray from `p` on the side of the geometric normal `n`.
    #[inline]
    pub(super) fn spawn(&self, p: Vec3, n: Vec3, dir: Vec3, tmax: f32) -> Ray {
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
            } => zenith + (horizon - zenith) * spec_pow((1.0 - d.dot(up)).max(0.0), exponent),
        }
    }

    /// Closest hits of `rays` into `hits` and `surfs` (resized to them):
    /// the static scene, then the moving objects at each ray's time
    /// `time(i)` where a motion layer exists.
    fn trace_closest(
        &self,
        arena: &mut Bump,
        rays: &[Ray],
        time: impl Fn(usize) -> f32,
        coherent: bool,
        hits: &mut Vec<Hit>,
        surfs: &mut Vec<Surf>,
    ) {
        let n = rays.len();
        hits.clear();
        hits.resize(n, Hit::MISS);
        surfs.clear();
        surfs.resize(n, Surf::MISS);
        self.tracer.closest(
            &mut Query {
                arena,
                policy: self.policy,
            },
            rays,
            coherent,
            hits,
            surfs,
        );
        if let Some(m) = self.motion {
            for i in 0..n {
                if let Some(s) = m.trace::<false>(&rays[i], time(i), surfs[i].t) {
                    surfs[i] = s;
                }
            }
        }
    }

    /// Trace the wavefront in `wk.rays` and its descendants.
    pub(super) fn waves<const TRANSPARENT: bool, const TEXTURES: bool, const DIST: bool>(
        &self,
        wk: &mut Worker,
    ) {
        let sc = self.scene;
        let mut depth = 0;
        let mut coherent = true;
        while !wk.rays.is_empty() {
            let n = wk.rays.len();
            self.trace_closest(
                &mut wk.arena,
                &wk.rays,
                |i| wk.paths[i].time,
                coherent,
                &mut wk.hits,
                &mut wk.surfs,
            );
            wk.next_rays.clear();
            wk.next_paths.clear();
            wk.shadow_rays.clear();
            wk.shadows.clear();
            let spawn = depth < self.max_depth;
            // The light samples first, in a loop of their own: each is a
            // chain of dependent multiplications (the sampler's
            // permutation), and independent of the others, so that the
            // core overlaps them here rather than behind each hit's shading.
            let nl = sc.lights.len();
            if DIST {
                self.light_samples(wk, depth);
            }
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
                        let u = if DIST {
                            wk.light_u[i * nl + li]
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
                            let dir = self.reflection::<DIST>(v_r, ng, mat.gloss, depth, &st);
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

    /// The light samples of the wavefront's hits into `wk.light_u`
    /// (`lights` per ray, zero for a ray without a hit), for bounce
    /// `depth`. Sobol samples of 8 consecutive rays of one pixel whose
    /// sample numbers run on by one (a primary wavefront's, and a bounce's
    /// where a pixel's rays all went on) are drawn 8 at a time
    /// ([`Sampler::get_keyed8`], the same values; the rays among them
    /// without a hit get an unused sample). Card, 1 thread, AMD EPYC,
    /// alternated runs against one sample at a time: Sobol 24 spp 1.057
    /// -> 0.929 s, 11 spp under variance allocation 0.690 -> 0.633 s;
    /// images identical (the other samplers take the scalar path).
    ///
    /// [`Sampler::get_keyed8`]: crate::render::sampling::Sampler::get_keyed8
    fn light_samples(&self, wk: &mut Worker, depth: u32) {
        let sc = self.scene;
        let (n, nl) = (wk.paths.len(), sc.lights.len());
        wk.light_u.clear();
        wk.light_u.resize(n * nl, Vec2::ZERO);
        let batched = self.sampler.kind == SamplerKind::Sobol;
        for (li, light) in sc.lights.iter().enumerate() {
            let mut i = 0;
            while i < n {
                if batched && light.is_area() && i + 8 <= n {
                    let run = &wk.paths[i..i + 8];
                    let (gx, gy, s0) = (run[0].gx, run[0].gy, run[0].sample);
                    if run.iter().enumerate().all(|(l, st)| {
                        st.gx == gx && st.gy == gy && st.sample == s0.wrapping_add(l as u32)
                    }) {
                        let d = light_dim(depth, li);
                        let key = self.sampler.key(gx, gy, d);
                        let u = self.sampler.get_keyed8(key, s0, d);
                        for (l, u) in u.into_iter().enumerate() {
                            wk.light_u[(i + l) * nl + li] = u;
                        }
                        i += 8;
                        continue;
                    }
                }
                if wk.surfs[i].is_hit() {
                    wk.light_u[i * nl + li] =
                        self.light_sample::<true>(light, li, depth, &wk.paths[i]);
                }
                i += 1;
            }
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
            self.trace_closest(
                &mut wk.arena,
                &wk.shadow_rays,
                |i| wk.shadows[i].time,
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
