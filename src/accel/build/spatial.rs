//! Spatial splits: the SBVH (Stich, Friedrich and Dietrich 2009, "Spatial
//! splits in bounding volume hierarchies"), as Embree's high-quality
//! builder makes them (`heuristic_spatial.h`: binned spatial splits, a
//! replication budget of 20 % of the primitives, `splitPrimitive`).
//!
//! A node's references may be split by a plane: a reference that straddles
//! it goes to both children, each with the box of its part of the triangle
//! (`clip::split_bounds`: the corners on that side and the edges' crossings of
//! the plane, cut to the reference's box), so the children's boxes overlap
//! less than any object split's can where large or long triangles overlap.
//! Per node:
//! 1. the best object split by the binned SAH over the centroids (the same
//!    bins per node as the default builder: `min(bins, 4 + 0.05 n)`);
//! 2. where there is budget left and the two boxes of that split overlap by
//!    more than [`OVERLAP_MIN`] of the root's surface (the paper's alpha), the
//!    best spatial split: [`SPATIAL_BINS`] equal slabs of the node's box per
//!    axis, every reference clipped into the slabs it crosses, entry and exit
//!    counts per slab, the SAH swept over the slab boundaries;
//! 3. the cheaper of the two (or a leaf, by the same rule as the default
//!    builder); a spatial split then decides per straddling reference
//!    whether putting it whole on one side costs less than splitting it
//!    ("reference unsplitting", the paper's section 4.4), and splits only
//!    while the budget lasts.
//!
//! The budget: `spatial` times the triangle count of extra references for
//! the whole tree; a node hands what its split left over to its children in
//! proportion to their reference counts, so the tree does not depend on the
//! order the threads run in (identical on any thread count). A leaf never
//! holds two references of one triangle (each split sends the two parts to
//! different children), so a triangle may be tested in several leaves, never
//! twice in one; the closest hit is the same from either (the same triangle
//! and ray), so answers do not change with the tree, only the work.
//!
//! Triangles with a non-finite corner are never split: a node that holds one
//! makes object splits only.
//!
//! Measured (bvh8, fast, 2 threads, load about 1.7, 7 interleaved passes;
//! the README has the comparison with Embree's high build):
//! - Where it pays: Sponza (large wall and floor triangles) SAH 48.30 ->
//!   42.34, +10-22 % Mrays/s on every set; scanned meshes (bunny, dragon)
//!   -0.1 to -0.7 % SAH, trace within the noise. The living room: SAH 26.62
//!   -> 26.20 but primary packets 2-9 % slower over several runs (a budget
//!   of 0.00001, which takes no split, builds the default tree and traces
//!   at its speed, so the loss is the replicas' extra leaf tests, which the
//!   SAH does not see); a budget of 0.05 there gave a *higher* SAH (26.84):
//!   the greedy top-down choice spends a small budget high in the tree.
//! - Dead end: spatial splits only in nodes of at least 16 or 64
//!   references (to keep replicas out of the bottom levels): SAH 26.22 /
//!   26.26 on the living room, 42.35 / 42.52 on Sponza, and the trace ratios
//!   against the default tree unchanged within the noise (living room
//!   primary 0.98 / 0.90 / 0.96 for no limit / 16 / 64, Sponza 1.10 / 1.00 /
//!   1.10). Not kept.

use super::{BIN_SCALE, BuildOptions, MEDIAN_DEPTH, PARALLEL_MIN};
use crate::accel::bvh2::{Bvh2, Bvh2Node};
use crate::accel::clip::{chop_bounds, split_bounds};
use crate::geometry::TriangleMesh;
use crate::math::Aabb;
use rayon::prelude::*;

/// Spatial bins (slabs) per axis: at most Embree's 16, and as the object
/// bins `4 + 0.05 n` in a node of `n` references. Measured against 16 in
/// every node (bvh8, fast, spatial 0.2, 2 threads, 3 builds): bunny 79 ->
/// 76 ms at the same SAH 21.46, Sponza 78 -> 69 ms with SAH 42.96 ->
/// 42.34, living room 144 -> 118 ms with 26.33 -> 26.20; 8 + 0.05 n lay
/// between.
pub const SPATIAL_BINS: usize = 16;

/// A spatial split is searched for only where the best object split's two
/// boxes overlap by more than this share of the root's surface (Stich et
/// al.'s alpha; 1e-5 in the paper, Embree 5e-6) ...
pub const OVERLAP_MIN: f32 = 1e-5;

/// ... and by more than this share of the node's own surface (Embree's
/// `SPATIAL_ASPLIT_OVERLAP_THRESHOLD`).
pub const NODE_OVERLAP_MIN: f32 = 0.1;

/// A spatial split is taken only where it costs less than this share of the
/// best object split's cost (Embree's `SPATIAL_ASPLIT_SAH_THRESHOLD`).
pub const SPATIAL_GAIN: f32 = 0.99;

/// A reference to (the part in `b` of) triangle `id`.
#[derive(Clone, Copy, Debug)]
struct Ref {
    b: Aabb,
    id: u32,
}

/// A split and what its sweep saw: its SAH cost relative to the node's
/// surface, and both sides' boxes and reference counts.
#[derive(Clone, Copy, Debug)]
struct Cut {
    cost: f32,
    axis: usize,
    /// A spatial cut's plane; an object cut's bin (its references' sides
    /// decided as they were binned: [`Cut::left`]).
    pos: f32,
    /// An object cut's bin mapping on `axis`: origin and scale.
    map: (f32, f32),
    lb: Aabb,
    rb: Aabb,
    nl: u32,
    nr: u32,
}

impl Cut {
    /// An object cut's side for a reference with centroid `c`: left where
    /// `(c[axis] - origin) * scale < bin`, the binning's arithmetic (as the
    /// default builder's [`super::Split::Bin`]).
    fn left(&self, c: glam::Vec3) -> bool {
        (c[self.axis] - self.map.0) * self.map.1 < self.pos
    }
}

struct Ctx<'a> {
    mesh: &'a TriangleMesh,
    opts: &'a BuildOptions,
    bins: usize,
    root_area: f32,
}

/// A subtree built on its own: its root at `nodes[0]`, its leaves' lists in
/// `ids` from 0.
struct Sub {
    nodes: Vec<Bvh2Node>,
    ids: Vec<u32>,
}

/// Build the spatial-split tree over `mesh` with `opts` (its `spatial`
/// budget, bins, costs and leaf sizes).
pub(crate) fn build(mesh: &TriangleMesh, opts: &BuildOptions) -> Bvh2 {
    let refs: Vec<Ref> = (0..mesh.len())
        .into_par_iter()
        .map(|i| Ref {
            b: mesh.triangle_bounds(i),
            id: i as u32,
        })
        .collect();
    if refs.is_empty() {
        return Bvh2 {
            nodes: vec![Bvh2Node::leaf(Aabb::EMPTY, 0, 0)],
            prim_ids: Vec::new(),
        };
    }
    let bins = match opts.algorithm {
        super::Algorithm::Binned(b) => b,
        _ => 32,
    };
    let root = refs.iter().fold(Aabb::EMPTY, |a, r| a.union(r.b));
    let ctx = Ctx {
        mesh,
        opts,
        bins,
        root_area: root.half_area().max(f32::MIN_POSITIVE),
    };
    let budget = (opts.spatial as f64 * refs.len() as f64) as usize;
    let sub = ctx.subtree(refs, budget, 0);
    Bvh2 {
        nodes: sub.nodes,
        prim_ids: sub.ids,
    }
}

impl Ctx<'_> {
    fn subtree(&self, refs: Vec<Ref>, budget: usize, depth: usize) -> Sub {
        let mut s = Sub {
            nodes: Vec::with_capacity(2 * refs.len() / self.opts.max_leaf.max(1) + 1),
            ids: Vec::with_capacity(refs.len() + budget),
        };
        s.nodes.push(Bvh2Node::leaf(Aabb::EMPTY, 0, 0));
        self.node(refs, budget, depth, 0, &mut s);
        s
    }

    /// The cost-model size of `n` references.
    fn blocks(&self, n: u32) -> f32 {
        self.opts.blocks(n as usize)
    }

    fn cost(&self, area: f32, lb: &Aabb, nl: u32, rb: &Aabb, nr: u32) -> f32 {
        let o = self.opts;
        o.traversal_cost
            + o.intersect_cost
                * (lb.half_area() * self.blocks(nl) + rb.half_area() * self.blocks(nr))
                / area.max(f32::MIN_POSITIVE)
    }

    fn node(&self, mut refs: Vec<Ref>, budget: usize, depth: usize, at: usize, s: &mut Sub) {
        let n = refs.len();
        let (mut bounds, mut cb) = (Aabb::EMPTY, Aabb::EMPTY);
        let mut finite = true;
        for r in &refs {
            bounds = bounds.union(r.b);
            cb = cb.grow(r.b.center());
            finite &= r.b.min.is_finite() && r.b.max.is_finite();
        }
        let max_leaf = self.opts.max_leaf;
        let leaf = |refs: &[Ref], s: &mut Sub| {
            s.nodes[at] = Bvh2Node::leaf(bounds, s.ids.len() as u32, refs.len() as u32);
            s.ids.extend(refs.iter().map(|r| r.id));
        };
        if n <= 1 || (depth >= MEDIAN_DEPTH && n <= max_leaf) {
            return leaf(&refs, s);
        }
        let (left, right, used) = 'split: {
            if depth >= MEDIAN_DEPTH {
                break 'split median(std::mem::take(&mut refs), &cb);
            }
            let object = self.object(&refs, &bounds, &cb);
            let try_spatial = budget > 0
                && finite
                && object.is_none_or(|o| {
                    let lo = o.lb.min.max(o.rb.min);
                    let hi = o.lb.max.min(o.rb.max);
                    let overlap = if lo.cmpgt(hi).any() {
                        0.0
                    } else {
                        Aabb::new(lo, hi).half_area()
                    };
                    overlap > OVERLAP_MIN * self.root_area
                        && overlap > NODE_OVERLAP_MIN * bounds.half_area()
                });
            let spatial = if try_spatial {
                self.spatial(&refs, &bounds)
            } else {
                None
            };
            // Without an object split (every centroid the same) the
            // children of the index-median split both have about the node's
            // box: the cost a spatial split must beat.
            let object_cost = object.map_or_else(
                || {
                    let h = (n / 2) as u32;
                    self.opts.traversal_cost
                        + self.opts.intersect_cost * (self.blocks(h) + self.blocks(n as u32 - h))
                },
                |o| o.cost,
            );
            // Embree's rules: a clear gain, and splits within the budget
            // (as the sweep counted them, before unsplitting).
            let spatial = spatial.filter(|sp| {
                sp.cost < SPATIAL_GAIN * object_cost && (sp.nl + sp.nr) as usize - n <= budget
            });
            let best = spatial.or(object).map(|c| c.cost);
            let leaf_cost = self.opts.intersect_cost * self.blocks(n as u32);
            if n <= max_leaf && best.is_none_or(|c| c >= leaf_cost) {
                return leaf(&refs, s);
            }
            if let Some(sp) = spatial {
                match self.partition_spatial(&refs, &sp, budget) {
                    Some(split) => break 'split split,
                    None if object.is_none() => {
                        break 'split median(std::mem::take(&mut refs), &cb);
                    }
                    None => {}
                }
            }
            match object {
                Some(o) => {
                    let (l, r): (Vec<Ref>, Vec<Ref>) =
                        refs.iter().partition(|r| o.left(r.b.center()));
                    if l.is_empty() || r.is_empty() {
                        median(std::mem::take(&mut refs), &cb)
                    } else {
                        (l, r, 0)
                    }
                }
                None => median(std::mem::take(&mut refs), &cb),
            }
        };
        drop(refs);
        let rest = budget - used;
        let (nl, nr) = (left.len(), right.len());
        let bl = ((rest as u128 * nl as u128) / (nl + nr) as u128) as usize;
        let br = rest - bl;
        let first = s.nodes.len();
        s.nodes.push(Bvh2Node::leaf(Aabb::EMPTY, 0, 0));
        s.nodes.push(Bvh2Node::leaf(Aabb::EMPTY, 0, 0));
        s.nodes[at] = Bvh2Node::inner(bounds, first as u32);
        if n >= PARALLEL_MIN {
            let (a, b) = rayon::join(
                || self.subtree(left, bl, depth + 1),
                || self.subtree(right, br, depth + 1),
            );
            graft(s, first, a);
            graft(s, first + 1, b);
        } else {
            self.node(left, bl, depth + 1, first, s);
            self.node(right, br, depth + 1, first + 1, s);
        }
    }

    /// The best binned object split (centroid below `pos` goes left).
    fn object(&self, refs: &[Ref], bounds: &Aabb, cb: &Aabb) -> Option<Cut> {
        let n = refs.len();
        let nb = if self.opts.adaptive_bins {
            self.bins.min((4.0 + 0.05 * n as f32) as usize)
        } else {
            self.bins
        }
        .max(2);
        let mut scale = [0f32; 3];
        let live: [bool; 3] = std::array::from_fn(|a| {
            let ext = cb.max[a] - cb.min[a];
            if ext.is_nan() || ext <= 0.0 || !ext.is_finite() {
                return false;
            }
            scale[a] = nb as f32 * BIN_SCALE / ext;
            true
        });
        if !live.iter().any(|&l| l) {
            return None;
        }
        let mut boxes = vec![Aabb::EMPTY; 3 * nb];
        let mut count = vec![0u32; 3 * nb];
        for r in refs {
            let c = r.b.center();
            for a in (0..3).filter(|&a| live[a]) {
                let k = (((c[a] - cb.min[a]) * scale[a]) as usize).min(nb - 1);
                boxes[a * nb + k] = boxes[a * nb + k].union(r.b);
                count[a * nb + k] += 1;
            }
        }
        let area = bounds.half_area();
        let mut best: Option<Cut> = None;
        let mut right = vec![(Aabb::EMPTY, 0u32); nb];
        for a in (0..3).filter(|&a| live[a]) {
            let (bx, ct) = (&boxes[a * nb..(a + 1) * nb], &count[a * nb..(a + 1) * nb]);
            let map = (cb.min[a], scale[a]);
            self.sweep(
                area,
                a,
                bx,
                ct,
                ct,
                map,
                |i| i as f32,
                &mut right,
                &mut best,
            );
        }
        best
    }

    /// The SAH sweep over one axis's bins: a reference enters the bin
    /// `enter` counts it in and leaves the one `exit` counts it in (the same
    /// bin for object bins); candidate `i` cuts between bins `i - 1` and
    /// `i`, at `pos(i)`. A candidate after a bin with nothing in it cuts the
    /// same sets as the one before it (which wins the tie) and is skipped.
    /// `right` is scratch of at least `boxes.len()` entries.
    #[allow(clippy::too_many_arguments)]
    fn sweep(
        &self,
        area: f32,
        axis: usize,
        boxes: &[Aabb],
        enter: &[u32],
        exit: &[u32],
        map: (f32, f32),
        pos: impl Fn(usize) -> f32,
        right: &mut [(Aabb, u32)],
        best: &mut Option<Cut>,
    ) {
        let nb = boxes.len();
        let mut acc = (Aabb::EMPTY, 0u32);
        for i in (1..nb).rev() {
            acc = (acc.0.union(boxes[i]), acc.1 + exit[i]);
            right[i] = acc;
        }
        let mut l = (Aabb::EMPTY, 0u32);
        for i in 1..nb {
            if enter[i - 1] == 0 && exit[i - 1] == 0 && boxes[i - 1].is_empty() {
                continue;
            }
            l = (l.0.union(boxes[i - 1]), l.1 + enter[i - 1]);
            let (rb, nr) = right[i];
            if l.1 == 0 || nr == 0 {
                continue;
            }
            let cost = self.cost(area, &l.0, l.1, &rb, nr);
            if best.is_none_or(|b| cost < b.cost) {
                *best = Some(Cut {
                    cost,
                    axis,
                    pos: pos(i),
                    map,
                    lb: l.0,
                    rb,
                    nl: l.1,
                    nr,
                });
            }
        }
    }

    /// The best spatial split over [`SPATIAL_BINS`] slabs of `bounds` per axis.
    fn spatial(&self, refs: &[Ref], bounds: &Aabb) -> Option<Cut> {
        const NB: usize = SPATIAL_BINS;
        let nb = NB.min((4.0 + 0.05 * refs.len() as f32) as usize);
        let mut planes = [[0f32; NB + 1]; 3];
        let live: [bool; 3] = std::array::from_fn(|a| {
            let ext = bounds.max[a] - bounds.min[a];
            if ext.is_nan() || ext <= 0.0 || !ext.is_finite() {
                return false;
            }
            for (i, p) in planes[a][..=nb].iter_mut().enumerate() {
                *p = bounds.min[a] + i as f32 * (ext / nb as f32);
            }
            true
        });
        if !live.iter().any(|&l| l) {
            return None;
        }
        let mut boxes = [[Aabb::EMPTY; NB]; 3];
        let mut entry = [[0u32; NB]; 3];
        let mut exit = [[0u32; NB]; 3];
        for r in refs {
            let tri = self.mesh.triangle(r.id as usize);
            for a in (0..3).filter(|&a| live[a]) {
                let (f, l) = slabs(&planes[a][..=nb], r.b.min[a], r.b.max[a]);
                entry[a][f] += 1;
                exit[a][l] += 1;
                if f == l {
                    boxes[a][f] = boxes[a][f].union(r.b);
                } else {
                    chop_bounds(&tri, &r.b, a, &planes[a][f..=l + 1], &mut boxes[a][f..=l]);
                }
            }
        }
        let area = bounds.half_area();
        let mut best: Option<Cut> = None;
        let mut right = [(Aabb::EMPTY, 0u32); NB];
        for a in (0..3).filter(|&a| live[a]) {
            let (bx, en, ex) = (&boxes[a][..nb], &entry[a][..nb], &exit[a][..nb]);
            self.sweep(
                area,
                a,
                bx,
                en,
                ex,
                (0.0, 1.0),
                |i| planes[a][i],
                &mut right,
                &mut best,
            );
        }
        best
    }

    /// The references of a spatial split, and how many were split in two;
    /// `None` when one side is left empty.
    fn partition_spatial(
        &self,
        refs: &[Ref],
        sp: &Cut,
        budget: usize,
    ) -> Option<(Vec<Ref>, Vec<Ref>, usize)> {
        let (a, pos) = (sp.axis, sp.pos);
        let (al, ar) = (sp.lb.half_area(), sp.rb.half_area());
        let (nl, nr) = (sp.nl as f32, sp.nr as f32);
        let c_split = al * nl + ar * nr;
        let mut left = Vec::with_capacity(sp.nl as usize);
        let mut right = Vec::with_capacity(sp.nr as usize);
        let mut used = 0;
        for r in refs {
            if r.b.max[a] <= pos {
                left.push(*r);
                continue;
            }
            if r.b.min[a] >= pos {
                right.push(*r);
                continue;
            }
            // Reference unsplitting: the whole reference on one side where
            // that costs less than its two parts.
            let c_left = sp.lb.union(r.b).half_area() * nl + ar * (nr - 1.0);
            let c_right = al * (nl - 1.0) + sp.rb.union(r.b).half_area() * nr;
            let whole_left = c_left <= c_right;
            if c_left.min(c_right) < c_split || used == budget {
                if whole_left {
                    left.push(*r);
                } else {
                    right.push(*r);
                }
                continue;
            }
            let (lp, rp) = split_bounds(&self.mesh.triangle(r.id as usize), &r.b, a, pos);
            match (lp.is_empty(), rp.is_empty()) {
                (false, false) => {
                    left.push(Ref { b: lp, id: r.id });
                    right.push(Ref { b: rp, id: r.id });
                    used += 1;
                }
                (false, true) => left.push(Ref { b: lp, id: r.id }),
                (true, false) => right.push(Ref { b: rp, id: r.id }),
                (true, true) => left.push(*r),
            }
        }
        if left.is_empty() || right.is_empty() {
            return None;
        }
        Some((left, right, used))
    }
}

/// The first and last slab a reference from `lo` to `hi` on an axis lies in:
/// the slabs are `planes[i] .. planes[i + 1]`; one that starts on a plane
/// starts in the slab above it, one that ends on a plane ends in the slab
/// below it (so a split at plane `i` sends it whole to its side, as the
/// partition does).
fn slabs(planes: &[f32], lo: f32, hi: f32) -> (usize, usize) {
    let nb = planes.len() - 1;
    let (p0, ext) = (planes[0], planes[nb] - planes[0]);
    let guess = |x: f32| (((x - p0) / ext * nb as f32).max(0.0) as usize).min(nb - 1);
    // first: the number of inner planes at or below `lo`
    let mut f = guess(lo);
    while f > 0 && planes[f] > lo {
        f -= 1;
    }
    while f + 1 < nb && planes[f + 1] <= lo {
        f += 1;
    }
    // last: the number of inner planes below `hi`
    let mut l = guess(hi);
    while l > 0 && planes[l] >= hi {
        l -= 1;
    }
    while l + 1 < nb && planes[l + 1] < hi {
        l += 1;
    }
    (f, l.max(f))
}

/// Split at the middle after ordering by centroid on the centroids' largest
/// axis (ties by id).
fn median(mut refs: Vec<Ref>, cb: &Aabb) -> (Vec<Ref>, Vec<Ref>, usize) {
    let axis = cb.largest_axis();
    let mid = refs.len() / 2;
    refs.select_nth_unstable_by(mid, |a, b| {
        a.b.center()[axis]
            .total_cmp(&b.b.center()[axis])
            .then(a.id.cmp(&b.id))
    });
    let right = refs.split_off(mid);
    (refs, right, 0)
}

/// Put a subtree built on its own into `s`, its root at `at`.
fn graft(s: &mut Sub, at: usize, sub: Sub) {
    let (base, ids) = (s.nodes.len() as u32, s.ids.len() as u32);
    let fix = |mut n: Bvh2Node| {
        if n.is_leaf() {
            n.first += ids;
        } else {
            // local child c >= 1 lands at base + c - 1
            n.first = base + n.first - 1;
        }
        n
    };
    let mut it = sub.nodes.into_iter();
    s.nodes[at] = fix(it.next().expect("a subtree has a root"));
    s.nodes.extend(it.map(fix));
    s.ids.extend(sub.ids);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn slabs_put_a_reference_on_a_plane_on_its_side() {
        let planes: Vec<f32> = (0..=4).map(|i| i as f32).collect();
        assert_eq!(slabs(&planes, 0.0, 4.0), (0, 3));
        assert_eq!(slabs(&planes, 1.0, 2.0), (1, 1));
        assert_eq!(slabs(&planes, 0.5, 1.0), (0, 0));
        assert_eq!(slabs(&planes, 0.5, 1.5), (0, 1));
        assert_eq!(slabs(&planes, 2.0, 2.0), (2, 2));
        assert_eq!(slabs(&planes, 3.5, 4.0), (3, 3));
    }
}
