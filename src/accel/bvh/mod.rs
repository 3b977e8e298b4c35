//! The compact wide BVH: collapsed from the binary BVH, child boxes in SoA,
//! leaves of up to 4 primitives in SoA blocks laid out for the leaf test
//! `T` ([`LeafTest`]: a triangle test, or the renderer's spheres and boxes,
//! [`crate::geometry::sphere::SphereTest`],
//! [`crate::geometry::aabox::BoxTest`]). The width `N` is a const
//! parameter, instantiated in one place: [`Bvh4`] (the 4-wide BVH: 128-byte
//! nodes, child boxes tested with `f32x4`) and [`Bvh8`] (256-byte nodes,
//! `f32x8`), with one kernel body for both and for every leaf test.

mod convert;
pub mod node;
mod packet;
mod traverse;

pub use packet::{KernelP, SINGLE_BELOW};
pub use traverse::Kernel1;

pub use node::{Bvh4Node, BvhNode, NodeRef};

use crate::geometry::{LeafTest, TriangleMesh, TriangleTest};

/// Traversal stack entries: a level pushes at most `N - 1` children, so
/// `7 * MAX_DEPTH` covers the widest node (8) at the deepest tree.
pub(crate) const STACK: usize = 7 * super::MAX_DEPTH;
use crate::math::Aabb;

/// The 4-wide BVH.
pub type Bvh4<T> = Bvh<T, 4>;
/// The 8-wide BVH.
pub type Bvh8<T> = Bvh<T, 8>;

/// An `N`-wide BVH over a triangle mesh (triangle test `T`) or over
/// analytic primitives (their leaf test `T`).
#[derive(Clone, Debug)]
pub struct Bvh<T: LeafTest, const N: usize> {
    /// The root reference (an inner node, a leaf, or empty).
    pub root: NodeRef,
    /// The root box: the binary BVH's root box ([`Aabb::EMPTY`] for an empty tree).
    pub bounds: Aabb,
    /// The inner nodes, indexed by [`NodeRef::index`].
    pub nodes: Vec<BvhNode<N>>,
    /// The leaf blocks of up to 4 primitives each, indexed by
    /// [`NodeRef::first_block`]; they hold the primitives themselves, in the
    /// layout of the test `T`, so the tree does not borrow the mesh.
    pub blocks: Vec<T::Block>,
    /// The packet kernel traces the rest of a subtree one ray at a time when
    /// fewer lanes than this are active (0: never).
    pub single_below: u32,
    /// The packet kernel's whole-packet interval early-out (on by default;
    /// measured in the README).
    pub packet_interval: bool,
    /// The single-ray kernel's variant ([`Kernel1::Best`] unless measuring).
    pub kernel1: Kernel1,
    /// The packet kernel's variant ([`KernelP::Best`] unless measuring).
    pub kernelp: KernelP,
}

impl<T: TriangleTest, const N: usize> Bvh<T, N> {
    /// Collapse a binary BVH built over `mesh` into an `N`-wide one (the
    /// leaf blocks packed in parallel).
    pub fn from_bvh2(bvh2: &super::Bvh2, mesh: &TriangleMesh) -> Self {
        convert::collapse_par(bvh2, mesh)
    }

    /// The same collapse on one thread, a `Vec` per node and per block
    /// (the first one, kept to measure [`Bvh::from_bvh2`] against; the
    /// trees are equal).
    pub fn from_bvh2_sequential(bvh2: &super::Bvh2, mesh: &TriangleMesh) -> Self {
        convert::collapse(bvh2, mesh)
    }

    /// Build a binary BVH with `opts`, then collapse it (and order the
    /// slots, [`super::BuildOptions::area_slots`]).
    pub fn build(mesh: &TriangleMesh, opts: &super::BuildOptions) -> crate::Result<Self> {
        let b2 = super::build::build_mesh(mesh, opts)?;
        let mut bvh = if opts.steps >= super::build::Steps::Full {
            Self::from_bvh2(&b2, mesh)
        } else {
            Self::from_bvh2_sequential(&b2, mesh)
        };
        if opts.area_slots {
            bvh.order_slots_by_area();
        }
        Ok(bvh)
    }
}

impl<T: LeafTest, const N: usize> Bvh<T, N> {
    /// Collapse a binary BVH into an `N`-wide one whose leaf blocks
    /// `pack(first, count)` makes from the binary leaves' entries
    /// `prim_ids[first .. first + count]` (at most 4; in parallel): the
    /// collapse of [`Bvh::from_bvh2`] over any primitives.
    pub fn from_bvh2_with(
        bvh2: &super::Bvh2,
        pack: impl Fn(usize, usize) -> T::Block + Sync,
    ) -> Self {
        convert::collapse_with(bvh2, pack)
    }

    /// Order every node's children by the surface area of their boxes,
    /// largest first ([`BvhNode::order_slots_by_area`]): the any-hit
    /// kernels' visiting order. The answers do not change (closest hits
    /// are ordered by distance and ties broken by triangle number).
    pub fn order_slots_by_area(&mut self) {
        use rayon::prelude::*;
        self.nodes
            .par_iter_mut()
            .with_min_len(1024)
            .for_each(|n| n.order_slots_by_area());
    }

    /// Bytes of the node pool, not counting the leaf blocks.
    pub fn node_bytes(&self) -> usize {
        self.nodes.len() * std::mem::size_of::<BvhNode<N>>()
    }

    /// Bytes of the leaf blocks (the triangles' copies and ids).
    pub fn leaf_bytes(&self) -> usize {
        self.blocks.len() * std::mem::size_of::<T::Block>()
    }

    /// Bytes of nodes and leaf blocks: all the tree holds (the mesh is not
    /// counted).
    pub fn bytes(&self) -> usize {
        self.node_bytes() + self.leaf_bytes()
    }

    /// The SAH cost of the wide tree (inner nodes cost `C_t` each, a leaf
    /// block `C_i` per triangle slot), relative to the root's area.
    pub fn sah_cost(&self, traversal_cost: f32, intersect_cost: f32) -> f32 {
        let root = self.bounds.half_area().max(f32::MIN_POSITIVE) as f64;
        let mut cost = 0f64;
        let mut stack = vec![(self.root, self.bounds)];
        while let Some((r, b)) = stack.pop() {
            let a = b.half_area() as f64 / root;
            if r.is_inner() {
                cost += traversal_cost as f64 * a;
                let n = &self.nodes[r.index()];
                for c in 0..N {
                    if !n.child[c].is_empty() {
                        stack.push((n.child[c], n.child_bounds(c)));
                    }
                }
            } else if r.is_leaf() {
                cost += intersect_cost as f64 * 4.0 * r.leaf_blocks() as f64 * a;
            }
        }
        cost as f32
    }
}
