//! The scene's accelerators and the one query interface over them.
//!
//! - Triangles: the 8-wide BVH ([`Bvh8`], watertight test, 4-triangle
//!   leaf blocks), with its 8-ray packet kernel. (The 4-wide one until
//!   2026-12-22: bunny-mitsuba, 1024 x 1024 at 16 spp, 2 threads, AMD EPYC,
//!   three alternated runs, 31.6 / 30.9 / 33.5 -> 35.1 / 34.5 / 34.9
//!   Mrays/s; images identical.) Dead end, 2026-12-22: each triangle's
//!   unit geometric normal precomputed at build instead of the surface
//!   record's gather, cross product and normalisation per hit (bunny-mitsuba,
//!   1 thread, 5 alternated runs, render seconds: 1.569 / 1.584 / 1.594 /
//!   1.745 / 1.756 before, 1.619 / 1.586 / 1.677 / 1.634 / 1.914 after): the
//!   normal's load misses as the corners' loads did.
//! - Spheres and axis-aligned boxes: the same wide BVH and kernels
//!   ([`crate::accel::Bvh`], single-ray and packet), with the primitives'
//!   own leaf tests as the parameter ([`SphereTest`], [`BoxTest`]: 4
//!   primitives per SoA block, one ray against a block or 8 rays against
//!   one primitive, bit for bit their scalar tests), built by the same SAH
//!   builder over the primitives' boxes (leaves of at most 4, one block
//!   each), primitives numbered in leaf order ([`ShapeTree`]). The leaf
//!   tests report `t` and the sphere's far-root flag (the hit's `u`); the
//!   normal is computed once, for the final hit ([`ShapeLeaf::normal`]).
//!   Ties between equal `t` go to the lower primitive, so every traversal
//!   and mode gives the same answer.
//! - Planes (unbounded): tested one by one (8 lanes at a time in packets),
//!   only in scenes that have planes.
//!
//! Formerly the spheres and boxes had a binary BVH each (`ShapeBvh`),
//! traced per packet by the binary BVH's unordered packet traversal with
//! one primitive's 8-wide test per leaf step, and per ray by its
//! single-ray traversal. Measured against it (the former binary and this
//! one alternating, 5 runs each, median CPU seconds, 2 threads, load
//! 2.8-3.1; images equal byte for byte; docs/render-profile.md): 1000
//! random spheres 2.57 -> 2.08 s (-19 %), the card (49 spheres, 64 spp)
//! 2.14 -> 2.24 s (+5 %), scenes/whitted-pov.toml (2 spheres) 0.78 ->
//! 0.74 s (-5 %, with the one-block case for trees of up to 4 primitives;
//! 0.81 s through the kernel, in the same run). The wide kernels pay where
//! the tree is deep enough to order; on the card's tree of a few nodes
//! their fixed cost per packet (interval bounds, octant groups, the SoA hit
//! state, the ordered traversal) is not won back (likely; not isolated).
//! Dead ends, measured the same way (card, 16 spp): 4-wide trees (0.62 s
//! against 0.60 8-wide; 2.07 against 1.83 s on 1000 spheres), never
//! switching to single rays (`single_below = 0`: 0.58), no whole-packet
//! interval test (0.58), an f32 filter in front of the f64 sphere test
//! (0.59; whitted-pov 0.76 against 0.75).
//!
//! [`SceneGeom`] combines the layers into one [`Intersector`], with one
//! `const bool` per layer: the layers a scene does not have are not in the
//! code at all (no sphere test, not even an empty-tree check, in a
//! triangle-only scene). Primitive ids are global: triangles first, then
//! spheres, boxes, planes; a later layer wins a tie in `t` against an
//! earlier one (each is traced below the closest hit so far, inclusive).
//! [`SceneTracer`] is the interface the integrator sees: whole wavefronts
//! at a time (one dynamic call per wavefront, never per ray), answered as
//! [`Surf`] records built once per final hit.

use crate::accel::build::{BuildPrim, build};
use crate::accel::bvh::{Bvh, NodeRef};
use crate::accel::bvh2::{Bvh2, Bvh2Node};
use crate::accel::{BuildOptions, Bvh8, MAX_DEPTH};
use crate::geometry::aabox::BoxTest;
use crate::geometry::leaf::NO_PRIM;
use crate::geometry::plane::Plane;
use crate::geometry::sphere::SphereTest;
use crate::geometry::{ShapeLeaf, Watertight};
use crate::math::packet::{LANES, Packet8, lane_mask};
use crate::math::{Aabb, Hit, Ray};
pub use crate::render::surface::Surf;
use crate::scene::Scene;
use crate::trace::Intersector;
use crate::trace::stream::{BATCH, StreamPolicy, trace_batch};
use bumpalo::Bump;
use glam::Vec3;
use wide::f32x8;

/// The width of the spheres' and boxes' BVHs: 8 (CPU seconds, old binary
/// and new alternating, 5 runs each, medians, 2 threads, load 4.3-5.4: on
/// 1000 random spheres, docs/render-profile.md, 8-wide 1.83 s, 4-wide
/// 2.07 s, the former binary shape BVH 2.21 s; on the card, 16 spp, 0.60 /
/// 0.62 / 0.54 s).
pub const SHAPE_WIDTH: usize = 8;

/// A wide BVH over analytic primitives of one kind, which are numbered and
/// stored in leaf order.
#[derive(Clone, Debug)]
pub struct ShapeTree<T: ShapeLeaf> {
    /// The wide BVH; its blocks hold the primitives with their global ids
    /// (`base` plus the index in `prims`).
    pub bvh: Bvh<T, SHAPE_WIDTH>,
    /// The primitives in leaf order (not the scene's order).
    pub prims: Vec<T::Prim>,
    /// The material of each primitive (in leaf order).
    pub materials: Vec<u32>,
    /// The global id of `prims[0]`.
    pub base: u32,
}

impl<T: ShapeLeaf> ShapeTree<T> {
    /// Build over `items`, with `materials[i]` the material of `items[i]`,
    /// the ids from `base` on (leaves of at most 4 primitives: the same
    /// binary tree, and so the same leaf order, as the former shape BVH's);
    /// both are reordered into leaf order.
    pub fn build(items: &[T::Prim], materials: &[u32], base: u32) -> Self {
        let prims: Vec<BuildPrim> = items
            .iter()
            .enumerate()
            .map(|(i, s)| {
                let b = T::bounds(s);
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
        // Up to 4 primitives: one block, the root a leaf ([`ShapeTree::trace8`]
        // tests it without the kernel), in scene order.
        let b2 = if items.len() <= 4 {
            Bvh2 {
                nodes: vec![Bvh2Node::leaf(
                    prims.iter().fold(Aabb::EMPTY, |a, p| a.union(p.bounds)),
                    0,
                    items.len() as u32,
                )],
                prim_ids: (0..items.len() as u32).collect(),
            }
        } else {
            build(prims, &opts)
        };
        let order: Vec<T::Prim> = b2.prim_ids.iter().map(|&i| items[i as usize]).collect();
        let bvh = Bvh::from_bvh2_with(&b2, |first, count| {
            let lane: Vec<(T::Prim, u32)> = (first..first + count)
                .map(|j| (order[j], base + j as u32))
                .collect();
            T::make_block(&lane)
        });
        ShapeTree {
            bvh,
            prims: order,
            materials: b2.prim_ids.iter().map(|&i| materials[i as usize]).collect(),
            base,
        }
    }

    /// The closest (or, with `ANY_HIT`, any) hit of `ray` (assumed valid)
    /// with `ray.tmin <= t <= ray.tmax`, its global id and `u` as the leaf
    /// test reports it: the wide BVH's single-ray kernel.
    #[inline]
    pub fn trace1<const ANY_HIT: bool>(&self, ray: &Ray) -> Hit {
        let mut h = Hit::MISS;
        if !self.bvh.root.is_empty() {
            self.bvh
                .traverse1::<ANY_HIT>(self.bvh.root, &T::setup(ray), &mut h);
        }
        h
    }

    /// The packet form of [`ShapeTree::trace1`]: the valid lanes of `p`,
    /// each below its `tmax`; a lane's hit replaces `hits[l]`, lanes without
    /// one are left as they are. The wide BVH's packet kernel.
    /// A tree of one block (up to 4 primitives: the root is a leaf) is
    /// its block, tested primitive by primitive without the kernel.
    #[inline]
    pub fn trace8<const ANY_HIT: bool>(&self, p: &Packet8, hits: &mut [Hit; LANES]) {
        let mut sub = [Hit::MISS; LANES];
        let root = self.bvh.root;
        if root.is_leaf() && root.leaf_blocks() == 1 {
            self.block8::<ANY_HIT>(&self.bvh.blocks[root.first_block()], p, &mut sub);
        } else {
            self.bvh
                .trace8::<ANY_HIT>(p, &mut sub, self.bvh.single_below);
        }
        for (h, s) in hits.iter_mut().zip(sub) {
            if s.is_hit() {
                *h = s;
            }
        }
    }

    /// The primitives of one block against the valid lanes of `p`: the
    /// packet kernel's leaf step (the same test, the same tie rule).
    #[inline(always)]
    fn block8<const ANY_HIT: bool>(&self, blk: &T::Block, p: &Packet8, sub: &mut [Hit; LANES]) {
        let mut tmax = p.tmax;
        let mut active = p.valid;
        for (i, &id) in T::block_ids(blk).iter().enumerate() {
            if id == NO_PRIM {
                break;
            }
            let (mut m, t, u, v) = T::intersect8(p, blk, i, tmax, active);
            if m == 0 {
                continue;
            }
            let (ta, ua, va) = (t.to_array(), u.to_array(), v.to_array());
            let hit = m;
            while m != 0 {
                let l = m.trailing_zeros() as usize;
                m &= m - 1;
                if ANY_HIT || sub[l].closer(ta[l], id) {
                    sub[l] = Hit {
                        t: ta[l],
                        prim: id,
                        u: ua[l],
                        v: va[l],
                    };
                }
            }
            if ANY_HIT {
                active &= !hit;
                if active == 0 {
                    return;
                }
            } else {
                tmax = lane_mask(hit).select(tmax.min(t), tmax);
            }
        }
    }

    /// Check the tree: every node's box contains its children's, every
    /// leaf's box its primitives' boxes, each primitive is in exactly one
    /// block lane with its id and its own data, ids are `base ..
    /// base + n`, padding comes last, and the depth is within `MAX_DEPTH`.
    pub fn validate(&self) -> Result<(), String> {
        let n = self.prims.len();
        let mut seen = vec![0u32; n];
        let b = &self.bvh;
        if b.root.is_empty() {
            return if n == 0 {
                Ok(())
            } else {
                Err("empty root over primitives".into())
            };
        }
        if !b.bounds.contains(
            &self
                .prims
                .iter()
                .fold(Aabb::EMPTY, |a, p| a.union(T::bounds(p))),
        ) {
            return Err("the root box does not contain the primitives".into());
        }
        let mut stack = vec![(b.root, b.bounds, 1usize)];
        while let Some((r, bounds, d)) = stack.pop() {
            if d > MAX_DEPTH {
                return Err(format!("depth {d} exceeds {MAX_DEPTH}"));
            }
            if r.is_inner() {
                let node = b.nodes.get(r.index()).ok_or("inner index out of range")?;
                for c in 0..SHAPE_WIDTH {
                    let cb = node.child_bounds(c);
                    if node.child[c] == NodeRef::EMPTY {
                        if !cb.is_empty() {
                            return Err(format!("empty slot {c} of node {} has a box", r.index()));
                        }
                        continue;
                    }
                    if !bounds.contains(&cb) {
                        return Err(format!("node {} does not contain child {c}", r.index()));
                    }
                    stack.push((node.child[c], cb, d + 1));
                }
            } else if r.is_leaf() {
                let range = r.first_block()..r.first_block() + r.leaf_blocks();
                let blocks = b.blocks.get(range).ok_or("leaf blocks out of range")?;
                for blk in blocks {
                    let ids = T::block_ids(blk);
                    if ids[0] == NO_PRIM {
                        return Err("an empty block".into());
                    }
                    for (lane, &id) in ids.iter().enumerate() {
                        if id == NO_PRIM {
                            if ids[lane..].iter().any(|&i| i != NO_PRIM) {
                                return Err("padding before a primitive in a block".into());
                            }
                            break;
                        }
                        let i = id.wrapping_sub(self.base) as usize;
                        if id < self.base || i >= n {
                            return Err(format!(
                                "block references id {id} outside {}..{}",
                                self.base,
                                self.base as usize + n
                            ));
                        }
                        seen[i] += 1;
                        let want = T::block_prim(&T::make_block(&[(self.prims[i], id)]), 0);
                        if T::block_prim(blk, lane) != want {
                            return Err(format!("block lane of primitive {id} does not hold it"));
                        }
                        if !bounds.contains(&T::bounds(&self.prims[i])) {
                            return Err(format!("leaf box does not contain primitive {id}"));
                        }
                    }
                }
            }
        }
        match seen.iter().position(|&c| c != 1) {
            Some(i) => Err(format!(
                "primitive {} is referenced {} times",
                self.base as usize + i,
                seen[i]
            )),
            None => Ok(()),
        }
    }
}

/// Every accelerator of a scene, built once.
pub struct SceneAccel {
    /// The triangles' 8-wide BVH (watertight test).
    pub mesh: Bvh8<Watertight>,
    /// The spheres' wide BVH.
    pub spheres: ShapeTree<SphereTest>,
    /// The boxes' wide BVH.
    pub boxes: ShapeTree<BoxTest>,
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
            spatial: scene.settings.spatial_splits,
            ..Default::default()
        };
        let mesh = Bvh8::<Watertight>::build(&scene.mesh, &opts)?;
        let sphere_base = scene.mesh.len() as u32;
        let box_base = sphere_base + scene.spheres.len() as u32;
        let plane_base = box_base + scene.boxes.len() as u32;
        Ok(SceneAccel {
            mesh,
            spheres: ShapeTree::build(&scene.spheres, &scene.sphere_materials, sphere_base),
            boxes: ShapeTree::build(&scene.boxes, &scene.box_materials, box_base),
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
            self.analytic1::<ANY_HIT>(ray, &mut best);
        }
        best
    }

    #[inline]
    fn trace8<const ANY_HIT: bool>(&self, p: &Packet8, hits: &mut [Hit; LANES]) {
        let a = self.accel;
        if M {
            <Bvh8<Watertight> as Intersector>::trace8::<ANY_HIT>(&a.mesh, p, hits);
        }
        if S || B {
            // Spheres, then boxes, each below every lane's closest hit so
            // far (inclusive: a tie in `t` goes to the later layer); with
            // `ANY_HIT` only the lanes without a hit.
            let mut below: Option<Packet8> = None;
            if M {
                below = Some(bounded::<ANY_HIT>(p, hits));
            }
            if S {
                a.spheres
                    .trace8::<ANY_HIT>(below.as_ref().unwrap_or(p), hits);
            }
            if B {
                if S {
                    below = Some(bounded::<ANY_HIT>(p, hits));
                }
                a.boxes.trace8::<ANY_HIT>(below.as_ref().unwrap_or(p), hits);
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

/// `p` with each valid lane's interval ending at its hit in `hits` (a lane
/// without one keeps its `tmax`); with `ANY_HIT` the lanes that have a hit
/// are no longer valid.
#[inline(always)]
fn bounded<const ANY_HIT: bool>(p: &Packet8, hits: &[Hit; LANES]) -> Packet8 {
    let mut q = p.clone();
    let mut tmax = p.tmax.to_array();
    for (l, h) in hits.iter().enumerate() {
        if p.valid >> l & 1 != 0 && h.is_hit() {
            if ANY_HIT {
                q.valid &= !(1 << l);
            } else {
                tmax[l] = tmax[l].min(h.t);
            }
        }
    }
    q.tmax = f32x8::new(tmax);
    q
}

impl<const M: bool, const S: bool, const B: bool, const P: bool> SceneGeom<'_, M, S, B, P> {
    /// Spheres and boxes for one ray, below `best` (inclusive).
    #[inline(always)]
    fn bounded1<const ANY_HIT: bool>(&self, ray: &Ray, best: &mut Hit) {
        let a = self.accel;
        if S {
            let r = Ray {
                tmax: ray.tmax.min(best.t),
                ..*ray
            };
            let h = a.spheres.trace1::<ANY_HIT>(&r);
            if h.is_hit() {
                *best = h;
                if ANY_HIT {
                    return;
                }
            }
        }
        if B {
            let r = Ray {
                tmax: ray.tmax.min(best.t),
                ..*ray
            };
            let h = a.boxes.trace1::<ANY_HIT>(&r);
            if h.is_hit() {
                *best = h;
            }
        }
    }

    /// Every analytic layer for one ray, below `best`.
    #[inline(always)]
    fn analytic1<const ANY_HIT: bool>(&self, ray: &Ray, best: &mut Hit) {
        if S || B {
            self.bounded1::<ANY_HIT>(ray, best);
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
            return self.sphere_surf(i, h, SphereTest::normal(&a.spheres.prims[i], ray, h));
        }
        if B && id >= a.box_base && id < a.plane_base {
            let i = (id - a.box_base) as usize;
            let n = BoxTest::normal(&a.boxes.prims[i], ray, h);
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
        if !S {
            self.wavefront::<false, _>(q, rays, coherent, hits, out, |r, h| self.surface(r, h));
            return;
        }
        assert!(rays.len() == hits.len() && rays.len() == out.len());
        for ((r, h), o) in rays
            .chunks(BATCH)
            .zip(hits.chunks_mut(BATCH))
            .zip(out.chunks_mut(BATCH))
        {
            trace_batch::<Self, false, Hit>(self, q.arena, r, h, coherent, q.policy, |h| *h);
            self.surfaces_spheres8(r, h, o);
        }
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
    /// The surface record of hit `h` on sphere `i` (of the sphere layer)
    /// with outward unit normal `n`.
    #[inline]
    fn sphere_surf(&self, i: usize, h: &Hit, n: Vec3) -> Surf {
        Surf {
            t: h.t,
            prim: h.prim,
            material: self.accel.spheres.materials[i],
            ng: n,
            ns: n,
            closed: true,
        }
    }

    /// The surface records of a batch ([`Self::surface`]'s, bit for bit),
    /// the spheres' normals eight at a time ([`Sphere::normals8`]): the
    /// other hits go straight through, the sphere hits wait in a group of
    /// eight (a last partial group is filled with copies of its first hit).
    ///
    /// [`Sphere::normals8`]: crate::geometry::sphere::Sphere::normals8
    fn surfaces_spheres8(&self, rays: &[Ray], hits: &[Hit], out: &mut [Surf]) {
        let a = self.accel;
        let mut group = [0u32; LANES];
        let mut n = 0;
        let flush = |group: &[u32; LANES], n: usize, out: &mut [Surf]| {
            let lane = |l: usize| group[if l < n { l } else { 0 }] as usize;
            let idx: [usize; LANES] = std::array::from_fn(lane);
            let sph = idx.map(|j| (hits[j].prim - a.sphere_base) as usize);
            let mut far = 0u32;
            for (l, &j) in idx.iter().enumerate() {
                far |= ((hits[j].u != 0.0) as u32) << l;
            }
            let normals = crate::geometry::sphere::Sphere::normals8(
                sph.map(|i| &a.spheres.prims[i]),
                idx.map(|j| &rays[j]),
                idx.map(|j| hits[j].t),
                far,
            );
            for l in 0..n {
                out[idx[l]] = self.sphere_surf(sph[l], &hits[idx[l]], normals[l]);
            }
        };
        for (j, (ray, hit)) in rays.iter().zip(hits).enumerate() {
            let id = hit.prim;
            if hit.is_hit() && id >= a.sphere_base && id < a.box_base {
                group[n] = j as u32;
                n += 1;
                if n == LANES {
                    flush(&group, n, out);
                    n = 0;
                }
            } else {
                out[j] = self.surface(ray, hit);
            }
        }
        if n > 0 {
            flush(&group, n, out);
        }
    }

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
    use crate::geometry::aabox::AaBox;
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
        accel.spheres.validate().unwrap();
        accel.boxes.validate().unwrap();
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
                // The wavefront's surface records (spheres' normals 8 at a
                // time) are the one-ray record's bits.
                let one = g.surface(r, &h[i]);
                let bits = |s: &Surf| {
                    (
                        s.t.to_bits(),
                        s.material,
                        s.ng.to_array().map(f32::to_bits),
                        s.ns.to_array().map(f32::to_bits),
                        s.closed,
                    )
                };
                assert_eq!(bits(&surf[i]), bits(&one), "{policy}: {r:?}");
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
        fn layer<T: ShapeLeaf>(prims: &[T::Prim], base: u32, r: &Ray, best: &mut Hit) {
            let tmax = r.tmax.min(best.t);
            let mut found: Option<(f32, u32)> = None;
            for (i, s) in prims.iter().enumerate() {
                if let Some((t, _)) = T::intersect_prim(s, r, found.map_or(tmax, |f| f.0))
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
            layer::<SphereTest>(&a.spheres.prims, a.sphere_base, r, &mut best);
        }
        if B {
            layer::<BoxTest>(&a.boxes.prims, a.box_base, r, &mut best);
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
