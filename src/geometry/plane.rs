//! Ray–plane intersection, scalar and 8 rays at a time.
//!
//! The plane is kept in Hesse normal form `n·x = d` with a unit normal `n`
//! (lecture notes, "Schnittberechnung Ebene"). Inserting the ray `o + t v`
//! gives `t = (d - n·o) / (n·v)`; the normal at the hit is `n` as stored (not
//! flipped towards the ray), so both sides are hit.
//!
//! A ray parallel to the plane (`n·v = ±0`) misses, whether it lies in the
//! plane (`0/0`) or beside it (`x/0 = ±inf`): the denominator is tested, so no
//! NaN or infinity escapes. A denominator so small that `t` overflows misses
//! too (`t` must be finite). An invalid ray ([`Ray::is_valid`]: a NaN or
//! infinite component, a zero direction, an empty or NaN interval) misses:
//! an infinite direction would otherwise give `t = num / ±inf = 0`, a hit
//! at the origin. The scalar and 8-wide forms perform the same IEEE
//! operations in the same order and agree bit for bit.

use super::surface::{SurfaceHit, valid8};
use crate::math::Ray;
use glam::Vec3;
use wide::f32x8;

/// The plane `normal · x = d`, `normal` of unit length.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Plane {
    /// The unit normal `n`; also the normal of every hit.
    pub normal: Vec3,
    /// The offset `d = n·x` of every point `x` on the plane (the signed distance of
    /// the plane from the origin along `n`).
    pub d: f32,
}

impl Plane {
    /// The plane `n·x = d` for any non-zero finite `n` (normalised here, `d`
    /// scaled with it); `None` when `n` cannot be normalised or `d` is not
    /// finite.
    pub fn new(normal: Vec3, d: f32) -> Option<Plane> {
        let len = normal.length();
        let n = normal.try_normalize()?;
        let d = d / len;
        d.is_finite().then_some(Plane { normal: n, d })
    }

    /// The plane through `point` with normal direction `normal` (normalised
    /// here); `None` when `normal` cannot be normalised or `point` is not
    /// finite.
    pub fn from_point_normal(point: Vec3, normal: Vec3) -> Option<Plane> {
        let n = normal.try_normalize()?;
        let d = n.dot(point);
        d.is_finite().then_some(Plane { normal: n, d })
    }

    /// Signed distance of `p` from the plane (positive on the normal's side).
    #[inline]
    pub fn signed_distance(&self, p: Vec3) -> f32 {
        self.normal.dot(p) - self.d
    }

    /// The hit with `ray.tmin <= t <= tmax`, with the stored normal.
    #[inline]
    pub fn intersect(&self, ray: &Ray, tmax: f32) -> Option<SurfaceHit> {
        let n = self.normal;
        let (o, v) = (ray.org, ray.dir);
        let denom = n.x * v.x + n.y * v.y + n.z * v.z;
        let num = self.d - (n.x * o.x + n.y * o.y + n.z * o.z);
        let t = num / denom;
        let ok = ray.is_valid() && denom != 0.0 && t >= ray.tmin && t <= tmax && t.is_finite();
        ok.then_some(SurfaceHit {
            t: t + 0.0,
            normal: n,
        })
    }

    /// Eight rays in SoA form: the bitmask of the lanes hit with
    /// `tmin <= t <= tmax`, and per lane `t` (`+inf` in lanes missed). Lane `i`
    /// equals [`Plane::intersect`] on ray `i` bit for bit.
    #[inline]
    pub fn intersect8(
        &self,
        org: [f32x8; 3],
        dir: [f32x8; 3],
        tmin: f32x8,
        tmax: f32x8,
    ) -> (u32, f32x8) {
        let [nx, ny, nz] = self.normal.to_array().map(f32x8::splat);
        let denom = nx * dir[0] + ny * dir[1] + nz * dir[2];
        let num = f32x8::splat(self.d) - (nx * org[0] + ny * org[1] + nz * org[2]);
        let t = num / denom;
        let ok = valid8(org, dir, tmin, tmax)
            & !denom.simd_eq(f32x8::ZERO)
            & t.simd_ge(tmin)
            & t.simd_le(tmax)
            & t.is_finite();
        (ok.to_bitmask(), ok.select(t + f32x8::ZERO, f32x8::INFINITY))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::sphere::tests::{check_lanes, random_rays};
    use crate::math::rng::SplitMix64;

    fn ray(o: [f32; 3], d: [f32; 3]) -> Ray {
        Ray::new(Vec3::from(o), Vec3::from(d), 0.0, f32::INFINITY)
    }

    fn z2() -> Plane {
        Plane::from_point_normal(Vec3::new(0.0, 0.0, 2.0), Vec3::new(0.0, 0.0, 3.0)).unwrap()
    }

    #[test]
    fn construction() {
        let p = z2();
        assert_eq!(p.normal, Vec3::Z);
        assert_eq!(p.d, 2.0);
        assert_eq!(Plane::new(Vec3::new(0.0, 0.0, 2.0), 4.0), Some(p));
        assert_eq!(p.signed_distance(Vec3::new(5.0, -1.0, 3.5)), 1.5);
        assert!(Plane::new(Vec3::ZERO, 1.0).is_none());
        assert!(Plane::from_point_normal(Vec3::ONE, Vec3::ZERO).is_none());
        assert!(Plane::from_point_normal(Vec3::ONE, Vec3::new(f32::NAN, 0.0, 1.0)).is_none());
        assert!(Plane::from_point_normal(Vec3::new(f32::INFINITY, 0.0, 0.0), Vec3::X).is_none());
        let q =
            Plane::from_point_normal(Vec3::new(1.0, 1.0, 0.0), Vec3::new(1.0, 1.0, 0.0)).unwrap();
        assert!((q.d - 2.0f32.sqrt()).abs() < 1e-6);
        assert!((q.normal.length() - 1.0).abs() < 1e-7);
    }

    #[test]
    fn hits_with_known_t_and_stored_normal() {
        let h = z2()
            .intersect(&ray([1.0, 2.0, 5.0], [0.0, 0.0, -1.0]), f32::INFINITY)
            .unwrap();
        assert_eq!(
            h,
            SurfaceHit {
                t: 3.0,
                normal: Vec3::Z
            }
        );
        // From below: the stored normal, not flipped.
        let h = z2()
            .intersect(&ray([1.0, 2.0, -2.0], [0.0, 0.0, 2.0]), f32::INFINITY)
            .unwrap();
        assert_eq!(
            h,
            SurfaceHit {
                t: 2.0,
                normal: Vec3::Z
            }
        );
        // Oblique, non-unit direction: t in units of dir.
        let h = z2()
            .intersect(&ray([0.0, 0.0, 0.0], [3.0, -1.0, 0.5]), f32::INFINITY)
            .unwrap();
        assert_eq!(h.t, 4.0);
        // Behind: miss.
        assert!(
            z2().intersect(&ray([0.0, 0.0, 5.0], [0.0, 0.0, 1.0]), f32::INFINITY)
                .is_none()
        );
        // A tilted plane.
        let p =
            Plane::from_point_normal(Vec3::new(1.0, 0.0, 0.0), Vec3::new(1.0, 1.0, 0.0)).unwrap();
        let h = p
            .intersect(&ray([0.0, 0.0, 0.0], [1.0, 0.0, 0.0]), f32::INFINITY)
            .unwrap();
        assert!((h.t - 1.0).abs() < 1e-6);
    }

    #[test]
    fn parallel_and_in_plane_rays_miss_without_nan() {
        for d in [
            [1.0, 0.0, 0.0],
            [0.0, -1.0, 0.0],
            [1.0, 1.0, -0.0],
            [-0.0, 0.5, 0.0],
        ] {
            assert!(
                z2().intersect(&ray([0.0, 0.0, 5.0], d), f32::INFINITY)
                    .is_none(),
                "beside"
            );
            assert!(
                z2().intersect(&ray([0.0, 0.0, 2.0], d), f32::INFINITY)
                    .is_none(),
                "in the plane"
            );
        }
    }

    #[test]
    fn origin_on_plane_and_clipping() {
        let r = ray([3.0, 4.0, 2.0], [0.0, 0.0, 1.0]);
        let h = z2().intersect(&r, f32::INFINITY).unwrap();
        assert_eq!(h.t, 0.0);
        assert!(h.t.is_sign_positive());
        assert!(
            z2().intersect(&Ray { tmin: 1e-6, ..r }, f32::INFINITY)
                .is_none()
        );
        let r = ray([0.0, 0.0, 5.0], [0.0, 0.0, -1.0]);
        assert_eq!(z2().intersect(&r, 3.0).unwrap().t, 3.0, "tmax inclusive");
        assert_eq!(
            z2().intersect(&Ray { tmin: 3.0, ..r }, 3.0).unwrap().t,
            3.0,
            "tmin inclusive"
        );
        assert!(z2().intersect(&r, 2.999).is_none());
        assert!(
            z2().intersect(&Ray { tmin: 3.001, ..r }, f32::INFINITY)
                .is_none()
        );
    }

    #[test]
    fn tiny_denominator_does_not_give_infinite_t() {
        let r = ray([0.0, 0.0, 1.0e30], [1.0, 0.0, -1.0e-30]);
        assert!(z2().intersect(&r, f32::INFINITY).is_none());
    }

    #[test]
    fn wide_matches_scalar() {
        let planes = [
            z2(),
            Plane::from_point_normal(Vec3::new(0.5, -1.0, 0.25), Vec3::new(0.3, -2.0, 1.0))
                .unwrap(),
            Plane::from_point_normal(Vec3::ZERO, Vec3::X).unwrap(),
        ];
        for (k, p) in planes.into_iter().enumerate() {
            let surface = |rng: &mut SplitMix64| {
                // A point of the plane: project a random point onto it.
                let q = Vec3::new(
                    rng.range(-2.0, 2.0),
                    rng.range(-2.0, 2.0),
                    rng.range(-2.0, 2.0),
                );
                q - p.normal * p.signed_distance(q)
            };
            let behind = |rng: &mut SplitMix64| {
                let q = Vec3::new(
                    rng.range(-2.0, 2.0),
                    rng.range(-2.0, 2.0),
                    rng.range(-2.0, 2.0),
                );
                q - p.normal * (p.signed_distance(q).abs() + 0.5)
            };
            let rays = random_rays(1000, 20 + k as u64, surface, behind);
            let hits = check_lanes(
                &rays,
                |r| p.intersect(r, r.tmax),
                |o, d, t0, t1| p.intersect8(o, d, t0, t1),
            );
            assert!(hits > 100 && hits < 900, "{hits}");
        }
        // The axis-aligned plane x = 0 with rays in it and parallel to it.
        let p = Plane::from_point_normal(Vec3::ZERO, Vec3::X).unwrap();
        let rays = [
            ray([0.0, 0.0, 0.0], [0.0, 1.0, 0.0]),
            ray([-0.0, 3.0, 0.0], [-0.0, 1.0, 1.0]),
            ray([1.0, 0.0, 0.0], [0.0, 1.0, 0.0]),
            ray([1.0, 0.0, 0.0], [-1.0, 0.0, 0.0]),
            ray([0.0, 0.0, 0.0], [1.0, 0.0, 0.0]),
        ];
        let hits = check_lanes(
            &rays,
            |r| p.intersect(r, r.tmax),
            |o, d, t0, t1| p.intersect8(o, d, t0, t1),
        );
        assert_eq!(hits, 2);
    }
}
