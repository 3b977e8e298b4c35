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
    validate_bvh2_with(b, mesh, false)
}

/// Check a binary BVH with spatial splits ([`crate::accel::build::spatial`])
/// over `mesh`: as [`validate_bvh2`], but a triangle may be in several
/// leaves (never twice in one), each leaf's box holding a part of it, and
/// the leaves' boxes together must cover it (`check_coverage`).
pub fn validate_bvh2_split(b: &Bvh2, mesh: &TriangleMesh) -> Result<(), String> {
    validate_bvh2_with(b, mesh, true)
}

fn validate_bvh2_with(b: &Bvh2, mesh: &TriangleMesh, split: bool) -> Result<(), String> {
    let mut seen = vec![0u32; mesh.len()];
    let mut parts = Vec::new();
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
                if split {
                    parts.push((id as u32, nb));
                } else if !nb.contains(&mesh.triangle_bounds(id)) {
                    return Err(format!("leaf {i} box does not contain triangle {id}"));
                }
            }
            if split {
                let mut sorted = ids.to_vec();
                sorted.sort_unstable();
                if let Some(w) = sorted.windows(2).find(|w| w[0] == w[1]) {
                    return Err(format!("leaf {i} holds triangle {} twice", w[0]));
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
    if split {
        check_coverage(mesh, &seen, parts)
    } else {
        check_once(&seen)
    }
}

/// Every triangle is referenced at least once, and the boxes of the leaves
/// that reference it cover it: its corners and the points of a barycentric
/// grid (in `f64`, 45 per triangle) each lie in one of them.
fn check_coverage(
    mesh: &TriangleMesh,
    seen: &[u32],
    mut parts: Vec<(u32, Aabb)>,
) -> Result<(), String> {
    if let Some(id) = seen.iter().position(|&c| c == 0) {
        return Err(format!("triangle {id} is in no leaf"));
    }
    parts.sort_unstable_by_key(|p| p.0);
    const N: usize = 8;
    for group in parts.chunk_by(|a, b| a.0 == b.0) {
        let id = group[0].0 as usize;
        let tri = mesh.triangle(id);
        if !tri.iter().all(|p| p.is_finite()) {
            continue;
        }
        for i in 0..=N {
            for j in 0..=N - i {
                let (u, v) = (i as f64 / N as f64, j as f64 / N as f64);
                let p: [f64; 3] = std::array::from_fn(|k| {
                    tri[0][k] as f64 * (1.0 - u - v) + tri[1][k] as f64 * u + tri[2][k] as f64 * v
                });
                let inside = |b: &Aabb| {
                    (0..3).all(|k| {
                        let slack = 1e-12 * (1.0 + p[k].abs());
                        b.min[k] as f64 - slack <= p[k] && p[k] <= b.max[k] as f64 + slack
                    })
                };
                if !group.iter().any(|(_, b)| inside(b)) {
                    return Err(format!(
                        "triangle {id}: its point {p:?} is in none of its {} leaves' boxes",
                        group.len()
                    ));
                }
            }
        }
    }
    Ok(())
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
    validate_bvh4_with(b, mesh, false)
}

/// Check a wide BVH collapsed from a tree with spatial splits: as
/// [`validate_bvh4`], but a triangle may be in several leaves, whose boxes
/// together must cover it (as [`validate_bvh2_split`]).
pub fn validate_bvh4_split<T: TriangleTest, const N: usize>(
    b: &Bvh<T, N>,
    mesh: &TriangleMesh,
) -> Result<(), String> {
    validate_bvh4_with(b, mesh, true)
}

fn validate_bvh4_with<T: TriangleTest, const N: usize>(
    b: &Bvh<T, N>,
    mesh: &TriangleMesh,
    split: bool,
) -> Result<(), String> {
    let mut seen = vec![0u32; mesh.len()];
    let mut parts = Vec::new();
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
                    if split {
                        parts.push((id as u32, bounds));
                    } else if !bounds.contains(&mb) {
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
    if split {
        check_coverage(mesh, &seen, parts)
    } else {
        check_once(&seen)
    }
}
