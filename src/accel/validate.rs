//! Invariants of every tree, checked by the tests on every tree they build.

use super::MAX_DEPTH;
use super::bvh::{Bvh, NodeRef};
use super::bvh2::Bvh2;
use crate::geometry::{TriangleMesh, TriangleTest};
use crate::math::Aabb;

/// Check a binary BVH over `mesh`: every node's box contains its children's
/// (and a leaf's box its triangles'), every triangle is referenced exactly
/// once, and the depth is within [`MAX_DEPTH`].
pub fn validate_bvh2(b: &Bvh2, mesh: &TriangleMesh) -> Result<(), String> {
    let mut seen = vec![0u32; mesh.len()];
    let mut stack = vec![(0usize, 1usize)];
    let mut max_depth = 0;
    while let Some((i, d)) = stack.pop() {
        max_depth = max_depth.max(d);
        if d > MAX_DEPTH {
            return Err(format!("node {i} at depth {d} exceeds {MAX_DEPTH}"));
        }
        let n = b
            .nodes
            .get(i)
            .ok_or(format!("node index {i} out of range"))?;
        let nb = n.bounds();
        if n.is_leaf() {
            let range = n.first as usize..(n.first + n.count) as usize;
            let ids = b
                .prim_ids
                .get(range)
                .ok_or(format!("leaf {i} range out of range"))?;
            for &id in ids {
                let id = id as usize;
                if id >= mesh.len() {
                    return Err(format!(
                        "leaf {i} references triangle {id} of {}",
                        mesh.len()
                    ));
                }
                seen[id] += 1;
                if !nb.contains(&mesh.triangle_bounds(id)) {
                    return Err(format!("leaf {i} box does not contain triangle {id}"));
                }
            }
        } else {
            for c in [n.first as usize, n.first as usize + 1] {
                let cb = b
                    .nodes
                    .get(c)
                    .ok_or(format!("child {c} of {i} out of range"))?
                    .bounds();
                if !nb.contains(&cb) {
                    return Err(format!("node {i} box does not contain child {c}"));
                }
                stack.push((c, d + 1));
            }
        }
    }
    check_once(&seen)
}

fn check_once(seen: &[u32]) -> Result<(), String> {
    match seen.iter().position(|&c| c != 1) {
        Some(id) => Err(format!("triangle {id} is referenced {} times", seen[id])),
        None => Ok(()),
    }
}

/// Check a wide BVH (4- or 8-wide): boxes contain their subtrees' triangles, every
/// triangle is in exactly one block lane, leaf ranges are in bounds, the
/// depth is within [`MAX_DEPTH`], and blocks hold the mesh's exact triangles.
pub fn validate_bvh4<T: TriangleTest, const N: usize>(
    b: &Bvh<T, N>,
    mesh: &TriangleMesh,
) -> Result<(), String> {
    let mut seen = vec![0u32; mesh.len()];
    if b.root.is_empty() {
        return if mesh.is_empty() {
            Ok(())
        } else {
            Err("empty root over a non-empty mesh".into())
        };
    }
    let mut stack = vec![(b.root, b.bounds, 1usize)];
    while let Some((r, bounds, d)) = stack.pop() {
        if d > MAX_DEPTH {
            return Err(format!("depth {d} exceeds {MAX_DEPTH}"));
        }
        if r.is_inner() {
            let n = b.nodes.get(r.index()).ok_or("inner index out of range")?;
            for c in 0..N {
                if n.child[c] == NodeRef::EMPTY {
                    if !n.child_bounds(c).is_empty() {
                        return Err(format!("empty slot {c} of node {} has a box", r.index()));
                    }
                    continue;
                }
                let cb = n.child_bounds(c);
                if !bounds.contains(&cb) {
                    return Err(format!("node {} does not contain child {c}", r.index()));
                }
                stack.push((n.child[c], cb, d + 1));
            }
        } else if r.is_leaf() {
            let range = r.first_block()..r.first_block() + r.leaf_blocks();
            let blocks = b.blocks.get(range).ok_or("leaf blocks out of range")?;
            for blk in blocks {
                for (lane, &id) in T::block_ids(blk).iter().enumerate() {
                    if id == crate::geometry::triangle::NO_PRIM {
                        continue;
                    }
                    let id = id as usize;
                    if id >= mesh.len() {
                        return Err(format!("block references triangle {id} of {}", mesh.len()));
                    }
                    seen[id] += 1;
                    let tb = Aabb::from_points(&T::block_triangle(blk, lane));
                    let mb = mesh.triangle_bounds(id);
                    if !bounds.contains(&mb) {
                        return Err(format!("leaf box does not contain triangle {id}"));
                    }
                    // Fast blocks store edges, so corners are reconstructed
                    // with rounding: compare with a tolerance.
                    let tol = 1e-5 * (1.0 + mb.max.abs().max(mb.min.abs()).max_element());
                    if (tb.min - mb.min).abs().max_element() > tol
                        || (tb.max - mb.max).abs().max_element() > tol
                    {
                        return Err(format!(
                            "block lane of triangle {id} does not hold its corners"
                        ));
                    }
                }
            }
        }
    }
    check_once(&seen)
}
