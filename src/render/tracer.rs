//! The scene's accelerators and the one query interface over them.
//!
//! - Triangles: the 4-wide BVH ([`Bvh4`], watertight test, 4-triangle
//!   leaf blocks), with its 8-ray packet kernel.
//! - Spheres and axis-aligned boxes: a binary BVH each, from the same SAH
//!   builder over their bounding boxes ([`crate::accel::build::build`]),
//!   primitives reordered into leaf order; a single-ray traversal (near
//!   child first) and an 8-ray packet traversal (a node is visited when any
//!   lane enters it), with the primitives' own scalar and 8-wide tests in
//!   the leaves, which agree bit for bit; ties between equal `t` go to the
//!   lower primitive, so both traversals give the same answer.
//! - Planes (unbounded): tested one by one (8 lanes at a time in packets).
//!
//! [`SceneGeom`] combines the layers into one [`Intersector`], with one
//! `const bool` per layer: the layers a scene does not have are not in the
//! code at all (no sphere test, not even an empty-tree check, in a
//! triangle-only scene). Primitive ids are global: triangles first, then
//! spheres, boxes, planes. [`SceneTracer`] is the interface the integrator
//! sees: whole wavefronts at a time (one dynamic call per wavefront, never
//! per ray), answered as [`Surf`] records built once per final hit.

use crate::accel::build::{BuildPrim, build};
use crate::accel::bvh2::{Bvh2Node, traverse1, traverse8};
use crate::accel::{BuildOptions, Bvh4};
use crate::geometry::Watertight;
use crate::geometry::aabox::AaBox;
use crate::geometry::plane::Plane;
use crate::geometry::sphere::Sphere;
use crate::math::packet::{LANES, Packet8, lane_mask};
use crate::math::{Aabb, Hit, Ray};
pub use crate::render::surface::Surf;
use crate::scene::Scene;
use crate::trace::Intersector;
use crate::trace::stream::{BATCH, StreamPolicy, trace_batch};
use bumpalo::Bump;
use glam::Vec3;
use wide::f32x8;

/// A bounded analytic primitive.
pub trait Shape: Copy + Send + Sync {
    /// The bounding box the BVH is built over.
    fn bounds(&self) -> Aabb;
    /// The closest hit with `ray.tmin <= t <= tmax`, and a flag that
    /// [`Shape::normal`] takes back (a sphere's far root).
    fn hit(&self, ray: &Ray, tmax: f32) -> Option<(f32, bool)>;
    /// Eight rays (SoA): the lanes hit with `tmin <= t <= tmax`, their `t`
    /// and the lanes whose flag is set, bit for bit as [`Shape::hit`] per lane.
    fn hit8(&self, org: [f32x8; 3], dir: [f32x8; 3], tmin: f32x8, tmax: f32x8)
    -> (u32, f32x8, u32);
    /// The unit outward normal at the hit of `ray` at `t` with its flag.
    fn normal(&self, ray: &Ray, t: f32, flag: bool) -> Vec3;
}

impl Shape for Sphere {
    fn bounds(&self) -> Aabb {
        Sphere::bounds(self)
    }
    #[inline(always)]
    fn hit(&self, ray: &Ray, tmax: f32) -> Option<(f32, bool)> {
        self.intersect_t(ray, tmax)
    }
    #[inline(always)]
    fn hit8(
        &self,
        org: [f32x8; 3],
        dir: [f32x8; 3],
        tmin: f32x8,
        tmax: f32x8,
    ) -> (u32, f32x8, u32) {
        self.intersect8_side(org, dir, tmin, tmax)
    }
    fn normal(&self, ray: &Ray, t: f32, far: bool) -> Vec3 {
        // The test's accurate normal at the root it found, without the
        // roots again.
        self.normal_at(ray, t, far)
    }
}

impl Shape for AaBox {
    fn bounds(&self) -> Aabb {
        AaBox::bounds(self)
    }
    #[inline(always)]
    fn hit(&self, ray: &Ray, tmax: f32) -> Option<(f32, bool)> {
        self.intersect(ray, tmax).map(|h| (h.t, false))
    }
    #[inline(always)]
    fn hit8(
        &self,
        org: [f32x8; 3],
        dir: [f32x8; 3],
        tmin: f32x8,
        tmax: f32x8,
    ) -> (u32, f32x8, u32) {
        let (bits, t) = self.intersect8(org, dir, tmin, tmax);
        (bits, t, 0)
    }
    fn normal(&self, ray: &Ray, t: f32, _: bool) -> Vec3 {
        self.intersect(ray, t).map_or(Vec3::Z, |h| h.normal)
    }
}

/// A binary BVH over analytic primitives, which are stored in leaf order.
#[derive(Clone, Debug)]
pub struct ShapeBvh<T: Shape> {
    /// The binary BVH's nodes; a leaf's `first .. first + count` index `prims`.
    pub nodes: Vec<Bvh2Node>,
    /// The primitives in leaf order (not the scene's order).
    pub prims: Vec<T>,
    /// The material of each primitive (in leaf order).
    pub materials: Vec<u32>,
}

impl<T: Shape> ShapeBvh<T> {
    /// Build over `items`, with `materials[i]` the material of `items[i]`
    /// (leaves of at most 4 primitives); both are reordered into leaf order.
    pub fn build(items: &[T], materials: &[u32]) -> Self {
        let prims: Vec<BuildPrim> = items
            .iter()
            .enumerate()
            .map(|(i, s)| {
                let b = s.bounds();
                BuildPrim {
                    bounds: b,
                    centroid: b.center(),
                    id: i as u32,
                }
            })
            .collect();
        let opts = BuildOptions {
            max_leaf: 4,
            ..Default::default()
        };
        let b2 = build(prims, &opts);
        ShapeBvh {
            nodes: b2.nodes,
            prims: b2.prim_ids.iter().map(|&i| items[i as usize]).collect(),
            materials: b2.prim_ids.iter().map(|&i| materials[i as usize]).collect(),
        }
    }

    /// The closest (or, with `ANY_HIT`, any) hit below `tmax`: `(t, index,
    /// flag)` (the flag of [`Shape::hit`]);
    /// of hits at the same `t` the lower index, so that the answer does not
    /// depend on the order of the visit (and equals [`ShapeBvh::trace8`]'s).
    /// The binary BVH's single-ray traversal with the primitives' own tests
    /// in the leaves.
    #[inline]
    pub fn trace<const ANY_HIT: bool>(
        &self,
        ray: &Ray,
        inv: Vec3,
        tmax: f32,
    ) -> Option<(f32, u32, bool)> {
        let mut best: Option<(f32, u32, bool)> = None;
        traverse1::<ANY_HIT>(
            &self.nodes,
            ray.org,
            inv,
            ray.tmin,
            tmax,
            |first, count, tmax| {
                for i in first..first + count {
                    if let Some((t, flag)) = self.prims[i as usize].hit(ray, *tmax)
                        && best.is_none_or(|(bt, bi, _)| t < bt || i < bi)
                    {
                        best = Some((t, i, flag));
                        if ANY_HIT {
                            return true;
                        }
                        *tmax = t;
                    }
                }
                false
            },
        );
        best
    }

    /// The packet form of [`ShapeBvh::trace`]: the lanes of `active`, each
    /// below its `tmax` lane; `t`, `id` and the bits of `flags` receive each
    /// lane's closest hit (or, with `ANY_HIT`, a hit) and its flag, lanes
    /// without one are left as they are.
    /// The binary BVH's packet traversal with the primitives' 8-wide tests
    /// in the leaves, bit for bit as the scalar ones; ties go to the lower
    /// index, so every lane gets the answer of the single-ray traversal.
    #[inline]
    pub fn trace8<const ANY_HIT: bool>(
        &self,
        p: &Packet8,
        active: u32,
        tmax: &mut f32x8,
        t: &mut [f32; LANES],
        id: &mut [u32; LANES],
        flags: &mut u32,
    ) {
        traverse8::<ANY_HIT, false>(
            &self.nodes,
            p,
            active,
            tmax,
            |first, count, active, tmax| {
                for i in first..first + count {
                    let (hit, ti, fl) = self.prims[i as usize].hit8(p.org, p.dir, p.tmin, *tmax);
                    let mut m = hit & *active;
                    if m == 0 {
                        continue;
                    }
                    let ta = ti.to_array();
                    let mut won = 0;
                    while m != 0 {
                        let l = m.trailing_zeros() as usize;
                        m &= m - 1;
                        if ta[l] < t[l] || i < id[l] {
                            t[l] = ta[l];
                            id[l] = i;
                            won |= 1 << l;
                        }
                    }
                    *flags = (*flags & !won) | (fl & won);
                    if ANY_HIT {
                        *active &= !won;
                        *tmax = lane_mask(won).select(f32x8::NEG_INFINITY, *tmax);
                        if *active == 0 {
                            return;
                        }
                    } else {
                        *tmax = lane_mask(won).select(ti, *tmax);
                    }
                }
            },
        );
    }
}

/// Every accelerator of a scene, built once.
pub struct SceneAccel {
    /// The triangles' 4-wide BVH (watertight test).
    pub mesh: Bvh4<Watertight>,
    /// The spheres' BVH.
    pub spheres: ShapeBvh<Sphere>,
    /// The boxes' BVH.
    pub boxes: ShapeBvh<AaBox>,
    /// The planes, in scene order (unbounded: tested one by one).
    pub planes: Vec<Plane>,
    /// The material of each plane.
    pub plane_materials: Vec<u32>,
    /// The global id of the first sphere (the triangle count): a sphere's id is
    /// `sphere_base` plus its index in `spheres.prims` (leaf order).
    pub sphere_base: u32,
    /// The global id of the first box: `sphere_base` plus the sphere count; a
    /// box's id is `box_base` plus its index in `boxes.prims` (leaf order).
    pub box_base: u32,
    /// The global id of the first plane: `box_base` plus the box count; a
    /// plane's id is `plane_base` plus its index in `planes`.
    pub plane_base: u32,
    /// The moving objects (motion blur); `None` when nothing moves.
    pub motion: Option<crate::render::motion::MotionLayer>,
}

impl SceneAccel {
    /// Build every layer of `scene`. Errors when the scene has too many
    /// primitives for `u32` ids or a structure fails to build.
    pub fn build(scene: &Scene) -> crate::Result<Self> {
        if scene.primitive_count() >= u32::MAX as usize - 1 {
            return Err(crate::Error::invalid("the scene has too many primitives"));
        }
        let opts = BuildOptions {
            block_size: 4,
            ..Default::default()
        };
        let mesh = Bvh4::<Watertight>::build(&scene.mesh, &opts)?;
        let sphere_base = scene.mesh.len() as u32;
        let box_base = sphere_base + scene.spheres.len() as u32;
        let plane_base = box_base + scene.boxes.len() as u32;
        Ok(SceneAccel {
            mesh,
            spheres: ShapeBvh::build(&scene.spheres, &scene.sphere_materials),
            boxes: ShapeBvh::build(&scene.boxes, &scene.box_materials),
            planes: scene.planes.clone(),
            plane_materials: scene.plane_materials.clone(),
            sphere_base,
            box_base,
            plane_base,
            motion: crate::render::motion::MotionLayer::build(scene)?,
        })
    }
}

/// What a wavefront query needs besides the rays: the worker's arena (for
/// sorting) and the policy.
pub struct Query<'a> {
    /// The calling worker's scratch arena, for sorting rays into wavefronts.
    pub arena: &'a mut Bump,
    /// How each batch picks its kernel.
    pub policy: StreamPolicy,
}

/// Whole wavefronts against the scene: what the integrator calls.
pub trait SceneTracer: Sync {
    /// Closest hits of `rays` and their surfaces. `coherent`: the rays are
    /// in an order where runs of 8 are coherent (primary rays of a tile),
    /// so they are traced as packets without sorting.
    fn closest(
        &self,
        q: &mut Query,
        rays: &[Ray],
        coherent: bool,
        hits: &mut [Hit],
        out: &mut [Surf],
    );
    /// Whether anything lies on each ray's interval.
    fn occluded(
        &self,
        q: &mut Query,
        rays: &[Ray],
        coherent: bool,
        hits: &mut [Hit],
        out: &mut [bool],
    );
}

/// The scene's layers as one intersector, with the layers that are present
/// chosen at compile time: `M` triangles, `S` spheres, `B` boxes, `P` planes.
pub struct SceneGeom<'a, const M: bool, const S: bool, const B: bool, const P: bool> {
    /// The scene's accelerators.
    pub accel: &'a SceneAccel,
    /// The scene, for the surface records: the mesh, its vertex normals and
    /// the triangles' materials.
    pub scene: &'a Scene,
}

impl<const M: bool, const S: bool, const B: bool, const P: bool> Intersector
    for SceneGeom<'_, M, S, B, P>
{
    type Test = Watertight;

    #[inline]
    fn trace1<const ANY_HIT: bool>(&self, ray: &Ray) -> Hit {
        let a = self.accel;
        let mut best = Hit::MISS;
        if M {
            best = a.mesh.trace1::<ANY_HIT>(ray);
            if ANY_HIT && best.is_hit() {
                return best;
            }
        }
        if S || B || P {
            if !ray.is_valid() {
                return Hit::MISS;
            }
            let inv = Vec3::ONE / ray.dir;
            self.analytic1::<ANY_HIT>(ray, inv, &mut best);
        }
        best
    }

    #[inline]
    fn trace8<const ANY_HIT: bool>(&self, p: &Packet8, hits: &mut [Hit; LANES]) {
        let a = self.accel;
        if M {
            <Bvh4<Watertight> as Intersector>::trace8::<ANY_HIT>(&a.mesh, p, hits);
        }
        if S || B {
            // Spheres and boxes, 8 lanes at a time, below each lane's closest hit.
            let mut active = p.valid;
            let mut tmax = [f32::NEG_INFINITY; LANES];
            let ray_tmax = p.tmax.to_array();
            for l in 0..LANES {
                if ANY_HIT && hits[l].is_hit() {
                    active &= !(1 << l);
                } else {
                    tmax[l] = ray_tmax[l].min(hits[l].t);
                }
            }
            let mut tmax = f32x8::new(tmax);
            if S {
                layer8::<_, ANY_HIT>(&a.spheres, a.sphere_base, p, &mut active, &mut tmax, hits);
            }
            if B && active != 0 {
                layer8::<_, ANY_HIT>(&a.boxes, a.box_base, p, &mut active, &mut tmax, hits);
            }
        }
        if P {
            // Planes, 8 lanes at a time, below each lane's closest hit so far.
            let mut tmax = [f32::NEG_INFINITY; LANES];
            let ray_tmax = p.tmax.to_array();
            for (l, tm) in tmax.iter_mut().enumerate() {
                if p.valid >> l & 1 != 0 && !(ANY_HIT && hits[l].is_hit()) {
                    *tm = ray_tmax[l].min(hits[l].t);
                }
            }
            let mut tmax = f32x8::new(tmax);
            for (k, plane) in a.planes.iter().enumerate() {
                let (mask, t) = plane.intersect8(p.org, p.dir, p.tmin, tmax);
                if mask == 0 {
                    continue;
                }
                let ta = t.to_array();
                let mut mm = mask;
                while mm != 0 {
                    let l = mm.trailing_zeros() as usize;
                    mm &= mm - 1;
                    hits[l] = Hit {
                        t: ta[l],
                        prim: a.plane_base + k as u32,
                        u: 0.0,
                        v: 0.0,
                    };
                }
                if ANY_HIT {
                    tmax = lane_mask(mask).select(f32x8::NEG_INFINITY, tmax);
                } else {
                    tmax = tmax.min(t);
                }
            }
        }
    }
}

/// One bounded layer for a packet: hits below `tmax` replace `hits`.
#[inline(always)]
fn layer8<T: Shape, const ANY_HIT: bool>(
    tree: &ShapeBvh<T>,
    base: u32,
    p: &Packet8,
    active: &mut u32,
    tmax: &mut f32x8,
    hits: &mut [Hit; LANES],
) {
    let mut t = [f32::INFINITY; LANES];
    let mut id = [u32::MAX; LANES];
    let mut flags = 0;
    tree.trace8::<ANY_HIT>(p, *active, tmax, &mut t, &mut id, &mut flags);
    for l in 0..LANES {
        if id[l] != u32::MAX {
            hits[l] = Hit {
                t: t[l],
                prim: base + id[l],
                u: (flags >> l & 1) as f32,
                v: 0.0,
            };
            if ANY_HIT {
                *active &= !(1 << l);
            }
        }
    }
}

impl<const M: bool, const S: bool, const B: bool, const P: bool> SceneGeom<'_, M, S, B, P> {
    /// Spheres and boxes for one ray, below `best`.
    #[inline(always)]
    fn bounded1<const ANY_HIT: bool>(&self, ray: &Ray, inv: Vec3, best: &mut Hit) {
        let a = self.accel;
        let mut tmax = ray.tmax.min(best.t);
        if S && let Some((t, i, far)) = a.spheres.trace::<ANY_HIT>(ray, inv, tmax) {
            *best = Hit {
                t,
                prim: a.sphere_base + i,
                u: far as u32 as f32,
                v: 0.0,
            };
            if ANY_HIT {
                return;
            }
            tmax = t;
        }
        if B && let Some((t, i, _)) = a.boxes.trace::<ANY_HIT>(ray, inv, tmax) {
            *best = Hit {
                t,
                prim: a.box_base + i,
                u: 0.0,
                v: 0.0,
            };
        }
    }

    /// Every analytic layer for one ray, below `best`.
    #[inline(always)]
    fn analytic1<const ANY_HIT: bool>(&self, ray: &Ray, inv: Vec3, best: &mut Hit) {
        if S || B {
            self.bounded1::<ANY_HIT>(ray, inv, best);
            if ANY_HIT && best.is_hit() {
                return;
            }
        }
        if P {
            let a = self.accel;
            let mut tmax = ray.tmax.min(best.t);
            for (k, plane) in a.planes.iter().enumerate() {
                if let Some(h) = plane.intersect(ray, tmax) {
                    *best = Hit {
                        t: h.t,
                        prim: a.plane_base + k as u32,
                        u: 0.0,
                        v: 0.0,
                    };
                    if ANY_HIT {
                        return;
                    }
                    tmax = h.t;
                }
            }
        }
    }

    /// The surface record of a final hit.
    #[inline]
    fn surface(&self, ray: &Ray, h: &Hit) -> Surf {
        if !h.is_hit() {
            return Surf::MISS;
        }
        let a = self.accel;
        let sc = self.scene;
        let id = h.prim;
        if M && id < a.sphere_base {
            let i = id as usize;
            let ng = sc.mesh.geometric_normal(i).normalize_or(Vec3::Z);
            let mut ns = ng;
            if !sc.vertex_normals.is_empty() {
                let [i0, i1, i2] = sc.mesh.indices[i];
                let n = [i0, i1, i2].map(|k| sc.vertex_normals[k as usize]);
                if n.iter().all(|n| *n != Vec3::ZERO) {
                    let b = [1.0 - h.u - h.v, h.u, h.v];
                    let sn = (n[0] * b[0] + n[1] * b[1] + n[2] * b[2]).normalize_or(ng);
                    // Keep the shading normal on the geometric normal's side.
                    ns = if sn.dot(ng) > 0.0 { sn } else { ng };
                }
            }
            return Surf {
                t: h.t,
                prim: id,
                material: sc.triangle_materials[i],
                ng,
                ns,
                closed: true,
            };
        }
        if S && id >= a.sphere_base && id < a.box_base {
            let i = (id - a.sphere_base) as usize;
            // `u` is the far-root flag of the test that found the hit.
            let n = a.spheres.prims[i].normal(ray, h.t, h.u != 0.0);
            return Surf {
                t: h.t,
                prim: id,
                material: a.spheres.materials[i],
                ng: n,
                ns: n,
                closed: true,
            };
        }
        if B && id >= a.box_base && id < a.plane_base {
            let i = (id - a.box_base) as usize;
            let n = a.boxes.prims[i].normal(ray, h.t, false);
            return Surf {
                t: h.t,
                prim: id,
                material: a.boxes.materials[i],
                ng: n,
                ns: n,
                closed: true,
            };
        }
        let i = (id - a.plane_base) as usize;
        let n = a.planes[i].normal;
        Surf {
            t: h.t,
            prim: id,
            material: a.plane_materials[i],
            ng: n,
            ns: n,
            closed: false,
        }
    }
}

impl<const M: bool, const S: bool, const B: bool, const P: bool> SceneTracer
    for SceneGeom<'_, M, S, B, P>
{
    fn closest(
        &self,
        q: &mut Query,
        rays: &[Ray],
        coherent: bool,
        hits: &mut [Hit],
        out: &mut [Surf],
    ) {
        self.wavefront::<false, _>(q, rays, coherent, hits, out, |r, h| self.surface(r, h));
    }

    fn occluded(
        &self,
        q: &mut Query,
        rays: &[Ray],
        coherent: bool,
        hits: &mut [Hit],
        out: &mut [bool],
    ) {
        self.wavefront::<true, _>(q, rays, coherent, hits, out, |_, h| h.is_hit());
    }
}

impl<const M: bool, const S: bool, const B: bool, const P: bool> SceneGeom<'_, M, S, B, P> {
    /// A wavefront in batches through the stream's batch kernel; `finish`
    /// makes each ray's answer from its hit.
    #[inline]
    fn wavefront<const ANY_HIT: bool, O>(
        &self,
        q: &mut Query,
        rays: &[Ray],
        coherent: bool,
        hits: &mut [Hit],
        out: &mut [O],
        finish: impl Fn(&Ray, &Hit) -> O,
    ) {
        assert!(rays.len() == hits.len() && rays.len() == out.len());
        for ((r, h), o) in rays
            .chunks(BATCH)
            .zip(hits.chunks_mut(BATCH))
            .zip(out.chunks_mut(BATCH))
        {
            trace_batch::<Self, ANY_HIT, Hit>(self, q.arena, r, h, coherent, q.policy, |h| *h);
            for ((ray, hit), x) in r.iter().zip(h.iter()).zip(o.iter_mut()) {
                *x = finish(ray, hit);
            }
        }
    }
}

/// Run `f` with the tracer whose layers are `layers` (triangles, spheres,
/// boxes, planes): the one place where the 16 combinations are
/// instantiated. The choice is made once per render.
pub fn with_tracer<R>(
    layers: [bool; 4],
    accel: &SceneAccel,
    scene: &Scene,
    f: impl FnOnce(&dyn SceneTracer) -> R,
) -> R {
    macro_rules! arms {
        ($(($m:literal, $s:literal, $b:literal, $p:literal)),*) => {
            match layers {
                $([$m, $s, $b, $p] => f(&SceneGeom::<$m, $s, $b, $p> { accel, scene }),)*
            }
        };
    }
    arms!(
        (false, false, false, false),
        (false, false, false, true),
        (false, false, true, false),
        (false, false, true, true),
        (false, true, false, false),
        (false, true, false, true),
        (false, true, true, false),
        (false, true, true, true),
        (true, false, false, false),
        (true, false, false, true),
        (true, false, true, false),
        (true, false, true, true),
        (true, true, false, false),
        (true, true, false, true),
        (true, true, true, false),
        (true, true, true, true)
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::rng::SplitMix64;

    fn scene(name: &str) -> Scene {
        let p =
            std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("scenes/{name}.toml"));
        crate::scene::load(&p).unwrap()
    }

    /// Camera rays (coherent) and random rays: the single-ray kernel gives
    /// brute force's answers, and packets (lane by lane) and the stream's
    /// batch kernel (every policy) give the single-ray answers, the closest
    /// hit bit for bit.
    fn packets_agree<const M: bool, const S: bool, const B: bool, const P: bool>(sc: &Scene) {
        let accel = SceneAccel::build(sc).unwrap();
        let g = SceneGeom::<M, S, B, P> {
            accel: &accel,
            scene: sc,
        };
        let cam = crate::render::camera::Camera::new(&sc.camera, 64, 64);
        let mut rng = SplitMix64::new(7);
        let mut rays: Vec<Ray> = (0..64 * 64)
            .map(|i| {
                cam.ray(
                    (i % 64) as f32 + 0.5,
                    (i / 64) as f32 + 0.5,
                    glam::Vec2::ZERO,
                )
            })
            .collect();
        let b = sc
            .spheres
            .iter()
            .fold(Aabb::EMPTY, |b, s| b.union(s.bounds()));
        for _ in 0..4096 {
            let o = rng.point_in(b.min - 2.0, b.max + 2.0);
            let d = rng.point_in(Vec3::splat(-1.0), Vec3::splat(1.0));
            rays.push(Ray::new(o, d, 0.0, rng.range(1.0, 40.0)));
        }
        let mut hits = 0;
        for r8 in rays.chunks(LANES) {
            let p = Packet8::new(r8);
            let mut h = [Hit::MISS; LANES];
            g.trace8::<false>(&p, &mut h);
            let mut o = [Hit::MISS; LANES];
            g.trace8::<true>(&p, &mut o);
            for (l, r) in r8.iter().enumerate() {
                let want = g.trace1::<false>(r);
                // The single-ray kernel against every primitive, one by one.
                let oracle = brute::<M, S, B, P>(&accel, sc, r);
                assert_eq!(want.prim, oracle.prim, "{r:?}");
                assert_eq!(want.t.to_bits(), oracle.t.to_bits(), "{r:?}");
                assert_eq!(g.trace1::<true>(r).is_hit(), oracle.is_hit(), "{r:?}");
                assert_eq!(h[l].prim, want.prim, "{r:?}");
                assert_eq!(h[l].t.to_bits(), want.t.to_bits(), "{r:?}");
                assert_eq!(o[l].is_hit(), want.is_hit(), "{r:?}");
                hits += want.is_hit() as usize;
            }
        }
        assert!(hits > rays.len() / 4, "{hits} of {} rays hit", rays.len());
        // Whole wavefronts through the stream's batch kernel, every policy.
        let mut arena = Bump::new();
        for &policy in StreamPolicy::ALL {
            let mut q = Query {
                arena: &mut arena,
                policy,
            };
            let n = rays.len();
            let (mut h, mut surf, mut occl) =
                (vec![Hit::MISS; n], vec![Surf::MISS; n], vec![false; n]);
            g.closest(&mut q, &rays, false, &mut h, &mut surf);
            g.occluded(&mut q, &rays, false, &mut vec![Hit::MISS; n], &mut occl);
            for (i, r) in rays.iter().enumerate() {
                let want = g.trace1::<false>(r);
                assert_eq!(h[i].prim, want.prim, "{policy}: {r:?}");
                assert_eq!(h[i].t.to_bits(), want.t.to_bits(), "{policy}: {r:?}");
                assert_eq!(surf[i].prim, want.prim, "{policy}: {r:?}");
                assert_eq!(occl[i], want.is_hit(), "{policy}: {r:?}");
            }
        }
    }

    /// The closest hit by testing every primitive of every layer the
    /// geometry has, in the tracer's order: triangles, then spheres, boxes
    /// (each below the hit so far; within a layer, equal `t` to the lower
    /// index) and planes one after the other.
    fn brute<const M: bool, const S: bool, const B: bool, const P: bool>(
        a: &SceneAccel,
        sc: &Scene,
        r: &Ray,
    ) -> Hit {
        let mut best = if M {
            crate::trace::brute::Brute::<Watertight>::new(&sc.mesh).first_hit(r)
        } else {
            Hit::MISS
        };
        fn layer<T: Shape>(prims: &[T], base: u32, r: &Ray, best: &mut Hit) {
            let tmax = r.tmax.min(best.t);
            let mut found: Option<(f32, u32)> = None;
            for (i, s) in prims.iter().enumerate() {
                if let Some((t, _)) = s.hit(r, found.map_or(tmax, |f| f.0))
                    && found.is_none_or(|f| t < f.0)
                {
                    found = Some((t, i as u32));
                }
            }
            if let Some((t, i)) = found {
                *best = Hit {
                    t,
                    prim: base + i,
                    u: 0.0,
                    v: 0.0,
                };
            }
        }
        if S {
            layer(&a.spheres.prims, a.sphere_base, r, &mut best);
        }
        if B {
            layer(&a.boxes.prims, a.box_base, r, &mut best);
        }
        if P {
            for (k, plane) in a.planes.iter().enumerate() {
                if let Some(h) = plane.intersect(r, r.tmax.min(best.t)) {
                    best = Hit {
                        t: h.t,
                        prim: a.plane_base + k as u32,
                        u: 0.0,
                        v: 0.0,
                    };
                }
            }
        }
        best
    }

    #[test]
    fn packets_agree_with_single_rays() {
        let card = scene("card");
        packets_agree::<false, true, false, true>(&card);
        packets_agree::<true, true, true, true>(&card);
        let whitted = scene("whitted");
        packets_agree::<false, true, false, true>(&whitted);
        // Boxes: the card's spheres as boxes.
        let mut boxes = card.clone();
        boxes.boxes = card
            .spheres
            .iter()
            .map(|s| AaBox::from(s.bounds()))
            .collect();
        boxes.box_materials = card.sphere_materials.clone();
        packets_agree::<false, true, true, true>(&boxes);
    }
}
