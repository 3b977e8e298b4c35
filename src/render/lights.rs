//! Light sampling: from a shading point, the direction to a light, the
//! distance the shadow ray must cover, and the radiance that arrives.
//!
//! Point and directional lights have one sample each; area lights (the
//! next issue) take the sample position `u` and return one point of their
//! surface per call, through the same interface.

use crate::scene::{Falloff, Light};
use glam::{Vec2, Vec3};

/// One light sample seen from a point.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LightSample {
    /// Unit direction from the point to the light.
    pub dir: Vec3,
    /// Distance to the light (`+inf` for a directional light).
    pub dist: f32,
    /// The radiance arriving from it (before visibility).
    pub radiance: Vec3,
}

impl Light {
    /// The sample of this light seen from `p`; `u` in `[0, 1)²` picks the
    /// point on an area light (unused by point and directional lights).
    /// `None` where `p` is at the light.
    #[inline]
    pub fn sample(&self, p: Vec3, _u: Vec2) -> Option<LightSample> {
        match *self {
            Light::Point {
                position,
                color,
                falloff,
            } => {
                let d = position - p;
                let dist2 = d.length_squared();
                if !(dist2 > 0.0 && dist2.is_finite()) {
                    return None;
                }
                let dist = dist2.sqrt();
                let radiance = match falloff {
                    Falloff::InverseSquare => color / dist2,
                    Falloff::None => color,
                };
                Some(LightSample {
                    dir: d / dist,
                    dist,
                    radiance,
                })
            }
            Light::Directional { direction, color } => Some(LightSample {
                dir: -direction,
                dist: f32::INFINITY,
                radiance: color,
            }),
        }
    }
}
