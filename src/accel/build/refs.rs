//! The fast binned SAH builder (Embree's way of building the same tree as
//! [`super::binned`]): 32-byte primitive references ([`PrimRef`]), per node
//! one binning pass for all three axes and one partition pass that also
//! computes both children's boxes and centroid boxes, both in parallel over
//! blocks of [`BLOCK`] references in big nodes, and the parallel subtrees
//! written once into the final node array.
//!
//! With fixed bins (`BuildOptions::adaptive_bins` off) the splits are the
//! first builder's to the bit: the same bin of each centroid, the same
//! costs compared in the same order, the same partition predicate (centroid
//! below the bin boundary), the same index-median fallbacks. So every step
//! ([`Steps`]) builds the same tree; only the order of nodes and of the
//! primitives inside a leaf may differ. With adaptive bins (the default) a
//! node of `n` references bins into `min(bins, 4 + 0.05 n)` bins per axis,
//! Embree's count: another tree, the same at every step but the first.
//! Parallel binning merges per-block bins with `min`, `max` and integer
//! sums, which are exact, and the parallel partition is stable, so the tree
//! and its layout do not depend on the thread count.
//!
//! Measured dead ends and choices are in the module docs of
//! [`super`] (the README's build section has the figures).

use super::{BuildOptions, BuildPrim, MEDIAN_DEPTH, PARALLEL_BIN_MIN, Split, Steps, graft};
use crate::accel::bvh2::{Bvh2, Bvh2Node};
use crate::geometry::TriangleMesh;
use crate::math::Aabb;
use glam::Vec4;
use rayon::prelude::*;
use std::mem::MaybeUninit;
use wide::{f32x4, i32x4};

/// References per block of the parallel binning and partition.
const BLOCK: usize = 1024;

/// Subtrees with at least this many primitives are built on two rayon
/// tasks in the grafting steps (the first builder's threshold).
const SPAWN_MIN: usize = super::PARALLEL_MIN;

/// The same from [`Steps::InPlace`] on, where a task costs no copies: more
/// and smaller tasks balance two threads better (below
/// [`PARALLEL_BIN_MIN`], so that a task bins on its own thread).
const SPAWN_MIN_IN_PLACE: usize = 2 * 1024;

/// Whether the fast builder builds for `opts`.
pub(crate) fn applies(opts: &BuildOptions) -> bool {
    matches!(opts.algorithm, super::Algorithm::Binned(_)) && opts.steps > Steps::Legacy
}

/// A primitive reference, 32 bytes: the box's corners as two SIMD
/// vectors, the primitive's id in the bits of the low corner's fourth lane
/// (the high corner's is 0).
///
/// The id is stored with bit 30 flipped ([`ID_FLIP`]), so that for every id
/// below 2^30 the lane holds a normal float: the fourth lanes go through
/// the same `min`, `max`, subtractions and products as the others (and the
/// compiler keeps them in registers past `truncate`), and a subnormal
/// there (the plain bits of an id below 2^23) costs a microcode assist per
/// operation. Measured: the plain bits made the build 4x slower than the
/// first builder on the dragon.
#[derive(Clone, Copy, Debug)]
#[repr(C, align(32))]
pub(crate) struct PrimRef {
    lo: Vec4,
    hi: Vec4,
}

const _: () = assert!(std::mem::size_of::<PrimRef>() == 32);

/// Flipped in an id's bits to make its lane a normal float (see [`PrimRef`]).
const ID_FLIP: u32 = 1 << 30;

impl PrimRef {
    #[inline]
    fn new(b: Aabb, id: u32) -> Self {
        PrimRef {
            lo: b.min.extend(f32::from_bits(id ^ ID_FLIP)),
            hi: b.max.extend(0.0),
        }
    }
    #[inline]
    fn id(&self) -> u32 {
        self.lo.w.to_bits() ^ ID_FLIP
    }
    /// The centre of the box, as [`Aabb::center`] computes it (x, y, z;
    /// the fourth lane is meaningless).
    #[inline]
    fn centroid(&self) -> Vec4 {
        (self.lo + self.hi) * 0.5
    }
}

/// The references of a mesh's triangles, in triangle order.
pub(crate) fn refs_of_mesh(mesh: &TriangleMesh) -> Vec<PrimRef> {
    (0..mesh.len())
        .into_par_iter()
        .with_min_len(BLOCK)
        .map(|i| PrimRef::new(mesh.triangle_bounds(i), i as u32))
        .collect()
}

/// The references of the builder's primitives (their boxes; the centroids
/// are recomputed as the boxes' centres, which [`BuildPrim`]'s are).
pub(crate) fn refs_of_prims(prims: &[BuildPrim]) -> Vec<PrimRef> {
    prims
        .par_iter()
        .with_min_len(BLOCK)
        .map(|p| PrimRef::new(p.bounds, p.id))
        .collect()
}

/// [`Aabb::half_area`] of the box `lo..hi` (x, y, z lanes), the same
/// operations in the same order.
#[inline]
fn half_area(lo: Vec4, hi: Vec4) -> f32 {
    Aabb::new(lo.truncate(), hi.truncate()).half_area()
}

/// A box and a centroid box as SIMD vectors, grown one reference at a time.
#[derive(Clone, Copy)]
struct Acc {
    lo: Vec4,
    hi: Vec4,
    clo: Vec4,
    chi: Vec4,
}

impl Acc {
    const EMPTY: Acc = Acc {
        lo: Vec4::INFINITY,
        hi: Vec4::NEG_INFINITY,
        clo: Vec4::INFINITY,
        chi: Vec4::NEG_INFINITY,
    };
    #[inline]
    fn add(&mut self, p: &PrimRef, c: Vec4) {
        self.lo = self.lo.min(p.lo);
        self.hi = self.hi.max(p.hi);
        self.clo = self.clo.min(c);
        self.chi = self.chi.max(c);
    }
    #[inline]
    fn merge(self, o: Acc) -> Acc {
        Acc {
            lo: self.lo.min(o.lo),
            hi: self.hi.max(o.hi),
            clo: self.clo.min(o.clo),
            chi: self.chi.max(o.chi),
        }
    }
    fn boxes(&self) -> Boxes {
        Boxes {
            bounds: Aabb::new(self.lo.truncate(), self.hi.truncate()),
            cbounds: Aabb::new(self.clo.truncate(), self.chi.truncate()),
        }
    }
}

/// A node's box and centroid box, computed by its parent's partition.
#[derive(Clone, Copy, Debug)]
struct Boxes {
    bounds: Aabb,
    cbounds: Aabb,
}

fn boxes_of(prims: &[PrimRef], par: bool) -> Boxes {
    let fold = |mut a: Acc, p: &PrimRef| {
        a.add(p, p.centroid());
        a
    };
    if par && prims.len() >= PARALLEL_BIN_MIN {
        prims
            .par_chunks(BLOCK)
            .map(|c| c.iter().fold(Acc::EMPTY, fold))
            .reduce(|| Acc::EMPTY, Acc::merge)
            .boxes()
    } else {
        prims.iter().fold(Acc::EMPTY, fold).boxes()
    }
}

/// The bins of all three axes: bin `b` of axis `a` at `a * n + b`. Two
/// sets, for every other reference, so that two references in a row that
/// fall into the same bin do not wait on each other's store; merged after
/// binning.
struct Bins {
    n: usize,
    bounds: Vec<[Vec4; 2]>,
    count: Vec<u32>,
}

const EMPTY_BIN: [Vec4; 2] = [Vec4::INFINITY, Vec4::NEG_INFINITY];

impl Bins {
    fn new(n: usize) -> Self {
        Bins {
            n,
            bounds: vec![EMPTY_BIN; 6 * n],
            count: vec![0; 6 * n],
        }
    }
    /// Empty the first set after binning `prims` with `origin` and
    /// `scale` (the second is left empty by [`Bins::bin`]): the bins they
    /// fell into when they are few, else all of them. Scratch bins are
    /// kept empty between nodes this way, without a clear of every bin per
    /// node.
    fn reset(&mut self, prims: &[PrimRef], origin: Vec4, scale: Vec4, nb: usize) {
        let n = self.n;
        if prims.len() < nb {
            let last = Vec4::splat((nb - 1) as f32);
            let base = i32x4::from([0, n as i32, 2 * n as i32, 0]);
            for p in prims {
                for k in Self::index(p, origin, scale, last, base) {
                    self.bounds[k] = EMPTY_BIN;
                    self.count[k] = 0;
                }
            }
        } else {
            self.bounds[..3 * n].fill(EMPTY_BIN);
            self.count[..3 * n].fill(0);
        }
    }
    /// The bins of one reference on the three axes (of `n` each): the
    /// first builder's `((c - lo) * scale) as usize` clamped to the last
    /// bin.
    ///
    /// Clamped to `0..=last` first, in floats (`max` puts 0 for NaN, as
    /// `as usize` does), then truncated in one SIMD conversion; `base` adds
    /// each axis' first bin.
    #[inline]
    fn index(p: &PrimRef, origin: Vec4, scale: Vec4, last: Vec4, base: i32x4) -> [usize; 3] {
        let f = ((p.centroid() - origin) * scale).max(Vec4::ZERO).min(last);
        let k = (f32x4::from(f.to_array()).trunc_int() + base).to_array();
        [k[0] as usize, k[1] as usize, k[2] as usize]
    }
    #[inline]
    fn add(bounds: &mut [[Vec4; 2]], count: &mut [u32], k: [usize; 3], p: &PrimRef) {
        for k in k {
            let b = &mut bounds[k];
            b[0] = b[0].min(p.lo);
            b[1] = b[1].max(p.hi);
            count[k] += 1;
        }
    }
    /// Bin `prims` into the first `nb` bins of each axis (adding to what
    /// the bins hold).
    #[inline]
    fn bin(&mut self, prims: &[PrimRef], origin: Vec4, scale: Vec4, nb: usize) {
        let n = self.n;
        let m = 3 * n;
        let last = Vec4::splat((nb - 1) as f32);
        let base = i32x4::from([0, n as i32, 2 * n as i32, 0]);
        let (b0, b1) = self.bounds.split_at_mut(m);
        let (c0, c1) = self.count.split_at_mut(m);
        if prims.len() < 6 * nb {
            // Too few for the second set to pay for its merge.
            for p in prims {
                Self::add(b0, c0, Self::index(p, origin, scale, last, base), p);
            }
            return;
        }
        let mut pairs = prims.chunks_exact(2);
        for pq in &mut pairs {
            let (p, q) = (&pq[0], &pq[1]);
            let (kp, kq) = (
                Self::index(p, origin, scale, last, base),
                Self::index(q, origin, scale, last, base),
            );
            Self::add(b0, c0, kp, p);
            Self::add(b1, c1, kq, q);
        }
        for p in pairs.remainder() {
            let k = Self::index(p, origin, scale, last, base);
            Self::add(b0, c0, k, p);
        }
        for k in (0..3).flat_map(|a| a * n..a * n + nb) {
            b0[k][0] = b0[k][0].min(b1[k][0]);
            b0[k][1] = b0[k][1].max(b1[k][1]);
            c0[k] += c1[k];
            b1[k] = EMPTY_BIN;
            c1[k] = 0;
        }
    }
    fn merge(mut self, o: Bins) -> Bins {
        for k in 0..3 * self.n {
            self.bounds[k][0] = self.bounds[k][0].min(o.bounds[k][0]);
            self.bounds[k][1] = self.bounds[k][1].max(o.bounds[k][1]);
            self.count[k] += o.count[k];
        }
        self
    }
}

/// The build state shared by all tasks.
struct Ctx<'o> {
    opts: &'o BuildOptions,
    nbins: usize,
    /// Bin and partition big nodes in parallel.
    par: bool,
}

/// What [`Ctx::sweep_small`] chose: a leaf, or a cut after `mid`
/// references in their new order.
enum Small {
    Leaf,
    Split(usize),
}

/// What a node becomes.
enum Made {
    Leaf,
    /// Split at `mid`, with the children's boxes.
    Split(usize, Boxes, Boxes),
}

impl Ctx<'_> {
    /// Choose the split of the node over `prims` (box and centroid box `b`)
    /// as the first builder does ([`super::binned::choose`]), and
    /// partition. `tmp` is the parallel partition's scratch (as long as
    /// `prims`, or empty when the node is too small to need it).
    fn split(
        &self,
        prims: &mut [PrimRef],
        tmp: &mut [PrimRef],
        b: &Boxes,
        depth: usize,
        bins: &mut Bins,
    ) -> Made {
        let n = prims.len();
        let opts = self.opts;
        let split = if n <= 1 {
            Split::Leaf
        } else if depth >= MEDIAN_DEPTH {
            if n <= opts.max_leaf {
                Split::Leaf
            } else {
                Split::Median {
                    axis: b.cbounds.largest_axis(),
                }
            }
        } else if opts.adaptive_bins && n <= opts.small_sweep.min(super::SMALL_SWEEP_MAX) {
            match self.sweep_small(prims, b) {
                Some(Small::Leaf) => return Made::Leaf,
                Some(Small::Split(mid)) => {
                    let (lp, rp) = prims.split_at(mid);
                    return Made::Split(mid, boxes_of(lp, false), boxes_of(rp, false));
                }
                None => self.choose(prims, b, bins),
            }
        } else {
            self.choose(prims, b, bins)
        };
        let mid = match split {
            Split::Leaf => return Made::Leaf,
            Split::Plane { .. } | Split::Bin { .. } => {
                let cut = match split {
                    Split::Bin {
                        axis,
                        origin,
                        scale,
                        bin,
                    } => Cut::new(axis, origin, scale, bin),
                    Split::Plane { axis, pos } => Cut::new(axis, 0.0, 1.0, pos),
                    _ => unreachable!(),
                };
                let par = self.par && n >= PARALLEL_BIN_MIN && tmp.len() == n;
                let (mid, l, r) = if par {
                    partition_par(prims, tmp, cut)
                } else {
                    partition_seq(prims, cut)
                };
                if mid != 0 && mid != n {
                    return Made::Split(mid, l, r);
                }
                median_split(prims, b.cbounds.largest_axis())
            }
            Split::Median { axis } => median_split(prims, axis),
        };
        let (lp, rp) = prims.split_at(mid);
        Made::Split(mid, boxes_of(lp, self.par), boxes_of(rp, self.par))
    }

    /// The exact SAH split of a small node ([`BuildOptions::small_sweep`]):
    /// per axis with extent, the references ordered by centroid (ties by
    /// id) and every cut between them costed with block-granular leaf
    /// counts, as the binned choice costs its candidates; the cheapest cut
    /// (first axis, then first cut on a tie), or a leaf where that is
    /// cheaper and allowed. The references are left in the chosen axis's
    /// order. `None` where no axis has extent (the binned choice decides).
    fn sweep_small(&self, prims: &mut [PrimRef], b: &Boxes) -> Option<Small> {
        const M: usize = super::SMALL_SWEEP_MAX;
        let opts = self.opts;
        let n = prims.len();
        debug_assert!((2..=M).contains(&n));
        let denom = b.bounds.half_area().max(f32::MIN_POSITIVE);
        let blocks = |c: usize| opts.blocks(c);
        let mut order = [[0u8; M]; 3];
        let mut best: Option<(f32, usize, usize)> = None;
        let cent: [Vec4; M] =
            std::array::from_fn(|i| prims.get(i).map_or(Vec4::ZERO, |p| p.centroid()));
        for axis in 0..3 {
            let ext = b.cbounds.max[axis] - b.cbounds.min[axis];
            if ext.is_nan() || ext <= 0.0 {
                continue;
            }
            // Sort keys: the centroid's bits made monotone (the order of
            // `total_cmp`), then the id; the slot rides along.
            let mut keys = [(0u64, 0u8); M];
            for (i, k) in keys[..n].iter_mut().enumerate() {
                let m = crate::math::ordered_bits(cent[i][axis]);
                *k = ((m as u64) << 32 | prims[i].id() as u64, i as u8);
            }
            keys[..n].sort_unstable_by_key(|k| k.0);
            let ord = &mut order[axis][..n];
            for (o, k) in ord.iter_mut().zip(&keys[..n]) {
                *o = k.1;
            }
            let mut right_area = [0f32; M];
            let (mut lo, mut hi) = (Vec4::INFINITY, Vec4::NEG_INFINITY);
            for k in (1..n).rev() {
                let p = &prims[ord[k] as usize];
                lo = lo.min(p.lo);
                hi = hi.max(p.hi);
                right_area[k] = half_area(lo, hi);
            }
            let (mut lo, mut hi) = (Vec4::INFINITY, Vec4::NEG_INFINITY);
            for k in 1..n {
                let p = &prims[ord[k - 1] as usize];
                lo = lo.min(p.lo);
                hi = hi.max(p.hi);
                let cost = opts.traversal_cost
                    + opts.intersect_cost
                        * (half_area(lo, hi) * blocks(k) + right_area[k] * blocks(n - k))
                        / denom;
                if best.is_none_or(|b| cost < b.0) {
                    best = Some((cost, axis, k));
                }
            }
        }
        let (cost, axis, k) = best?;
        if cost >= opts.intersect_cost * blocks(n) && n <= opts.max_leaf {
            return Some(Small::Leaf);
        }
        let mut tmp = [prims[0]; M];
        tmp[..n].copy_from_slice(prims);
        for (dst, &i) in prims.iter_mut().zip(&order[axis][..n]) {
            *dst = tmp[i as usize];
        }
        Some(Small::Split(k))
    }

    /// The binned SAH choice: [`super::binned::choose`] over bins filled in
    /// one pass for all three axes.
    fn choose(&self, prims: &[PrimRef], b: &Boxes, scratch: &mut Bins) -> Split {
        let opts = self.opts;
        let n = prims.len();
        // Embree's bin count, `min(bins, 4 + 0.05 n)`, where chosen.
        let nb = if opts.adaptive_bins {
            self.nbins.min((4.0 + 0.05 * n as f32) as usize)
        } else {
            self.nbins
        };
        let cb = &b.cbounds;
        // Per axis: the bins' origin and scale, or scale 0 (every centroid
        // in bin 0) for an axis the first builder skips.
        let mut origin = [0f32; 4];
        let mut scale = [0f32; 4];
        let mut live = [false; 3];
        for a in 0..3 {
            let lo = cb.min[a];
            let ext = cb.max[a] - lo;
            if ext.is_nan() || ext <= 0.0 {
                continue;
            }
            origin[a] = lo;
            scale[a] = nb as f32 * super::BIN_SCALE / ext;
            live[a] = true;
        }
        if !live.iter().any(|&l| l) {
            return if n <= opts.max_leaf {
                Split::Leaf
            } else {
                Split::Median { axis: 0 }
            };
        }
        let (o, s) = (Vec4::from_array(origin), Vec4::from_array(scale));
        let filled;
        let bins: &Bins = if self.par && n >= PARALLEL_BIN_MIN {
            filled = prims
                .par_chunks(BLOCK)
                .fold(
                    || Bins::new(self.nbins),
                    |mut acc, c| {
                        acc.bin(c, o, s, nb);
                        acc
                    },
                )
                .reduce(|| Bins::new(self.nbins), Bins::merge);
            &filled
        } else {
            scratch.bin(prims, o, s, nb);
            scratch
        };
        let leaf_cost = opts.intersect_cost * opts.blocks(n);
        let area = b.bounds.half_area();
        // `opts.blocks` without its 64-bit division per candidate (a shift
        // for the block sizes that are powers of two): the same values.
        let bs = opts.block_size as u32;
        let shift = bs.trailing_zeros();
        let pow2 = bs.is_power_of_two();
        let blocks = |c: u32| -> f32 {
            if pow2 {
                ((c + (bs - 1)) >> shift) as f32
            } else {
                c.div_ceil(bs) as f32
            }
        };
        let mut best: Option<(f32, usize, usize)> = None;
        let mut right_area = [0f32; 256];
        let mut right_count = [0u32; 256];
        let denom = area.max(f32::MIN_POSITIVE);
        for axis in (0..3).filter(|&a| live[a]) {
            let base = axis * self.nbins;
            let (blo, bhi) = (&bins.bounds[base..base + nb], &bins.count[base..base + nb]);
            let (mut lo, mut hi) = (Vec4::INFINITY, Vec4::NEG_INFINITY);
            let mut cnt = 0;
            let mut a = 0.0;
            for i in (1..nb).rev() {
                if bhi[i] != 0 {
                    lo = lo.min(blo[i][0]);
                    hi = hi.max(blo[i][1]);
                    cnt += bhi[i];
                    a = half_area(lo, hi);
                }
                right_area[i] = a;
                right_count[i] = cnt;
            }
            let (mut lo, mut hi) = (Vec4::INFINITY, Vec4::NEG_INFINITY);
            let mut cnt = 0;
            for i in 1..nb {
                // A candidate after an empty bin cuts the same sets as the
                // one before it, which was tried first and wins a tie.
                if bhi[i - 1] == 0 {
                    continue;
                }
                lo = lo.min(blo[i - 1][0]);
                hi = hi.max(blo[i - 1][1]);
                cnt += bhi[i - 1];
                if right_count[i] == 0 {
                    continue;
                }
                let cost = opts.traversal_cost
                    + opts.intersect_cost
                        * (half_area(lo, hi) * blocks(cnt)
                            + right_area[i] * blocks(right_count[i]))
                        / denom;
                if best.is_none_or(|b| cost < b.0) {
                    best = Some((cost, axis, i));
                }
            }
        }
        if !(self.par && n >= PARALLEL_BIN_MIN) {
            scratch.reset(prims, o, s, nb);
        }
        match best {
            Some((cost, _, _)) if cost >= leaf_cost && n <= opts.max_leaf => Split::Leaf,
            Some((_, axis, i)) => Split::Bin {
                axis,
                origin: origin[axis],
                scale: scale[axis],
                bin: i as f32,
            },
            None if n <= opts.max_leaf => Split::Leaf,
            None => Split::Median { axis: 0 },
        }
    }

    /// Build the subtree over `prims` sequentially into `nodes`, its root
    /// at `at` (the first builder's recursion: children in adjacent pairs,
    /// allocated in depth-first order).
    #[allow(clippy::too_many_arguments)]
    fn seq(
        &self,
        prims: &mut [PrimRef],
        b: Boxes,
        offset: usize,
        depth: usize,
        at: usize,
        nodes: &mut Vec<Bvh2Node>,
        bins: &mut Bins,
    ) {
        match self.split(prims, &mut [], &b, depth, bins) {
            Made::Leaf => {
                nodes[at] = Bvh2Node::leaf(b.bounds, offset as u32, prims.len() as u32);
            }
            Made::Split(mid, lb, rb) => {
                let left = nodes.len();
                nodes.push(Bvh2Node::leaf(Aabb::EMPTY, 0, 0));
                nodes.push(Bvh2Node::leaf(Aabb::EMPTY, 0, 0));
                nodes[at] = Bvh2Node::inner(b.bounds, left as u32);
                let (lp, rp) = prims.split_at_mut(mid);
                self.seq(lp, lb, offset, depth + 1, left, nodes, bins);
                self.seq(rp, rb, offset + mid, depth + 1, left + 1, nodes, bins);
            }
        }
    }

    /// A subtree in a `Vec` of its own, root at 0.
    fn chunk(&self, prims: &mut [PrimRef], b: Boxes, offset: usize, depth: usize) -> Vec<Bvh2Node> {
        let mut nodes = Vec::with_capacity(2 * prims.len() / self.opts.max_leaf.max(1) + 1);
        nodes.push(Bvh2Node::leaf(Aabb::EMPTY, 0, 0));
        let mut bins = Bins::new(self.nbins);
        self.seq(prims, b, offset, depth, 0, &mut nodes, &mut bins);
        nodes
    }

    /// [`Steps::Merged`] and [`Steps::Parallel`]: the first builder's
    /// recursion, parallel subtrees in `Vec`s of their own grafted into
    /// their parents.
    #[allow(clippy::too_many_arguments)]
    fn grafted(
        &self,
        prims: &mut [PrimRef],
        tmp: &mut [PrimRef],
        b: Boxes,
        offset: usize,
        depth: usize,
        at: usize,
        nodes: &mut Vec<Bvh2Node>,
    ) {
        let n = prims.len();
        if n < SPAWN_MIN {
            let mut bins = Bins::new(self.nbins);
            return self.seq(prims, b, offset, depth, at, nodes, &mut bins);
        }
        let mut bins = Bins::new(self.nbins);
        match self.split(prims, tmp, &b, depth, &mut bins) {
            Made::Leaf => {
                nodes[at] = Bvh2Node::leaf(b.bounds, offset as u32, n as u32);
            }
            Made::Split(mid, lb, rb) => {
                let left = nodes.len();
                nodes.push(Bvh2Node::leaf(Aabb::EMPTY, 0, 0));
                nodes.push(Bvh2Node::leaf(Aabb::EMPTY, 0, 0));
                nodes[at] = Bvh2Node::inner(b.bounds, left as u32);
                let (lp, rp) = prims.split_at_mut(mid);
                let (lt, rt) = split_tmp(tmp, mid);
                let sub = |p: &mut [PrimRef], t: &mut [PrimRef], b: Boxes, o: usize| {
                    let mut v = vec![Bvh2Node::leaf(Aabb::EMPTY, 0, 0)];
                    self.grafted(p, t, b, o, depth + 1, 0, &mut v);
                    v
                };
                let (ln, rn) =
                    rayon::join(|| sub(lp, lt, lb, offset), || sub(rp, rt, rb, offset + mid));
                graft(nodes, left, ln);
                graft(nodes, left + 1, rn);
            }
        }
    }

    /// [`Steps::InPlace`]: the parallel top of the tree as [`Part`]s, the
    /// subtrees below [`SPAWN_MIN_IN_PLACE`] as chunks, each written once into the
    /// final array by [`flatten`].
    fn top(
        &self,
        prims: &mut [PrimRef],
        tmp: &mut [PrimRef],
        b: Boxes,
        offset: usize,
        depth: usize,
    ) -> Part {
        let n = prims.len();
        if n < SPAWN_MIN_IN_PLACE {
            return Part::Chunk(self.chunk(prims, b, offset, depth));
        }
        let mut bins = Bins::new(self.nbins);
        match self.split(prims, tmp, &b, depth, &mut bins) {
            Made::Leaf => Part::Chunk(vec![Bvh2Node::leaf(b.bounds, offset as u32, n as u32)]),
            Made::Split(mid, lb, rb) => {
                let (lp, rp) = prims.split_at_mut(mid);
                let (lt, rt) = split_tmp(tmp, mid);
                let (l, r) = rayon::join(
                    || self.top(lp, lt, lb, offset, depth + 1),
                    || self.top(rp, rt, rb, offset + mid, depth + 1),
                );
                Part::Inner(b.bounds, Box::new((l, r)))
            }
        }
    }
}

fn split_tmp(tmp: &mut [PrimRef], mid: usize) -> (&mut [PrimRef], &mut [PrimRef]) {
    if tmp.is_empty() {
        (&mut [], &mut [])
    } else {
        tmp.split_at_mut(mid)
    }
}

/// Which side of a cut a centroid `c` goes to: left where `(c[axis] -
/// origin) * scale < bound`, computed in all four lanes with the binning's
/// operations ([`Bins::index`]) and the axis's lane picked by a bit, not at
/// run time; a plane at `pos` is origin 0, scale 1, bound `pos`.
#[derive(Clone, Copy)]
struct Cut {
    origin: Vec4,
    scale: Vec4,
    bound: Vec4,
    bit: u32,
}

impl Cut {
    fn new(axis: usize, origin: f32, scale: f32, bound: f32) -> Self {
        Cut {
            origin: Vec4::splat(origin),
            scale: Vec4::splat(scale),
            bound: Vec4::splat(bound),
            bit: 1 << axis,
        }
    }
    #[inline(always)]
    fn left(&self, c: Vec4) -> bool {
        ((c - self.origin) * self.scale).cmplt(self.bound).bitmask() & self.bit != 0
    }
}

/// The in-place partition by a [`Cut`], growing both
/// children's boxes as it goes: branch-free (each reference swapped to the
/// next left slot, the slot advanced by the test's outcome, both boxes
/// grown through selects), since the test's outcome is a coin toss near a
/// node's split plane and the branch mispredicted (the first builder's
/// two-ended partition: about half of `split`'s time in the bunny's
/// profile). The order within each side differs from the two-ended
/// partition's; the sides, and so the tree, are the same.
fn partition_seq(prims: &mut [PrimRef], cut: Cut) -> (usize, Boxes, Boxes) {
    let (mut l, mut r) = (Acc::EMPTY, Acc::EMPTY);
    let (inf, ninf) = (Vec4::INFINITY, Vec4::NEG_INFINITY);
    let mut k = 0;
    for i in 0..prims.len() {
        let p = prims[i];
        let c = p.centroid();
        let left = cut.left(c);
        let m = glam::BVec4A::splat(left);
        l.lo = l.lo.min(Vec4::select(m, p.lo, inf));
        l.hi = l.hi.max(Vec4::select(m, p.hi, ninf));
        l.clo = l.clo.min(Vec4::select(m, c, inf));
        l.chi = l.chi.max(Vec4::select(m, c, ninf));
        r.lo = r.lo.min(Vec4::select(m, inf, p.lo));
        r.hi = r.hi.max(Vec4::select(m, ninf, p.hi));
        r.clo = r.clo.min(Vec4::select(m, inf, c));
        r.chi = r.chi.max(Vec4::select(m, ninf, c));
        prims[i] = prims[k];
        prims[k] = p;
        k += left as usize;
    }
    (k, l.boxes(), r.boxes())
}

/// A stable partition in parallel: each block of [`BLOCK`] references is
/// copied to `tmp` and its left ones counted; then every block writes its
/// left and right references to their places, growing the children's
/// boxes. The order depends on the blocks only, not on the threads.
fn partition_par(prims: &mut [PrimRef], tmp: &mut [PrimRef], cut: Cut) -> (usize, Boxes, Boxes) {
    let left = |p: &PrimRef| cut.left(p.centroid());
    let counts: Vec<usize> = prims
        .par_chunks(BLOCK)
        .zip(tmp.par_chunks_mut(BLOCK))
        .map(|(s, d)| {
            d.copy_from_slice(s);
            s.iter().filter(|p| left(p)).count()
        })
        .collect();
    let nl: usize = counts.iter().sum();
    let (mut lrest, mut rrest) = prims.split_at_mut(nl);
    let mut dst = Vec::with_capacity(counts.len());
    for (k, &c) in counts.iter().enumerate() {
        let len = BLOCK.min(tmp.len() - k * BLOCK);
        let (l, lr) = std::mem::take(&mut lrest).split_at_mut(c);
        let (r, rr) = std::mem::take(&mut rrest).split_at_mut(len - c);
        lrest = lr;
        rrest = rr;
        dst.push((l, r));
    }
    let (l, r) = tmp
        .par_chunks(BLOCK)
        .zip(dst.into_par_iter())
        .map(|(s, (ld, rd))| {
            let (mut la, mut ra) = (Acc::EMPTY, Acc::EMPTY);
            let (mut li, mut ri) = (0, 0);
            for p in s {
                let c = p.centroid();
                if cut.left(c) {
                    la.add(p, c);
                    ld[li] = *p;
                    li += 1;
                } else {
                    ra.add(p, c);
                    rd[ri] = *p;
                    ri += 1;
                }
            }
            (la, ra)
        })
        .reduce(
            || (Acc::EMPTY, Acc::EMPTY),
            |a, b| (a.0.merge(b.0), a.1.merge(b.1)),
        );
    (nl, l.boxes(), r.boxes())
}

/// The first builder's index-median split (ties by id).
fn median_split(prims: &mut [PrimRef], axis: usize) -> usize {
    let mid = prims.len() / 2;
    prims.select_nth_unstable_by(mid, |a, b| {
        a.centroid()[axis]
            .total_cmp(&b.centroid()[axis])
            .then(a.id().cmp(&b.id()))
    });
    mid
}

/// The parallel top of a tree ([`Ctx::top`]).
enum Part {
    /// A subtree built on one task: its nodes, root at 0.
    Chunk(Vec<Bvh2Node>),
    /// An inner node of the top: its box and children.
    Inner(Aabb, Box<(Part, Part)>),
}

/// Where [`flatten`] puts the nodes of the top: a chunk's nodes below its
/// root from `base`, or a pair of siblings.
enum Seg {
    Chunk(usize, Vec<Bvh2Node>),
    Pair([Bvh2Node; 2]),
}

impl Seg {
    fn len(&self) -> usize {
        match self {
            Seg::Chunk(_, v) => v.len() - 1,
            Seg::Pair(_) => 2,
        }
    }
}

/// A chunk's node at its place: local child index `c >= 1` is `base + c - 1`.
#[inline]
fn rebase(mut n: Bvh2Node, base: usize) -> Bvh2Node {
    if !n.is_leaf() {
        n.first = (base + n.first as usize - 1) as u32;
    }
    n
}

/// Lay the top out as the first builder does (siblings allocated in pairs
/// depth first; a chunk's nodes after its root's pair): returns the node
/// for the part's root and appends the segments in position order.
fn assign(part: Part, next: &mut usize, segs: &mut Vec<Seg>) -> Bvh2Node {
    match part {
        Part::Chunk(v) => {
            let base = *next;
            *next += v.len() - 1;
            let root = rebase(v[0], base);
            segs.push(Seg::Chunk(base, v));
            root
        }
        Part::Inner(b, kids) => {
            let left = *next;
            *next += 2;
            let i = segs.len();
            segs.push(Seg::Pair([Bvh2Node::leaf(Aabb::EMPTY, 0, 0); 2]));
            let (l, r) = *kids;
            let l = assign(l, next, segs);
            let r = assign(r, next, segs);
            segs[i] = Seg::Pair([l, r]);
            Bvh2Node::inner(b, left as u32)
        }
    }
}

/// The final node array of a top: every node written once, in parallel.
fn flatten(part: Part) -> Vec<Bvh2Node> {
    let mut next = 1;
    let mut segs = Vec::new();
    let root = assign(part, &mut next, &mut segs);
    let mut nodes: Vec<Bvh2Node> = Vec::with_capacity(next);
    let spare = &mut nodes.spare_capacity_mut()[..next];
    let (first, mut rest) = spare.split_at_mut(1);
    first[0].write(root);
    let mut parts: Vec<(&mut [MaybeUninit<Bvh2Node>], &Seg)> = Vec::with_capacity(segs.len());
    for s in &segs {
        let (d, r) = std::mem::take(&mut rest).split_at_mut(s.len());
        rest = r;
        parts.push((d, s));
    }
    assert!(rest.is_empty(), "the segments cover the node array");
    parts.into_par_iter().for_each(|(d, s)| match s {
        Seg::Pair(p) => {
            d[0].write(p[0]);
            d[1].write(p[1]);
        }
        Seg::Chunk(base, v) => {
            for (d, &n) in d.iter_mut().zip(&v[1..]) {
                d.write(rebase(n, *base));
            }
        }
    });
    // SAFETY: slot 0 and every segment's slots, which together are
    // `0..next` (asserted above), were written.
    unsafe { nodes.set_len(next) };
    nodes
}

/// Build the binary BVH over `refs` (at least one).
pub(crate) fn build(mut refs: Vec<PrimRef>, opts: &BuildOptions) -> Bvh2 {
    let nbins = match opts.algorithm {
        super::Algorithm::Binned(b) => b,
        _ => unreachable!("the fast builder builds the binned algorithm only"),
    };
    if refs.is_empty() {
        return Bvh2 {
            nodes: vec![Bvh2Node::leaf(Aabb::EMPTY, 0, 0)],
            prim_ids: Vec::new(),
        };
    }
    let ctx = Ctx {
        opts,
        nbins,
        par: opts.steps == Steps::Parallel,
    };
    let n = refs.len();
    let b = boxes_of(&refs, ctx.par);
    let mut tmp: Vec<PrimRef> = if ctx.par && n >= PARALLEL_BIN_MIN {
        refs.par_iter().with_min_len(BLOCK).copied().collect()
    } else {
        Vec::new()
    };
    let nodes = if opts.steps >= Steps::InPlace {
        flatten(ctx.top(&mut refs, &mut tmp, b, 0, 0))
    } else {
        let mut nodes = vec![Bvh2Node::leaf(Aabb::EMPTY, 0, 0)];
        ctx.grafted(&mut refs, &mut tmp, b, 0, 0, 0, &mut nodes);
        nodes
    };
    Bvh2 {
        nodes,
        prim_ids: refs
            .par_iter()
            .with_min_len(BLOCK)
            .map(|p| p.id())
            .collect(),
    }
}
