//! The distribution ray tracer's samples (const `DIST` of
//! [`Whitted::render`]): every sample draws its own lens position and time
//! (depth of field, motion blur), a position on each area light (soft
//! shadows) and a direction in the glossy lobe of a glossy mirror. Without
//! `DIST` the pinhole, the shutter's opening, the lights' centres and the
//! ideal mirror direction are used and no random number is drawn.
//!
//! The random numbers come from the [`Sampler`](crate::render::sampling::Sampler),
//! keyed by pixel (or adaptive node), sample and dimension ([`dim`]).

use super::wavefront::PathState;
use super::whitted::Whitted;
use crate::math::Ray;
use crate::render::lights::basis;
use crate::render::sampling::dim;
use crate::scene::Light;
use glam::{Vec2, Vec3};

/// The keys of a pixel's distribution dimensions ([`Whitted::pixel_keys`]).
pub(super) struct PixelKeys {
    pub(super) lens: u64,
    time: u64,
}

impl Whitted<'_> {
    /// The time of a sample for the 1D sample `u`.
    #[inline]
    fn time(&self, u: f32) -> f32 {
        let [a, b] = self.shutter;
        a + (b - a) * u
    }

    /// The keys of the lens and time dimensions of pixel (or adaptive node)
    /// `(gx, gy)`, for drawing its samples: computed once per pixel, not
    /// per sample. Only under `DIST`, and the time's only where something
    /// moves.
    #[inline]
    pub(super) fn pixel_keys<const DIST: bool>(&self, gx: u32, gy: u32) -> PixelKeys {
        if !DIST {
            return PixelKeys { lens: 0, time: 0 };
        }
        PixelKeys {
            lens: self.sampler.key(gx, gy, dim::LENS),
            time: if self.motion.is_some() {
                self.sampler.key(gx, gy, dim::TIME)
            } else {
                0
            },
        }
    }

    /// The primary ray of sample `s` at film position `(x, y)` of the pixel
    /// (or adaptive node) whose keys are `keys` ([`Whitted::pixel_keys`]),
    /// and its time, with the direction not yet normalised (the caller
    /// normalises a run of rays with
    /// [`crate::render::camera::normalize_dirs`]). The time is
    /// drawn only where something moves: without a motion layer no ray reads
    /// it, and it is the shutter's opening.
    #[inline(always)]
    pub(super) fn primary_keyed_raw<const DIST: bool>(
        &self,
        x: f32,
        y: f32,
        keys: &PixelKeys,
        s: u32,
    ) -> (Ray, f32) {
        let lens = if DIST {
            self.sampler.get_keyed(keys.lens, s, dim::LENS)
        } else {
            Vec2::ZERO
        };
        self.primary_lens_raw::<DIST>(x, y, lens, keys, s)
    }

    /// [`Whitted::primary_keyed_raw`] with the lens sample given (drawn by
    /// the caller, e.g. 8 at a time; unused without `DIST`).
    #[inline(always)]
    pub(super) fn primary_lens_raw<const DIST: bool>(
        &self,
        x: f32,
        y: f32,
        lens: Vec2,
        keys: &PixelKeys,
        s: u32,
    ) -> (Ray, f32) {
        if !DIST {
            return (
                self.camera.ray_unnormalized(x, y, Vec2::ZERO),
                self.shutter[0],
            );
        }
        let time = if self.motion.is_some() {
            self.time(self.sampler.get1_keyed(keys.time, s))
        } else {
            self.shutter[0]
        };
        (self.camera.ray_unnormalized(x, y, lens), time)
    }

    /// The 2D sample of light `li` (`light`) for the path `st` at bounce
    /// `depth`: drawn for an area light under `DIST`, zero otherwise (the
    /// light's centre).
    #[inline]
    pub(super) fn light_sample<const DIST: bool>(
        &self,
        light: &Light,
        li: usize,
        depth: u32,
        st: &PathState,
    ) -> Vec2 {
        if DIST && light.is_area() {
            self.sampler
                .get(st.gx, st.gy, st.sample, light_dim(depth, li))
        } else {
            Vec2::ZERO
        }
    }

    /// The direction of the reflection ray about the mirror direction `v_r`
    /// (surface normal `ng`): drawn from the lobe of exponent `gloss` under
    /// `DIST` when the mirror is glossy, `v_r` otherwise.
    #[inline]
    pub(super) fn reflection<const DIST: bool>(
        &self,
        v_r: Vec3,
        ng: Vec3,
        gloss: f32,
        depth: u32,
        st: &PathState,
    ) -> Vec3 {
        if DIST && gloss > 0.0 {
            let u = self
                .sampler
                .get(st.gx, st.gy, st.sample, dim::bounce(depth, dim::GLOSS));
            glossy(v_r, ng, gloss, u)
        } else {
            v_r
        }
    }
}

/// The sample dimension of light `li`'s position at bounce `depth`.
#[inline(always)]
pub(super) fn light_dim(depth: u32, li: usize) -> u32 {
    dim::bounce(depth, dim::LIGHT + li as u32 % (dim::PER_BOUNCE - 1))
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
