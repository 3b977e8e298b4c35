//! The kd-tree's invariants: a well-formed tree (every node reached once,
//! children after their parent, depth within the limit, list ranges in
//! bounds), split planes strictly inside their node's box, the copied
//! triangles equal to the mesh's, no leaf listing a triangle that misses
//! its box, and every triangle listed by every leaf whose box it overlaps.
//!
//! Overlap is the separating-axis test; a leaf's box is shrunk by a
//! tolerance of about 2^-20 of the scene's magnitude for the "must list"
//! check (a triangle that only touches a plane belongs to one side) and
//! grown by it for the "may list" check.

use super::{KdTree, MAX_KD_DEPTH};
use crate::accel::clip::finite;
use crate::accel::grid::overlap::{grown, tri_box_overlap64};
use crate::geometry::{TriangleMesh, TriangleTest};
use crate::math::Aabb;

pub(super) fn validate<T: TriangleTest>(kd: &KdTree<T>, mesh: &TriangleMesh) -> Result<(), String> {
    if kd.tris.len() != mesh.len() {
        return Err(format!(
            "{} triangles copied of {}",
            kd.tris.len(),
            mesh.len()
        ));
    }
    let mut bounds = Aabb::EMPTY;
    for (i, t) in kd.tris.iter().enumerate() {
        let m = mesh.triangle(i);
        if t.iter()
            .zip(&m)
            .any(|(a, b)| a.to_array().map(f32::to_bits) != b.to_array().map(f32::to_bits))
        {
            return Err(format!("triangle {i} is not the mesh's"));
        }
        if finite(t) {
            bounds = bounds.union(Aabb::from_points(t));
        }
    }
    if bounds != kd.bounds {
        return Err(format!(
            "root box {:?}, the triangles' {bounds:?}",
            kd.bounds
        ));
    }
    if kd.max_depth > MAX_KD_DEPTH {
        return Err(format!(
            "depth limit {} exceeds {MAX_KD_DEPTH}",
            kd.max_depth
        ));
    }
    if kd.nodes.is_empty() {
        return Err("no root node".into());
    }
    let scale = bounds.min.abs().max(bounds.max.abs()).max_element();
    let tol = if scale.is_finite() {
        scale as f64 * (2f64).powi(-20)
    } else {
        0.0
    } + 1e-30;

    // -- the tree's shape, planes, lists; no spurious references
    let mut seen = vec![false; kd.nodes.len()];
    let mut listed = vec![0u32; kd.tris.len()];
    let mut stack = vec![(0usize, kd.bounds, 0usize)];
    while let Some((i, b, depth)) = stack.pop() {
        if seen[i] {
            return Err(format!("node {i} is reached twice"));
        }
        seen[i] = true;
        if depth > kd.max_depth {
            return Err(format!(
                "node {i} at depth {depth} exceeds {}",
                kd.max_depth
            ));
        }
        let n = kd.nodes[i];
        if n.is_leaf() {
            let range = n.first()..n.first() + n.count();
            let ids = kd
                .refs
                .get(range)
                .ok_or(format!("leaf {i}: list out of range"))?;
            for (j, &id) in ids.iter().enumerate() {
                if j > 0 && ids[j - 1] >= id {
                    return Err(format!("leaf {i}: list not strictly ascending"));
                }
                let t = kd
                    .tris
                    .get(id as usize)
                    .ok_or(format!("leaf {i} lists triangle {id}"))?;
                if !finite(t) {
                    return Err(format!("leaf {i} lists the non-finite triangle {id}"));
                }
                let (lo, hi) = grown(&b, tol);
                if !tri_box_overlap64(t, lo, hi) {
                    return Err(format!(
                        "leaf {i} lists triangle {id}, which misses its box {b:?}"
                    ));
                }
                listed[id as usize] += 1;
            }
            continue;
        }
        let (a, s) = (n.axis(), n.split());
        if !(b.min[a] < s && s < b.max[a]) {
            return Err(format!("node {i}: plane {s} on axis {a} not inside {b:?}"));
        }
        let above = n.above() as usize;
        if above <= i + 1 || above >= kd.nodes.len() {
            return Err(format!("node {i}: far child {above} out of order"));
        }
        let (mut lb, mut rb) = (b, b);
        lb.max[a] = s;
        rb.min[a] = s;
        stack.push((above, rb, depth + 1));
        stack.push((i + 1, lb, depth + 1));
    }
    if let Some(i) = seen.iter().position(|&s| !s) {
        return Err(format!("node {i} is not reachable"));
    }

    // -- every triangle listed in every leaf it overlaps
    let mut stack = Vec::new();
    for (id, t) in kd.tris.iter().enumerate() {
        if !finite(t) {
            continue;
        }
        if listed[id] == 0 {
            return Err(format!("triangle {id} is in no leaf"));
        }
        stack.clear();
        stack.push((0usize, kd.bounds));
        while let Some((i, b)) = stack.pop() {
            let (lo, hi) = grown(&b, -tol);
            if !tri_box_overlap64(t, lo, hi) {
                continue;
            }
            let n = kd.nodes[i];
            if n.is_leaf() {
                let ids = &kd.refs[n.first()..n.first() + n.count()];
                if ids.binary_search(&(id as u32)).is_err() {
                    return Err(format!(
                        "triangle {id} overlaps leaf {i} {b:?} but is not listed there"
                    ));
                }
                continue;
            }
            let (a, s) = (n.axis(), n.split());
            let (mut lb, mut rb) = (b, b);
            lb.max[a] = s;
            rb.min[a] = s;
            stack.push((n.above() as usize, rb));
            stack.push((i + 1, lb));
        }
    }
    Ok(())
}
