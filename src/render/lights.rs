//! Light sampling: from a shading point, the direction to a light, the
//! distance the shadow ray must cover, and the radiance that arrives.
//!
//! Point and directional lights have one sample each. Area lights
//! (rectangle, disk, sphere) take the sample position `u` in `[0, 1)²` and
//! return one point of their surface per call — the lecture's soft shadows:
//! each sample of a pixel picks its own position on the light. A sample acts
//! as a point light of the light's colour at that position (with its
//! falloff), so the mean over the samples is the point light's colour
//! spread evenly over the area: an area light shrunk to a point renders as
//! the point light.

use crate::render::sampling::concentric_disk;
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

/// Two unit vectors completing the unit `n` to an orthonormal basis
/// (Duff et al. 2017).
#[inline]
pub fn basis(n: Vec3) -> (Vec3, Vec3) {
    let sign = 1f32.copysign(n.z);
    let a = -1.0 / (sign + n.z);
    let b = n.x * n.y * a;
    (
        Vec3::new(1.0 + sign * n.x * n.x * a, sign * b, -sign * n.x),
        Vec3::new(b, sign + n.y * n.y * a, -n.y),
    )
}

/// The sample towards `q` from `p` of a light of `color` at `q`.
#[inline]
fn towards(p: Vec3, q: Vec3, color: Vec3, falloff: Falloff) -> Option<LightSample> {
    let d = q - p;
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

impl Light {
    /// The point of this light that the sample `u` in `[0, 1)²` picks, seen
    /// from `p` (the sphere light is sampled on the half facing `p`);
    /// `None` for a directional light.
    #[inline]
    pub fn point(&self, p: Vec3, u: Vec2) -> Option<Vec3> {
        match *self {
            Light::Point { position, .. } => Some(position),
            Light::Directional { .. } => None,
            Light::Rect {
                corner, u: a, v: b, ..
            } => Some(corner + a * u.x + b * u.y),
            Light::Disk {
                center,
                normal,
                radius,
                ..
            } => {
                let (t1, t2) = basis(normal);
                let d = concentric_disk(u) * radius;
                Some(center + t1 * d.x + t2 * d.y)
            }
            Light::Sphere { center, radius, .. } => {
                let to_p = p - center;
                let len = to_p.length();
                // Uniform on the hemisphere facing p (the whole sphere from inside).
                let (w, z) = if len > radius && len.is_finite() {
                    (to_p / len, u.x)
                } else {
                    (Vec3::Z, 2.0 * u.x - 1.0)
                };
                let (t1, t2) = basis(w);
                let r = (1.0 - z * z).max(0.0).sqrt();
                let phi = std::f32::consts::TAU * u.y;
                Some(center + (t1 * (r * phi.cos()) + t2 * (r * phi.sin()) + w * z) * radius)
            }
        }
    }

    /// The sample of this light seen from `p`; `u` in `[0, 1)²` picks the
    /// point on an area light (unused by point and directional lights).
    /// `None` where `p` is at the light. Always inlined into the shading
    /// loop (it was a call there, 10 % of bunny-mitsuba's profile; 1 thread,
    /// AMD EPYC, 3 alternated runs: bunny-mitsuba 1.80 -> 1.69 s, the card
    /// at 11 spp with variance allocation 0.67-0.75 -> 0.65-0.66 s,
    /// whitted-pov within the noise; images identical).
    #[inline(always)]
    pub fn sample(&self, p: Vec3, u: Vec2) -> Option<LightSample> {
        match *self {
            Light::Point {
                position,
                color,
                falloff,
            } => towards(p, position, color, falloff),
            Light::Directional { direction, color } => Some(LightSample {
                dir: -direction,
                dist: f32::INFINITY,
                radiance: color,
            }),
            Light::Rect { color, falloff, .. }
            | Light::Disk { color, falloff, .. }
            | Light::Sphere { color, falloff, .. } => towards(p, self.point(p, u)?, color, falloff),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn area_points_lie_on_the_light() {
        let rect = Light::Rect {
            corner: Vec3::new(9.0, 9.0, 16.0),
            u: Vec3::X,
            v: Vec3::Y,
            color: Vec3::ONE,
            falloff: Falloff::None,
        };
        let disk = Light::Disk {
            center: Vec3::new(0.0, 5.0, 0.0),
            normal: Vec3::new(0.0, -1.0, 0.0),
            radius: 2.0,
            color: Vec3::ONE,
            falloff: Falloff::None,
        };
        let sph = Light::Sphere {
            center: Vec3::new(0.0, 5.0, 0.0),
            radius: 2.0,
            color: Vec3::ONE,
            falloff: Falloff::None,
        };
        let p = Vec3::ZERO;
        for i in 0..100 {
            let u = Vec2::new((i % 10) as f32 / 10.0 + 0.05, (i / 10) as f32 / 10.0 + 0.05);
            let q = rect.point(p, u).unwrap();
            assert!(q.x >= 9.0 && q.x <= 10.0 && q.y >= 9.0 && q.y <= 10.0 && q.z == 16.0);
            let q = disk.point(p, u).unwrap();
            assert!((q.y - 5.0).abs() < 1e-6 && glam::Vec2::new(q.x, q.z).length() <= 2.0 + 1e-5);
            let q = sph.point(p, u).unwrap();
            assert!(((q - Vec3::new(0.0, 5.0, 0.0)).length() - 2.0).abs() < 1e-5);
            assert!(q.y <= 5.0 + 1e-5, "the facing half: {q}");
        }
    }
}
