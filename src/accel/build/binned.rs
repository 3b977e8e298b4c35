//! Binned SAH split selection.

use super::{BuildOptions, BuildPrim, Split};
use crate::math::Aabb;

#[derive(Clone, Copy)]
struct Bin {
    bounds: Aabb,
    count: u32,
}

/// Choose the best binned SAH split of a node, or a leaf.
pub(crate) fn choose(
    prims: &[BuildPrim],
    bounds: &Aabb,
    cbounds: &Aabb,
    nbins: usize,
    opts: &BuildOptions,
) -> Split {
    let n = prims.len();
    let leaf_cost = opts.intersect_cost * opts.blocks(n);
    let area = bounds.half_area();
    let mut best: Option<(f32, usize, f32, f32, f32)> = None; // cost, axis, origin, scale, bin
    let mut bins = [Bin {
        bounds: Aabb::EMPTY,
        count: 0,
    }; 256];
    let mut right_area = [0f32; 256];
    let mut right_count = [0u32; 256];
    for axis in 0..3 {
        let lo = cbounds.min[axis];
        let ext = cbounds.max[axis] - lo;
        if ext.is_nan() || ext <= 0.0 {
            continue;
        }
        let scale = nbins as f32 * super::BIN_SCALE / ext;
        let bins = &mut bins[..nbins];
        bins.fill(Bin {
            bounds: Aabb::EMPTY,
            count: 0,
        });
        for p in prims {
            let b = (((p.centroid[axis] - lo) * scale) as usize).min(nbins - 1);
            bins[b].bounds = bins[b].bounds.union(p.bounds);
            bins[b].count += 1;
        }
        // Sweep from the right: areas and counts of bins[i..].
        let mut acc = Aabb::EMPTY;
        let mut cnt = 0;
        for i in (1..nbins).rev() {
            acc = acc.union(bins[i].bounds);
            cnt += bins[i].count;
            right_area[i] = acc.half_area();
            right_count[i] = cnt;
        }
        let mut acc = Aabb::EMPTY;
        let mut cnt = 0;
        for i in 1..nbins {
            acc = acc.union(bins[i - 1].bounds);
            cnt += bins[i - 1].count;
            if cnt == 0 || right_count[i] == 0 {
                continue;
            }
            let cost = opts.traversal_cost
                + opts.intersect_cost
                    * (acc.half_area() * opts.blocks(cnt as usize)
                        + right_area[i] * opts.blocks(right_count[i] as usize))
                    / area.max(f32::MIN_POSITIVE);
            if best.is_none_or(|b| cost < b.0) {
                best = Some((cost, axis, lo, scale, i as f32));
            }
        }
    }
    match best {
        Some((cost, ..)) if cost >= leaf_cost && n <= opts.max_leaf => Split::Leaf,
        Some((_, axis, origin, scale, bin)) => Split::Bin {
            axis,
            origin,
            scale,
            bin,
        },
        None if n <= opts.max_leaf => Split::Leaf,
        // All centroids coincide: split by index to bound the leaf size.
        None => Split::Median { axis: 0 },
    }
}
