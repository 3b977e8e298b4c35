//! Motion blur's moving objects: spheres and mesh instances in linear
//! motion, traced per ray at the ray's time.
//!
//! The lecture ("Distribution Raytracing Motion Blur"): every ray takes a
//! time in the shutter interval, and the moving objects are repositioned
//! per ray. A moving object is bounded by its box swept over the interval
//! (the union of its boxes at the opening and the closing: exact for linear
//! motion), and a ray is tested against an object only when it meets that
//! box. A sphere is placed at `center + velocity * time`; a mesh instance
//! keeps one static BVH of its triangles in object space, and the ray is
//! moved instead (`origin - velocity * time`: the same hit distance, no
//! rebuild per time).
//!
//! Static geometry stays in the ordinary accelerators, which know nothing
//! of time: the integrator asks this layer after them, with the static hit
//! as the bound, and a scene in which nothing moves has no layer at all.

use crate::accel::BuildOptions;
use crate::accel::bvh::Bvh4;
use crate::geometry::sphere::Sphere;
use crate::geometry::{TriangleMesh, Watertight};
use crate::math::{Aabb, Ray};
use crate::render::surface::Surf;
use crate::scene::{MovingSphere, Scene};
use crate::trace::Intersector;
use glam::Vec3;

struct Instance {
    bvh: Bvh4<Watertight>,
    mesh: TriangleMesh,
    velocity: Vec3,
    materials: Vec<u32>,
    /// The global id of its first triangle.
    base: u32,
}

/// The moving objects of a scene.
pub struct MotionLayer {
    spheres: Vec<MovingSphere>,
    instances: Vec<Instance>,
    /// The swept boxes: spheres first, then instances.
    bounds: Vec<Aabb>,
    /// The global id of the first moving sphere (after every static primitive).
    base: u32,
}

impl MotionLayer {
    /// The layer of `scene`'s moving objects, `None` when nothing moves.
    pub fn build(scene: &Scene) -> crate::Result<Option<Self>> {
        if scene.moving_spheres.is_empty() && scene.moving_meshes.is_empty() {
            return Ok(None);
        }
        let [t0, t1] = scene.camera.shutter;
        let base = (scene.mesh.len() + scene.spheres.len() + scene.boxes.len() + scene.planes.len())
            as u32;
        let mut bounds = Vec::new();
        for m in &scene.moving_spheres {
            let b = m.sphere.bounds();
            let at = |t: f32| Aabb::new(b.min + m.velocity * t, b.max + m.velocity * t);
            bounds.push(at(t0).union(at(t1)));
        }
        let opts = BuildOptions {
            block_size: 4,
            ..Default::default()
        };
        let mut instances = Vec::new();
        let mut next = base + scene.moving_spheres.len() as u32;
        for m in &scene.moving_meshes {
            let b = Aabb::from_points(&m.mesh.positions);
            let at = |t: f32| Aabb::new(b.min + m.velocity * t, b.max + m.velocity * t);
            bounds.push(at(t0).union(at(t1)));
            instances.push(Instance {
                bvh: Bvh4::<Watertight>::build(&m.mesh, &opts)?,
                mesh: m.mesh.clone(),
                velocity: m.velocity,
                materials: m.materials.clone(),
                base: next,
            });
            next += m.mesh.len() as u32;
        }
        Ok(Some(MotionLayer {
            spheres: scene.moving_spheres.clone(),
            instances,
            bounds,
            base,
        }))
    }

    /// The closest moving surface on `ray` at `time`, nearer than `tmax`
    /// (the static hit); with `ANY_HIT` the first one found.
    #[inline]
    pub fn trace<const ANY_HIT: bool>(&self, ray: &Ray, time: f32, tmax: f32) -> Option<Surf> {
        if !ray.is_valid() {
            return None;
        }
        let inv = ray.dir.recip();
        let mut best: Option<Surf> = None;
        let mut tmax = tmax.min(ray.tmax);
        let ns = self.spheres.len();
        for (k, b) in self.bounds.iter().enumerate() {
            if b.intersect(ray.org, inv, ray.tmin, tmax).is_none() {
                continue;
            }
            if k < ns {
                let m = &self.spheres[k];
                let s = Sphere::new(m.sphere.center + m.velocity * time, m.sphere.radius);
                if let Some(h) = s.intersect(ray, tmax)
                    && h.t < tmax
                {
                    tmax = h.t;
                    best = Some(Surf {
                        t: h.t,
                        prim: self.base + k as u32,
                        material: m.material,
                        ng: h.normal,
                        ns: h.normal,
                        closed: true,
                    });
                    if ANY_HIT {
                        return best;
                    }
                }
            } else {
                let inst = &self.instances[k - ns];
                let local = Ray::new(ray.org - inst.velocity * time, ray.dir, ray.tmin, tmax);
                let h = inst.bvh.trace1::<ANY_HIT>(&local);
                if h.is_hit() && h.t < tmax {
                    tmax = h.t;
                    let i = h.prim as usize;
                    let ng = inst.mesh.geometric_normal(i).normalize_or(Vec3::Z);
                    best = Some(Surf {
                        t: h.t,
                        prim: inst.base + h.prim,
                        material: inst.materials[i],
                        ng,
                        ns: ng,
                        closed: true,
                    });
                    if ANY_HIT {
                        return best;
                    }
                }
            }
        }
        best
    }
}
