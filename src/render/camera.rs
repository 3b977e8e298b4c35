//! The camera: primary rays through positions on the film.
//!
//! A pinhole at `eye` looking along `forward`, `up` vertical in the image,
//! the vertical field of view `fov`. The film position `(x, y)` is in pixels
//! from the top-left corner (a pixel's centre is at `+0.5`); the ray goes
//! through the image plane at unit distance at
//! `forward + (2x/w - 1) tan(fov/2) (w/h) right + (1 - 2y/h) tan(fov/2) up`,
//! with `right = forward × up`, and has unit direction, so its `t` is a
//! distance. The lens sample `lens` (for the thin lens of the next issue)
//! is ignored by the pinhole.

use crate::math::Ray;
use crate::scene::CameraDesc;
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
}

impl Camera {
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
        }
    }

    /// The primary ray through film position `(x, y)` (pixels).
    #[inline]
    pub fn ray(&self, x: f32, y: f32, _lens: Vec2) -> Ray {
        let d = (self.corner + self.dx * x + self.dy * y).normalize();
        Ray::new(self.eye, d, 0.0, f32::INFINITY)
    }

    pub fn eye(&self) -> Vec3 {
        self.eye
    }

    pub fn forward(&self) -> Vec3 {
        self.forward
    }
}
