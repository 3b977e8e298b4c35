//! Collapse a binary BVH into an `N`-wide one.
//!
//! Each wide node takes the children of a binary node and repeatedly opens
//! the inner child of the largest surface area until it has `N` children: the
//! greedy choice that minimises the SAH of the collapsed node, since the cost
//! of an opened child moves from `C_t A(child)` to nothing at this level
//! (Wald, Benthin, Boulos 2008; the same rule as Embree's BVH4 collapse).
//! Binary leaves become runs of 4-triangle blocks.

use super::{Bvh, BvhNode, NodeRef};
use crate::accel::bvh2::Bvh2;
use crate::geometry::{LeafTest, TriangleMesh, TriangleTest};
use rayon::prelude::*;

pub(super) fn collapse<T: TriangleTest, const N: usize>(
    b2: &Bvh2,
    mesh: &TriangleMesh,
) -> Bvh<T, N> {
    let mut out = Bvh {
        root: NodeRef::EMPTY,
        bounds: b2.bounds(),
        nodes: Vec::with_capacity(b2.nodes.len() / 3 + 1),
        blocks: Vec::with_capacity(b2.prim_ids.len() / 3 + 1),
        single_below: super::SINGLE_BELOW,
        packet_interval: true,
        kernel1: super::Kernel1::Best,
        kernelp: super::KernelP::Best,
    };
    if b2.prim_ids.is_empty() {
        return out;
    }
    out.root = convert::<T, N>(b2, mesh, 0, &mut out.nodes, &mut out.blocks);
    out
}

fn leaf<T: TriangleTest>(
    b2: &Bvh2,
    mesh: &TriangleMesh,
    i: usize,
    blocks: &mut Vec<T::Block>,
) -> NodeRef {
    let n = &b2.nodes[i];
    let ids = &b2.prim_ids[n.first as usize..(n.first + n.count) as usize];
    let first = blocks.len();
    for chunk in ids.chunks(4) {
        let tris: Vec<_> = chunk
            .iter()
            .map(|&id| (mesh.triangle(id as usize), id))
            .collect();
        blocks.push(T::make_block(&tris));
    }
    NodeRef::leaf(first, blocks.len() - first)
}

fn convert<T: TriangleTest, const N: usize>(
    b2: &Bvh2,
    mesh: &TriangleMesh,
    i: usize,
    nodes: &mut Vec<BvhNode<N>>,
    blocks: &mut Vec<T::Block>,
) -> NodeRef {
    let n = &b2.nodes[i];
    if n.is_leaf() {
        return leaf::<T>(b2, mesh, i, blocks);
    }
    // Gather up to N children by opening the largest inner child.
    let mut kids = vec![n.first as usize, n.first as usize + 1];
    while kids.len() < N {
        let open = kids
            .iter()
            .enumerate()
            .filter(|&(_, &k)| !b2.nodes[k].is_leaf())
            .max_by(|a, b| {
                let aa = b2.nodes[*a.1].bounds().half_area();
                let ab = b2.nodes[*b.1].bounds().half_area();
                aa.total_cmp(&ab)
            })
            .map(|(j, _)| j);
        let Some(j) = open else { break };
        let k = kids.swap_remove(j);
        kids.push(b2.nodes[k].first as usize);
        kids.push(b2.nodes[k].first as usize + 1);
    }
    // Keep the children in a fixed order (by index) so the tree is a
    // function of the binary tree.
    kids.sort_unstable();
    let me = nodes.len();
    nodes.push(BvhNode::default());
    for (c, &k) in kids.iter().enumerate() {
        let r = convert::<T, N>(b2, mesh, k, nodes, blocks);
        let bounds = b2.nodes[k].bounds();
        nodes[me].set_child(c, r, bounds);
    }
    NodeRef::inner(me)
}

/// The same collapse as [`collapse`], node for node and block for block,
/// in two passes: the wide nodes in one depth-first pass over the binary
/// tree (no allocation per node), each leaf's blocks only numbered; then
/// every block packed in parallel, straight into its place.
pub(super) fn collapse_par<T: TriangleTest, const N: usize>(
    b2: &Bvh2,
    mesh: &TriangleMesh,
) -> Bvh<T, N> {
    let ids = &b2.prim_ids;
    collapse_with(b2, |first, count| {
        let mut tris = [([glam::Vec3::ZERO; 3], 0u32); 4];
        for (t, &id) in tris.iter_mut().zip(&ids[first..first + count]) {
            *t = (mesh.triangle(id as usize), id);
        }
        T::make_block(&tris[..count])
    })
}

/// [`collapse_par`] over any primitives: `pack(first, count)` makes the
/// block of the binary leaves' entries `prim_ids[first .. first + count]`.
pub(super) fn collapse_with<T: LeafTest, const N: usize>(
    b2: &Bvh2,
    pack: impl Fn(usize, usize) -> T::Block + Sync,
) -> Bvh<T, N> {
    let mut out = Bvh {
        root: NodeRef::EMPTY,
        bounds: b2.bounds(),
        nodes: Vec::with_capacity(b2.nodes.len() / 3 + 1),
        blocks: Vec::new(),
        single_below: super::SINGLE_BELOW,
        packet_interval: true,
        kernel1: super::Kernel1::Best,
        kernelp: super::KernelP::Best,
    };
    if b2.prim_ids.is_empty() {
        return out;
    }
    // Per block: its first entry in `prim_ids` and its primitive count.
    let mut src: Vec<(u32, u32)> = Vec::with_capacity(b2.prim_ids.len() / 3 + 1);
    out.root = shape::<N>(b2, 0, &mut out.nodes, &mut src);
    out.blocks = src
        .par_iter()
        .with_min_len(256)
        .map(|&(first, count)| pack(first as usize, count as usize))
        .collect();
    out
}

/// The first pass of [`collapse_par`]: [`convert`]'s recursion, with a
/// leaf's blocks appended to `src` instead of packed.
fn shape<const N: usize>(
    b2: &Bvh2,
    i: usize,
    nodes: &mut Vec<BvhNode<N>>,
    src: &mut Vec<(u32, u32)>,
) -> NodeRef {
    let n = &b2.nodes[i];
    if n.is_leaf() {
        let first = src.len();
        let end = n.first + n.count;
        let mut f = n.first;
        while f < end {
            let c = (end - f).min(4);
            src.push((f, c));
            f += c;
        }
        return NodeRef::leaf(first, src.len() - first);
    }
    let mut kids = [0usize; N];
    kids[0] = n.first as usize;
    kids[1] = n.first as usize + 1;
    let mut len = 2;
    while len < N {
        // The inner child of the largest area (the last of equals, as
        // `Iterator::max_by` picks in `convert`).
        let mut open: Option<(usize, f32)> = None;
        for (j, &k) in kids[..len].iter().enumerate() {
            if b2.nodes[k].is_leaf() {
                continue;
            }
            let a = b2.nodes[k].bounds().half_area();
            if open.is_none_or(|(_, best)| best.total_cmp(&a) != std::cmp::Ordering::Greater) {
                open = Some((j, a));
            }
        }
        let Some((j, _)) = open else { break };
        let k = kids[j];
        // `swap_remove` then two pushes, as in `convert`.
        kids[j] = kids[len - 1];
        kids[len - 1] = b2.nodes[k].first as usize;
        kids[len] = b2.nodes[k].first as usize + 1;
        len += 1;
    }
    let kids = &mut kids[..len];
    kids.sort_unstable();
    let me = nodes.len();
    nodes.push(BvhNode::default());
    for (c, &k) in kids.iter().enumerate() {
        let r = shape::<N>(b2, k, nodes, src);
        nodes[me].set_child(c, r, b2.nodes[k].bounds());
    }
    NodeRef::inner(me)
}
