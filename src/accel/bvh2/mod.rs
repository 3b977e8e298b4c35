//! The binary BVH: the builder's output, the source of the 4-wide BVH, and
//! the baseline kernel.

use crate::geometry::{TriangleMesh, TriangleTest};
use crate::math::aabb::IZE_FAR;
use crate::math::packet::{LANES, Packet8, hmax, hmin, lane_mask};
use crate::math::{Aabb, Hit, Ray, TravRay};
use crate::trace::Intersector;
use glam::Vec3;
use std::marker::PhantomData;
use wide::f32x8;

/// A node, 32 bytes: an interior node (`count == 0`) has its children at
/// `first` and `first + 1`; a leaf holds `prim_ids[first .. first + count]`.
#[derive(Clone, Copy, Debug, PartialEq)]
#[repr(C, align(32))]
pub struct Bvh2Node {
    pub min: [f32; 3],
    pub first: u32,
    pub max: [f32; 3],
    pub count: u32,
}

impl Bvh2Node {
    pub fn leaf(b: Aabb, first: u32, count: u32) -> Self {
        Bvh2Node {
            min: b.min.into(),
            first,
            max: b.max.into(),
            count,
        }
    }
    pub fn inner(b: Aabb, left: u32) -> Self {
        Bvh2Node {
            min: b.min.into(),
            first: left,
            max: b.max.into(),
            count: 0,
        }
    }
    #[inline]
    pub fn is_leaf(&self) -> bool {
        self.count != 0 || self.first == 0
    }
    #[inline]
    pub fn bounds(&self) -> Aabb {
        Aabb::new(Vec3::from(self.min), Vec3::from(self.max))
    }
}

/// A binary BVH: nodes (root at 0, siblings adjacent) and the primitive order.
#[derive(Clone, Debug)]
pub struct Bvh2 {
    pub nodes: Vec<Bvh2Node>,
    pub prim_ids: Vec<u32>,
}

impl Bvh2 {
    pub fn bounds(&self) -> Aabb {
        self.nodes[0].bounds()
    }

    /// The SAH cost of the tree with the given constants, relative to the
    /// root's area: `sum_inner C_t A(n)/A(root) + sum_leaf C_i |n| A(n)/A(root)`.
    pub fn sah_cost(&self, traversal_cost: f32, intersect_cost: f32) -> f32 {
        let root = self.nodes[0].bounds().half_area().max(f32::MIN_POSITIVE) as f64;
        let mut cost = 0f64;
        let mut stack = vec![0usize];
        while let Some(i) = stack.pop() {
            let n = &self.nodes[i];
            let a = n.bounds().half_area() as f64 / root;
            if n.is_leaf() {
                cost += intersect_cost as f64 * n.count as f64 * a;
            } else {
                cost += traversal_cost as f64 * a;
                stack.push(n.first as usize);
                stack.push(n.first as usize + 1);
            }
        }
        cost as f32
    }

    pub fn bytes(&self) -> usize {
        self.nodes.len() * std::mem::size_of::<Bvh2Node>() + self.prim_ids.len() * 4
    }

    /// Bind the tree to its mesh and a triangle test for tracing.
    pub fn tracer<'a, T: TriangleTest>(&'a self, mesh: &'a TriangleMesh) -> Bvh2Tracer<'a, T> {
        Bvh2Tracer {
            bvh: self,
            mesh,
            _t: PhantomData,
        }
    }
}

/// The binary BVH bound to its mesh: the baseline single-ray kernel.
pub struct Bvh2Tracer<'a, T: TriangleTest> {
    pub bvh: &'a Bvh2,
    pub mesh: &'a TriangleMesh,
    _t: PhantomData<T>,
}

impl<T: TriangleTest> Intersector for Bvh2Tracer<'_, T> {
    type Test = T;

    fn trace8<const ANY_HIT: bool>(&self, p: &Packet8, hits: &mut [Hit; LANES]) {
        self.packet::<ANY_HIT>(p, hits);
    }

    fn trace1<const ANY_HIT: bool>(&self, ray: &Ray) -> Hit {
        if !ray.is_valid() {
            return Hit::MISS;
        }
        let r = TravRay::new(ray);
        let nodes = &self.bvh.nodes;
        let mut best = Hit::MISS;
        let mut tmax = ray.tmax;
        let mut stack = [(0u32, 0f32); 2 * super::MAX_DEPTH];
        let mut sp = 0;
        if nodes[0]
            .bounds()
            .intersect(r.org, r.inv_dir, r.tmin, tmax)
            .is_none()
        {
            return best;
        }
        let mut cur = 0u32;
        loop {
            let n = &nodes[cur as usize];
            if n.is_leaf() {
                // -- leaf: the triangles through the primitive order
                for &id in &self.bvh.prim_ids[n.first as usize..(n.first + n.count) as usize] {
                    if let Some((t, u, v)) = T::intersect(&r, self.mesh.triangle(id as usize), tmax)
                        && best.closer(t, id)
                    {
                        best = Hit { t, prim: id, u, v };
                        if ANY_HIT {
                            return best;
                        }
                        tmax = t;
                    }
                }
            } else {
                // -- interior: both children, the nearer first
                let a = n.first;
                let b = a + 1;
                let ha = nodes[a as usize]
                    .bounds()
                    .intersect(r.org, r.inv_dir, r.tmin, tmax);
                let hb = nodes[b as usize]
                    .bounds()
                    .intersect(r.org, r.inv_dir, r.tmin, tmax);
                match (ha, hb) {
                    (Some(x), Some(y)) => {
                        let (near, far, tfar) = if ANY_HIT || x.0 <= y.0 {
                            (a, b, y.0)
                        } else {
                            (b, a, x.0)
                        };
                        stack[sp] = (far, tfar);
                        sp += 1;
                        cur = near;
                        continue;
                    }
                    (Some(_), None) => {
                        cur = a;
                        continue;
                    }
                    (None, Some(_)) => {
                        cur = b;
                        continue;
                    }
                    (None, None) => {}
                }
            }
            // -- pop the next node still in front of the closest hit
            loop {
                if sp == 0 {
                    return best;
                }
                sp -= 1;
                let (node, tn) = stack[sp];
                if tn <= tmax {
                    cur = node;
                    break;
                }
            }
        }
    }
}

impl<T: TriangleTest> Bvh2Tracer<'_, T> {
    /// The packet kernel over the binary BVH (the baseline for the 4-wide
    /// one): both children's boxes against the 8 rays, the nearer (by the
    /// smallest entry distance over the rays that hit it) first; leaves test
    /// each triangle against the active rays with the block form of the
    /// triangle test, so answers are bit-identical to the 4-wide kernels'.
    fn packet<const ANY_HIT: bool>(&self, p: &Packet8, hits: &mut [Hit; LANES]) {
        for (l, h) in hits.iter_mut().enumerate() {
            if p.valid >> l & 1 != 0 {
                *h = Hit::MISS;
            }
        }
        let nodes = &self.bvh.nodes;
        let inf = f32x8::splat(f32::INFINITY);
        let ninf = f32x8::splat(f32::NEG_INFINITY);
        let ize = f32x8::splat(IZE_FAR);
        for (octant, lanes) in p.octant_groups(p.valid) {
            let neg = [0, 1, 2].map(|a| (octant >> a) & 1 != 0);
            let mut active = lanes;
            let mut active_v = lane_mask(active);
            let mut tmax = p.tmax;
            // entry distances of node `i` for the active rays, or None
            let test = |i: usize, tmax: f32x8, active_v: f32x8| {
                let n = &nodes[i];
                let mut tn = p.tmin;
                let mut tf = tmax;
                for (a, &neg) in neg.iter().enumerate() {
                    let (lo, hi) = if neg {
                        (n.max[a], n.min[a])
                    } else {
                        (n.min[a], n.max[a])
                    };
                    tn = ((f32x8::splat(lo) - p.org[a]) * p.inv[a]).fast_max(tn);
                    tf = ((f32x8::splat(hi) - p.org[a]) * p.inv[a] * ize).fast_min(tf);
                }
                let hm = tn.simd_le(tf) & active_v;
                hm.any().then(|| hmin(hm.select(tn, inf)))
            };
            let mut stack = [(0u32, 0f32); 2 * super::MAX_DEPTH];
            let mut sp = 0;
            let Some(d0) = test(0, tmax, active_v) else {
                continue;
            };
            stack[sp] = (0, d0);
            sp += 1;
            while sp > 0 {
                sp -= 1;
                let (i, d) = stack[sp];
                let reach = hmax(active_v.select(tmax, ninf));
                if d > reach {
                    continue;
                }
                let n = &nodes[i as usize];
                if n.is_leaf() {
                    for &id in &self.bvh.prim_ids[n.first as usize..(n.first + n.count) as usize] {
                        let blk = T::make_block(&[(self.mesh.triangle(id as usize), id)]);
                        let (mut m, t, u, v) = T::intersect8(p, &blk, 0, tmax, active);
                        while m != 0 {
                            let l = m.trailing_zeros() as usize;
                            m &= m - 1;
                            let (t, u, v) = (t.as_array()[l], u.as_array()[l], v.as_array()[l]);
                            if ANY_HIT {
                                hits[l] = Hit { t, prim: id, u, v };
                                active &= !(1 << l);
                            } else if hits[l].closer(t, id) {
                                hits[l] = Hit { t, prim: id, u, v };
                                tmax.as_mut_array()[l] = t;
                            }
                        }
                    }
                    if ANY_HIT {
                        if active == 0 {
                            break;
                        }
                        active_v = lane_mask(active);
                    }
                    continue;
                }
                let (a, b) = (n.first, n.first + 1);
                match (
                    test(a as usize, tmax, active_v),
                    test(b as usize, tmax, active_v),
                ) {
                    (Some(da), Some(db)) => {
                        // push the farther first, so the nearer pops next
                        let (near, far) = if da <= db {
                            ((a, da), (b, db))
                        } else {
                            ((b, db), (a, da))
                        };
                        stack[sp] = far;
                        stack[sp + 1] = near;
                        sp += 2;
                    }
                    (Some(da), None) => {
                        stack[sp] = (a, da);
                        sp += 1;
                    }
                    (None, Some(db)) => {
                        stack[sp] = (b, db);
                        sp += 1;
                    }
                    (None, None) => {}
                }
            }
        }
    }
}
