//! The compact 4-wide BVH: collapsed from the binary BVH, child boxes in SoA
//! (one node is 128 bytes, 64-byte aligned), leaves of up to 4 triangles in
//! SoA blocks laid out for the triangle test `T`.

mod convert;
pub mod node;
mod packet;
mod traverse;

pub use packet::SINGLE_BELOW;

pub use node::{Bvh4Node, NodeRef};

use crate::geometry::{TriangleMesh, TriangleTest};
use crate::math::Aabb;

/// A 4-wide BVH over a triangle mesh, with triangle test `T`.
#[derive(Clone, Debug)]
pub struct Bvh4<T: TriangleTest> {
    /// The root reference (an inner node, a leaf, or empty).
    pub root: NodeRef,
    pub bounds: Aabb,
    pub nodes: Vec<Bvh4Node>,
    pub blocks: Vec<T::Block>,
    /// The packet kernel traces the rest of a subtree one ray at a time when
    /// fewer lanes than this are active (0: never).
    pub single_below: u32,
    /// The packet kernel's whole-packet interval early-out (on by default;
    /// measured in the README).
    pub packet_interval: bool,
}

impl<T: TriangleTest> Bvh4<T> {
    /// Collapse a binary BVH built over `mesh` into a 4-wide one.
    pub fn from_bvh2(bvh2: &super::Bvh2, mesh: &TriangleMesh) -> Self {
        convert::collapse(bvh2, mesh)
    }

    /// Build a binary BVH with `opts`, then collapse it.
    pub fn build(mesh: &TriangleMesh, opts: &super::BuildOptions) -> crate::Result<Self> {
        let b2 = super::build::build_mesh(mesh, opts)?;
        Ok(Self::from_bvh2(&b2, mesh))
    }

    pub fn node_bytes(&self) -> usize {
        self.nodes.len() * std::mem::size_of::<Bvh4Node>()
    }

    pub fn leaf_bytes(&self) -> usize {
        self.blocks.len() * std::mem::size_of::<T::Block>()
    }

    pub fn bytes(&self) -> usize {
        self.node_bytes() + self.leaf_bytes()
    }

    /// The SAH cost of the 4-wide tree (inner nodes cost `C_t` each, a leaf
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
                for c in 0..4 {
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
