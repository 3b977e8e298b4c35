//! The exact SAH build: a full sweep over the primitives presorted by
//! centroid on each axis. Each node holds its primitives as three index
//! lists, one sorted per axis; the chosen split cuts one list at `k` and the
//! other two are stably partitioned by a side flag, so children stay sorted
//! and no node sorts again: O(N log N) for the whole build.

use super::{BuildOptions, BuildPrim, MEDIAN_DEPTH, PARALLEL_MIN, graft};
use crate::accel::bvh2::Bvh2Node;
use crate::math::Aabb;
use rayon::prelude::*;
use std::sync::atomic::{AtomicBool, Ordering};

struct Ctx<'a> {
    prims: &'a [BuildPrim],
    /// Side of each primitive (index into `prims`) in the split being made.
    left: Vec<AtomicBool>,
    opts: &'a BuildOptions,
}

/// Build over `prims`; returns the nodes and the primitive order (indices
/// into `prims`) that the leaves' ranges refer to.
pub(crate) fn build(prims: &[BuildPrim], opts: &BuildOptions) -> (Vec<Bvh2Node>, Vec<u32>) {
    let n = prims.len();
    let sorted = |axis: usize| {
        let mut v: Vec<u32> = (0..n as u32).collect();
        v.par_sort_unstable_by(|&a, &b| {
            prims[a as usize].centroid[axis]
                .total_cmp(&prims[b as usize].centroid[axis])
                .then(a.cmp(&b))
        });
        v
    };
    let mut idx = [sorted(0), sorted(1), sorted(2)];
    let ctx = Ctx {
        prims,
        left: (0..n).map(|_| AtomicBool::new(false)).collect(),
        opts,
    };
    let [x, y, z] = &mut idx;
    let mut nodes = vec![Bvh2Node::leaf(Aabb::EMPTY, 0, 0)];
    ctx.node([x, y, z], 0, 0, 0, &mut nodes);
    let [order, _, _] = idx;
    (nodes, order)
}

impl Ctx<'_> {
    fn subtree(&self, idx: [&mut [u32]; 3], offset: usize, depth: usize) -> Vec<Bvh2Node> {
        let mut nodes = vec![Bvh2Node::leaf(Aabb::EMPTY, 0, 0)];
        self.node(idx, offset, depth, 0, &mut nodes);
        nodes
    }

    fn node(
        &self,
        mut idx: [&mut [u32]; 3],
        offset: usize,
        depth: usize,
        at: usize,
        nodes: &mut Vec<Bvh2Node>,
    ) {
        let n = idx[0].len();
        let bounds = idx[0]
            .iter()
            .fold(Aabb::EMPTY, |b, &i| b.union(self.prims[i as usize].bounds));
        let leaf_ok = n <= self.opts.max_leaf;
        // The lists are sorted by centroid: the first and last of each give
        // the centroid bounds. When all centroids coincide every split costs
        // the same and the sweep would peel one primitive a level (as deep as
        // MEDIAN_DEPTH); split by index instead, as the binned builder does.
        let c = |axis: usize, j: usize| self.prims[idx[axis][j] as usize].centroid[axis];
        let coincide = n > 1 && (0..3).all(|a| c(a, 0) == c(a, n - 1));
        let choice = if n <= 1 {
            None
        } else if depth >= MEDIAN_DEPTH || coincide {
            (!leaf_ok).then_some((0, n / 2))
        } else {
            let area = bounds.half_area().max(f32::MIN_POSITIVE);
            let mut right = vec![0f32; n];
            let mut best: Option<(f32, usize, usize)> = None;
            for (axis, list) in idx.iter().enumerate() {
                let mut acc = Aabb::EMPTY;
                for i in (1..n).rev() {
                    acc = acc.union(self.prims[list[i] as usize].bounds);
                    right[i] = acc.half_area();
                }
                let mut acc = Aabb::EMPTY;
                for k in 1..n {
                    acc = acc.union(self.prims[list[k - 1] as usize].bounds);
                    let cost = self.opts.traversal_cost
                        + self.opts.intersect_cost
                            * (acc.half_area() * self.opts.blocks(k)
                                + right[k] * self.opts.blocks(n - k))
                            / area;
                    if best.is_none_or(|b| cost < b.0) {
                        best = Some((cost, axis, k));
                    }
                }
            }
            match best {
                Some((cost, _, _))
                    if leaf_ok && cost >= self.opts.intersect_cost * self.opts.blocks(n) =>
                {
                    None
                }
                Some((_, axis, k)) => Some((axis, k)),
                None => None,
            }
        };
        let Some((axis, k)) = choice else {
            nodes[at] = Bvh2Node::leaf(bounds, offset as u32, n as u32);
            return;
        };
        // Mark sides, then stably partition the other two lists.
        for (j, &i) in idx[axis].iter().enumerate() {
            self.left[i as usize].store(j < k, Ordering::Relaxed);
        }
        let mut scratch = Vec::with_capacity(n);
        for (other, list) in idx.iter_mut().enumerate() {
            if other == axis {
                continue;
            }
            scratch.clear();
            scratch.extend(
                list.iter()
                    .copied()
                    .filter(|&i| self.left[i as usize].load(Ordering::Relaxed)),
            );
            scratch.extend(
                list.iter()
                    .copied()
                    .filter(|&i| !self.left[i as usize].load(Ordering::Relaxed)),
            );
            list.copy_from_slice(&scratch);
        }
        let left = nodes.len();
        nodes.push(Bvh2Node::leaf(Aabb::EMPTY, 0, 0));
        nodes.push(Bvh2Node::leaf(Aabb::EMPTY, 0, 0));
        nodes[at] = Bvh2Node::inner(bounds, left as u32);
        let [x, y, z] = idx;
        let (xl, xr) = x.split_at_mut(k);
        let (yl, yr) = y.split_at_mut(k);
        let (zl, zr) = z.split_at_mut(k);
        if n >= PARALLEL_MIN {
            let (ln, rn) = rayon::join(
                || self.subtree([xl, yl, zl], offset, depth + 1),
                || self.subtree([xr, yr, zr], offset + k, depth + 1),
            );
            graft(nodes, left, ln);
            graft(nodes, left + 1, rn);
        } else {
            self.node([xl, yl, zl], offset, depth + 1, left, nodes);
            self.node([xr, yr, zr], offset + k, depth + 1, left + 1, nodes);
        }
    }
}
