//! The camera: primary rays through positions on the film.
//!
//! A pinhole at `eye` looking along `forward`, `up` vertical in the image,
//! the vertical field of view `fov`. The film position `(x, y)` is in pixels
//! from the top-left corner (a pixel's centre is at `+0.5`); the ray goes
//! through the image plane at unit distance at
//! `forward + (2x/w - 1) tan(fov/2) (w/h) right + (1 - 2y/h) tan(fov/2) up`,
//! with `right = forward × up`, and has unit direction, so its `t` is a
//! distance.
//!
//! With an aperture (the lecture's "Tiefenunschärfe"), the camera is a thin
//! lens: the ray through the film position leaves the pinhole for the point
//! where it meets the plane in focus (at `focus_distance` along `forward`),
//! and starts instead at the lens sample — a point of the disk of radius
//! `aperture` (Shirley and Chiu's concentric map of the 2D sample) or of the
//! square of half-side `aperture` (the card program's lens), in the plane
//! of `right` and `up` through the eye. Points on the plane in focus stay
//! sharp; a point at distance `z` spreads over a circle of confusion of
//! diameter `2 aperture |z - f| / z` at unit distance (times `focus / z`
//! on the plane in focus).

use crate::math::Ray;
use crate::render::sampling::concentric_disk;
use crate::scene::{CameraDesc, LensShape};
use glam::{Vec2, Vec3};

/// A pinhole camera for an image of `width` x `height` pixels.
#[derive(Clone, Copy, Debug)]
pub struct Camera {
    eye: Vec3,
    forward: Vec3,
    /// `right * tan(fov/2) * aspect * 2 / width`: one pixel to the right.
    dx: Vec3,
    /// `-up * tan(fov/2) * 2 / height`: one pixel down.
    dy: Vec3,
    /// The direction through the film's top-left corner.
    corner: Vec3,
    /// Unit right and up (the lens plane).
    right: Vec3,
    up: Vec3,
    aperture: f32,
    lens: LensShape,
    focus: f32,
}

impl Camera {
    /// The camera of `desc` for an image of `width x height` pixels.
    pub fn new(desc: &CameraDesc, width: u32, height: u32) -> Self {
        let right = desc.forward.cross(desc.up).normalize();
        let up = right.cross(desc.forward).normalize();
        let th = (desc.fov.to_radians() * 0.5).tan();
        let aspect = width as f32 / height as f32;
        let half_w = right * (th * aspect);
        let half_h = up * th;
        Camera {
            eye: desc.eye,
            forward: desc.forward,
            dx: half_w * (2.0 / width as f32),
            dy: -half_h * (2.0 / height as f32),
            corner: desc.forward - half_w + half_h,
            right,
            up,
            aperture: desc.aperture,
            lens: desc.lens,
            focus: desc.focus_distance,
        }
    }

    /// The primary ray through film position `(x, y)` (pixels); `lens` in
    /// `[0, 1)²` picks the point on the lens (unused by a pinhole).
    #[inline]
    pub fn ray(&self, x: f32, y: f32, lens: Vec2) -> Ray {
        let mut r = self.ray_unnormalized(x, y, lens);
        r.dir = r.dir.normalize();
        r
    }

    /// [`Camera::ray`] before its direction is normalised (what
    /// [`normalize_dirs`] then does 8 rays at a time, to the same bits).
    #[inline]
    pub fn ray_unnormalized(&self, x: f32, y: f32, lens: Vec2) -> Ray {
        let d = self.corner + self.dx * x + self.dy * y;
        if self.aperture <= 0.0 {
            return Ray::new(self.eye, d, 0.0, f32::INFINITY);
        }
        // `d` has unit length along `forward`: the plane in focus is at `focus d`.
        let target = self.eye + d * self.focus;
        let o = match self.lens {
            LensShape::Disk => concentric_disk(lens) * self.aperture,
            LensShape::Square => (lens * 2.0 - Vec2::ONE) * self.aperture,
        };
        let org = self.eye + self.right * o.x + self.up * o.y;
        Ray::new(org, target - org, 0.0, f32::INFINITY)
    }

    /// Whether the camera has a lens (depth of field).
    pub fn has_lens(&self) -> bool {
        self.aperture > 0.0
    }

    /// The eye point.
    pub fn eye(&self) -> Vec3 {
        self.eye
    }

    /// The unit view direction.
    pub fn forward(&self) -> Vec3 {
        self.forward
    }
}

/// Normalise the rays' directions, 8 at a time: the operations of glam's
/// `Vec3::normalize` (`d * (1 / sqrt((x x + y y) + z z))`) in `f32x8`
/// lanes, so the same bits as one ray at a time, without a square root and
/// a division in series per ray (5 % of bunny-mitsuba's profile as a
/// scalar chain in the primary loop).
#[inline]
pub fn normalize_dirs(rays: &mut [Ray]) {
    use wide::f32x8;
    let mut chunks = rays.chunks_exact_mut(8);
    for c in &mut chunks {
        let x = f32x8::new(std::array::from_fn(|i| c[i].dir.x));
        let y = f32x8::new(std::array::from_fn(|i| c[i].dir.y));
        let z = f32x8::new(std::array::from_fn(|i| c[i].dir.z));
        let inv = f32x8::ONE / ((x * x + y * y) + z * z).sqrt();
        let (x, y, z) = (
            (x * inv).to_array(),
            (y * inv).to_array(),
            (z * inv).to_array(),
        );
        for (i, r) in c.iter_mut().enumerate() {
            r.dir = Vec3::new(x[i], y[i], z[i]);
        }
    }
    for r in chunks.into_remainder() {
        r.dir = r.dir.normalize();
    }
}

#[cfg(test)]
mod normalize_tests {
    use super::*;
    use crate::math::rng::SplitMix64;

    #[test]
    fn eight_at_a_time_is_one_at_a_time() {
        let mut rng = SplitMix64::new(5);
        for n in [0usize, 1, 7, 8, 9, 23, 64] {
            let rays: Vec<Ray> = (0..n)
                .map(|_| {
                    let s = 10f32.powi((rng.next_f32() * 12.0) as i32 - 6);
                    let d = Vec3::new(
                        rng.next_f32() - 0.5,
                        rng.next_f32() - 0.5,
                        rng.next_f32() - 0.5,
                    ) * s;
                    Ray::new(Vec3::ZERO, d, 0.0, f32::INFINITY)
                })
                .collect();
            let mut batch = rays.clone();
            normalize_dirs(&mut batch);
            for (a, b) in rays.iter().zip(&batch) {
                let one = a.dir.normalize();
                assert_eq!(
                    one.to_array().map(f32::to_bits),
                    b.dir.to_array().map(f32::to_bits)
                );
            }
        }
    }
}
