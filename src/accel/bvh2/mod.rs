//! The binary BVH: the builder's output, the source of the 4-wide BVH, and
//! the baseline kernel: [`traverse`] holds its one single-ray and one
//! packet traversal, with the leaf test a parameter.

pub mod traverse;

use crate::geometry::{TriangleMesh, TriangleTest};
use crate::math::packet::{LANES, Packet8};
use crate::math::{Aabb, Hit, Ray};
use crate::trace::Intersector;
use glam::Vec3;
use std::marker::PhantomData;
pub use traverse::{traverse1, traverse8};

/// A node, 32 bytes: an interior node (`count == 0`) has its children at
/// `first` and `first + 1`; a leaf holds `prim_ids[first .. first + count]`.
#[derive(Clone, Copy, Debug, PartialEq)]
#[repr(C, align(32))]
pub struct Bvh2Node {
    /// Box minimum, x, y, z.
    pub min: [f32; 3],
    /// Interior: the left child's index (the right child is `first + 1`).
    /// Leaf: the first entry of its list in [`Bvh2::prim_ids`].
    pub first: u32,
    /// Box maximum, x, y, z.
    pub max: [f32; 3],
    /// A leaf's number of primitives; 0 for an interior node.
    pub count: u32,
}

impl Bvh2Node {
    /// A leaf with box `b` over `prim_ids[first .. first + count]`.
    pub fn leaf(b: Aabb, first: u32, count: u32) -> Self {
        Bvh2Node {
            min: b.min.into(),
            first,
            max: b.max.into(),
            count,
        }
    }
    /// An interior node with box `b` and children `left` and `left + 1`.
    pub fn inner(b: Aabb, left: u32) -> Self {
        Bvh2Node {
            min: b.min.into(),
            first: left,
            max: b.max.into(),
            count: 0,
        }
    }
    /// Whether this is a leaf: `count != 0`, or `first == 0` (no interior node
    /// points at the root, so that is the empty tree's one empty leaf).
    #[inline]
    pub fn is_leaf(&self) -> bool {
        self.count != 0 || self.first == 0
    }
    /// The node's box.
    #[inline]
    pub fn bounds(&self) -> Aabb {
        Aabb::new(Vec3::from(self.min), Vec3::from(self.max))
    }
}

/// A binary BVH: nodes (root at 0, siblings adjacent) and the primitive order.
#[derive(Clone, Debug)]
pub struct Bvh2 {
    /// The nodes: the root at 0, the two children of an interior node adjacent.
    pub nodes: Vec<Bvh2Node>,
    /// The primitive numbers ([`crate::accel::build::BuildPrim::id`]) in leaf
    /// order; a leaf lists `prim_ids[first .. first + count]`.
    pub prim_ids: Vec<u32>,
}

impl Bvh2 {
    /// The root's box ([`Aabb::EMPTY`] for an empty tree).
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

    /// Bytes of the nodes and the primitive order, not counting the mesh.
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
    /// The tree.
    pub bvh: &'a Bvh2,
    /// The mesh the tree was built over; `prim_ids` are its triangle numbers.
    pub mesh: &'a TriangleMesh,
    _t: PhantomData<T>,
}

impl<T: TriangleTest> Intersector for Bvh2Tracer<'_, T> {
    type Test = T;

    fn trace1<const ANY_HIT: bool>(&self, ray: &Ray) -> Hit {
        if !ray.is_valid() {
            return Hit::MISS;
        }
        let r = T::setup(ray);
        let mut best = Hit::MISS;
        let ids = &self.bvh.prim_ids;
        traverse1::<ANY_HIT>(
            &self.bvh.nodes,
            r.org,
            r.inv_dir,
            r.tmin,
            ray.tmax,
            |first, count, tmax| {
                // -- leaf: the triangles through the primitive order
                for &id in &ids[first as usize..(first + count) as usize] {
                    if let Some((t, u, v)) =
                        T::intersect(&r, self.mesh.triangle(id as usize), *tmax)
                        && best.closer(t, id)
                    {
                        best = Hit { t, prim: id, u, v };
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

    /// The packet kernel over the binary BVH (the baseline for the wide
    /// ones): [`traverse8`] with each leaf triangle tested against the
    /// active rays in the block form of the triangle test, so answers are
    /// bit-identical to the wide kernels'.
    fn trace8<const ANY_HIT: bool>(&self, p: &Packet8, hits: &mut [Hit; LANES]) {
        for (l, h) in hits.iter_mut().enumerate() {
            if p.valid >> l & 1 != 0 {
                *h = Hit::MISS;
            }
        }
        let ids = &self.bvh.prim_ids;
        let mut tmax = p.tmax;
        traverse8::<ANY_HIT, true>(
            &self.bvh.nodes,
            p,
            p.valid,
            &mut tmax,
            |first, count, active, tmax| {
                for &id in &ids[first as usize..(first + count) as usize] {
                    let blk = T::make_block(&[(self.mesh.triangle(id as usize), id)]);
                    let (mut m, t, u, v) = T::intersect_p(p, &blk, 0, *tmax, *active);
                    while m != 0 {
                        let l = m.trailing_zeros() as usize;
                        m &= m - 1;
                        let (t, u, v) = (t.as_array()[l], u.as_array()[l], v.as_array()[l]);
                        if ANY_HIT {
                            hits[l] = Hit { t, prim: id, u, v };
                            *active &= !(1 << l);
                        } else if hits[l].closer(t, id) {
                            hits[l] = Hit { t, prim: id, u, v };
                            tmax.as_mut_array()[l] = t;
                        }
                    }
                    if ANY_HIT && *active == 0 {
                        return;
                    }
                }
            },
        );
    }
}
