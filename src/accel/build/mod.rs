//! The one BVH builder: top-down, output a binary BVH ([`Bvh2`]).
//!
//! Split strategies ([`Algorithm`]):
//! - `Binned`: the surface area heuristic evaluated at the boundaries of
//!   `bins` equal-width bins of the centroid bounds on each axis (Wald 2007,
//!   "On fast construction of SAH-based bounding volume hierarchies").
//! - `Sweep`: the exact SAH over every object split, sweeping the primitives
//!   presorted by centroid on each axis once; children inherit sorted order by
//!   stable partitioning, so the build is O(N log N) (Wald 2007 as above;
//!   MacDonald & Booth 1990 for the cost model).
//! - `MedianPrim` / `MedianSpace`: the object median and the spatial
//!   (bounding-volume) median on the largest centroid axis, for comparison.
//!
//! The cost model: a node with `n` primitives and box `A` costs
//! `C_i n` as a leaf and `C_t + C_i (A_L n_L + A_R n_R) / A` as a split. A leaf is
//! made when the split costs at least as much as the leaf and `n <= max_leaf`;
//! nodes above `max_leaf` are always split. The top levels are built in
//! parallel with `rayon::join`.
//!
//! The largest leaf, `max_leaf` (`--max-leaf`, default 8: two 4-triangle
//! blocks), measured 2026-12-22 (AMD EPYC, AVX2, bvh8, fast test, 2
//! threads, 5 passes, one run per value; Mrays/s single / packet,
//! primary, shadow): Sponza 4: 9.74 / 28.14, 16.55 / 41.48; 8: 9.68 /
//! 28.17, 15.72 / 39.14; 16: 9.72 / 27.12, 15.78 / 38.66; 32: 7.93 / 18.57,
//! 11.84 / 27.05 (the greedy leaf cost lets big leaves of overlapping
//! triangles through); bunny 4 against 8: 21.60 / 45.60 against 23.28 /
//! 54.15 primary, 13.04 / 23.82 against 14.86 / 27.55 shadow; dragon 4
//! against 8 within 1-7 % the other way. 8 stays the default; Sponza's
//! 5-6 % at 4 is not the 30 % by which Embree's single rays lead there
//! (single-ray shadow 22.95 against strahl's 15.77 Mrays/s in a `--vs
//! embree` run of the same hour).
//!
//! ## The fast binned builder
//!
//! `Binned` builds with `refs.rs` (Embree's way of building, after its
//! `heuristic_binning_array_aligned.h` and `bvh_builder_sah.h`):
//! 32-byte primitive references; per node one binning pass for all three
//! axes (two bin sets for alternate references, so that neighbours in the
//! same bin do not wait on each other's stores) and one partition pass that
//! also computes both children's boxes and centroid boxes; (as the
//! `parallel` step only, see below) binning and a stable partition in
//! parallel over blocks of 1024 references in nodes of at least
//! [`PARALLEL_BIN_MIN`]; the parallel top of the tree kept as
//! parts and every node written once into the final array; the collapse to
//! the wide BVH in parallel ([`crate::accel::bvh::Bvh::from_bvh2`]: the
//! wide nodes in one pass, the leaf blocks packed in parallel into their
//! places). It builds the first builder's tree to the bit (the same splits
//! and leaves; only the order of the primitives inside a leaf differs), so
//! SAH cost and answers are unchanged; tests/suite/builder.rs checks every step
//! against it, on one and two threads. The steps ([`Steps`]) switch each
//! change on in turn, to measure each one (`strahl bench MESH --variant
//! build=legacy --variant build=merged ... --build-passes 7`).
//!
//! Measured on the way (2 threads, `Intel(R) Xeon(R) Processor` with
//! AVX-512, load average 4-5 from other builds on the machine, so the
//! figures are rough; the README has the final table):
//! - **The id in a reference's fourth lane as plain bits**: 4x *slower*
//!   than the first builder on the dragon. Ids below 2^23 are subnormal
//!   floats, and the fourth lanes go through the boxes' arithmetic
//!   (min/max, the area products past `truncate`), each a microcode
//!   assist. Fixed by flipping bit 30 (`PrimRef` in `refs.rs`).
//! - **`opts.blocks` per SAH candidate**: a 64-bit division per side per
//!   candidate, the largest cost of the first builder's sweep; a shift for
//!   power-of-two block sizes (the same values).
//! - **Candidates after an empty bin** cut the same sets as the one before
//!   (which wins the tie), so the sweep skips them: the same choice, and
//!   small nodes (most of them) sweep few bins.
//! - **Clearing every bin per node** (3 x 32 bins of 36 bytes): scratch
//!   bins are now emptied where the node's references fell.
//! - Dead end, reverted from the default (kept as the `parallel` step
//!   only): the parallel binning and partition
//!   (`parallel` against `merged`) measured even on the bunny and the
//!   dragon and 12-13 % slower on the crown (load average about 2): with
//!   two threads only the root's level runs with a thread idle, and the
//!   stable partition's scratch copy and second pass cost more than that.
//!   The in-place subtrees and the parallel collapse measured within the
//!   noise.
//!
//! Measured 2026-12-22 (AMD EPYC, AVX2, 2 threads, fast layout, bvh4,
//! alternated runs of the two binaries, median of 21 builds each):
//! - **Branch-free sequential partition** (`refs.rs` `partition_seq`: each
//!   reference swapped to the next left slot, both boxes grown through
//!   selects): the two-ended partition's data-dependent branch was about
//!   half of `split`'s samples in the bunny's profile. Bunny 13.1 -> 11.0
//!   ms (three runs each: 13.3 / 12.9 / 13.2 against 11.3 / 10.9 / 10.9),
//!   dragon 188 / 202 against 189 / 174 ms (5 builds, noisy); the same tree
//!   (nodes and leaf sets; the order inside a leaf differs).
//!
//! Measured in session 22 (2 threads, the same CPU, load average 4-5 from
//! other builds on the machine, so per-build CPU seconds of the process,
//! `strahl bench MESH --vs embree --build-passes 7 --clock cpu`, medians):
//! - **Adaptive bins** (`adaptive_bins`, Embree's `min(32, 4 + 0.05 n)`
//!   bins per node; the default since; `--variant bins=fixed` measures the
//!   first builder's tree against it): the sweep and the bin resets of the
//!   many small nodes shrink. Build: bunny 32.6 -> 22.9 ms (-30 %),
//!   dragon 491 -> 365 ms (-26 %), crown 2230 -> 1632 ms (-27 %, 3
//!   builds). SAH (the bvh4's): bunny 25.51 -> 25.32, dragon 38.33 ->
//!   38.03, crown 87.77 -> 87.93 (+0.2 %), a 24k soup 522.4 -> 546.3
//!   (+4.6 %); Embree's own tree (`rtcBuildBVH`, medium, same boxes and
//!   costs) 25.31, 38.03, 87.94, 543.0, so the adaptive tree is Embree's
//!   tree within 0.1 %. Bytes per triangle rise (crown 65.8 -> 69.1,
//!   Embree's scene 66.5): leaves fill their 4-triangle blocks less well.
//! - **Small-node sweep** (`small_sweep`, off by default; `--variant
//!   small-sweep=N`), session of 2026-12-17: nodes of at most N
//!   primitives are cut by the exact SAH over their centroids sorted per
//!   axis instead of their 4-5 adaptive bins, so leaves fill their
//!   4-triangle blocks (the adaptive bins' lost bytes). Fast layout, bvh4,
//!   5 builds (median), 2 threads; build ms / bytes per triangle / SAH:
//!   bunny adaptive 15.9 / 68.2 / 25.32, N = 16 17.2 / 67.4 / 25.48,
//!   N = 32 18.4 / 66.5 / 25.65, fixed bins 21.2 / 66.2 / 25.51; dragon
//!   277 / 70.8 / 38.03, 309 / 68.5 / 38.16, 340 / 66.7 / 38.53, 363 /
//!   67.7 / 38.33 (Embree's scene: 66.9 and 69.8 bytes). N = 32 meets
//!   Embree's bytes at +16-23 % build time but a 1.3 % higher SAH (cuts
//!   that fill blocks, not the cheapest boxes); trace speed on the bunny
//!   (bvh8, 9 interleaved passes) within that run's noise (0.83-1.14 per
//!   set and mode). Not the default: the SAH target comes first. (Sorting
//!   the references by `total_cmp` in the comparator, before the keys were
//!   precomputed as integers, cost +56 % on the bunny for the same tree.)
//! - **Reinsertion** (`reinsert`, off by default; `--variant
//!   reinsert=N`), 2026-12-17: the top-down tree improved by moving
//!   subtrees ([`reinsert`], where the figures are): on the bunny -0.3 %
//!   SAH for 6.5x the build time; not the default.
//! - **Spatial splits** (`spatial`, off by default; `--spatial-splits
//!   SHARE`, `--variant spatial=F`), 2026-12-17: the SBVH ([`spatial`],
//!   Embree's high-quality rules and budget), against the default tree and
//!   Embree's high build in one run (perf/sbvh.sh, the README's table):
//!   Sponza SAH 48.30 -> 42.34 and +15-22 % Mrays/s (fast, best mode per
//!   set), the bunny 21.48 -> 21.46 and within the noise, at 4-5x the
//!   build time (Sponza 12 -> 63 ms, the bunny 17 -> 69 ms; Embree high 52
//!   and 69 ms). Not the default: scanned meshes gain nothing for the time.
//! - **The first builds of a process** ran up to 1.5x slower (fresh memory:
//!   page faults while glibc's mmap threshold grows), two to four builds
//!   long; `strahl bench` now builds one untimed round before
//!   `--build-passes`. This, and the fast blocks' frames computed 9 times
//!   per triangle in `Fast::make_block` (fixed: the bunny's fast collapse
//!   6.1-7.6 -> 1.6-4.5 ms), made the fast layout look 11 ms slower than
//!   the watertight one on the same tree.

mod binned;
mod refs;
pub mod reinsert;
pub mod spatial;
mod sweep;

use super::bvh2::{Bvh2, Bvh2Node};
use crate::geometry::TriangleMesh;
use crate::math::Aabb;
use glam::Vec3;
use rayon::prelude::*;

/// Past this depth the builder only makes index-median splits, so the depth
/// stays below [`super::MAX_DEPTH`] for up to 2^24 primitives with `max_leaf` 1.
pub const MEDIAN_DEPTH: usize = 38;

/// Subtrees with more primitives than this are built on two rayon tasks.
const PARALLEL_MIN: usize = 8 * 1024;

/// How splits are chosen.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Algorithm {
    /// Binned SAH with this many bins per axis.
    Binned(usize),
    /// Exact SAH: full sweep over presorted primitives.
    Sweep,
    /// Object median on the largest centroid axis.
    MedianPrim,
    /// Spatial median of the centroid bounds on the largest axis.
    MedianSpace,
}

impl Algorithm {
    /// The name [`Algorithm::parse`] reads back: `binnedN`, `sweep`,
    /// `median-prim` or `median-space`.
    pub fn name(&self) -> String {
        match self {
            Algorithm::Binned(b) => format!("binned{b}"),
            Algorithm::Sweep => "sweep".into(),
            Algorithm::MedianPrim => "median-prim".into(),
            Algorithm::MedianSpace => "median-space".into(),
        }
    }

    /// Parse `binned`, `binnedN`, `sweep`, `median-prim`, `median-space`.
    pub fn parse(s: &str) -> Option<Algorithm> {
        match s {
            "binned" | "sah" => Some(Algorithm::Binned(32)),
            "sweep" | "full" => Some(Algorithm::Sweep),
            "median-prim" | "median" => Some(Algorithm::MedianPrim),
            "median-space" => Some(Algorithm::MedianSpace),
            _ => s
                .strip_prefix("binned")
                .and_then(|n| n.parse().ok())
                .filter(|&n: &usize| (2..=256).contains(&n))
                .map(Algorithm::Binned),
        }
    }
}

/// Builder options.
#[derive(Clone, Copy, Debug)]
pub struct BuildOptions {
    /// How splits are chosen (default: binned SAH, 32 bins).
    pub algorithm: Algorithm,
    /// Cost of one traversal step, `C_t`.
    pub traversal_cost: f32,
    /// Cost of one primitive test, `C_i`.
    pub intersect_cost: f32,
    /// The largest leaf; bigger nodes are always split.
    pub max_leaf: usize,
    /// Primitives tested together in a leaf (4 for the 4-wide BVH's blocks):
    /// a leaf of `n` costs `C_i ceil(n / block_size)`, in the split costs too,
    /// so the SAH packs leaves to fill blocks (as Embree's builders do).
    pub block_size: usize,
    /// How much of the fast binned builder runs ([`Steps`]; default all of
    /// it). Only the binned algorithm has steps; the tree is the same at
    /// every step.
    pub steps: Steps,
    /// The fast binned builder only (every step but [`Steps::Legacy`]): per
    /// node `min(bins, 4 + 0.05 n)` bins for `n` primitives, as Embree's
    /// binning does, instead of `bins` everywhere (default on). A different
    /// tree from the first builder's: fewer candidates in small nodes, so a
    /// cheaper sweep, and measured a lower SAH cost (see the module doc).
    pub adaptive_bins: bool,
    /// The fast binned builder with adaptive bins only: a node of at most
    /// this many primitives (2..=[`SMALL_SWEEP_MAX`]; 0 or 1: never) is
    /// split by the exact SAH over its centroids sorted per axis (every
    /// cut, block-granular leaf costs), not by its few bins. Default 0
    /// (off).
    pub small_sweep: usize,
    /// Rounds of reinsertion after the top-down build ([`reinsert`]: the
    /// subtrees of largest area moved to where the SAH cost grows least;
    /// 0, the default: none; at most [`REINSERT_MAX`]).
    pub reinsert: u32,
    /// Spatial splits ([`spatial`], the SBVH): up to this share of the
    /// triangle count again as extra references (a triangle split between
    /// children is in both). 0, the default: none; at most [`SPATIAL_MAX`];
    /// Embree's high quality allows 0.2. Binned algorithms over a mesh only
    /// ([`build_mesh`]; [`build`] over boxes has no triangles to split and
    /// ignores it).
    pub spatial: f32,
    /// The wide BVHs: order each node's children in their slots by the
    /// surface area of their boxes, largest first (default on; `--variant
    /// slots=index` keeps the binary tree's depth-first order). The
    /// any-hit kernels, which do not sort by distance, visit the children
    /// in slot order, and a large box is the likelier to hold an occluder:
    /// measured in src/accel/bvh/node.rs.
    pub area_slots: bool,
}

/// The largest [`BuildOptions::spatial`]: at most twice the references, so
/// that for up to 2^24 triangles the index-median splits past
/// [`MEDIAN_DEPTH`] still end within [`super::MAX_DEPTH`] (38 + 25 levels).
pub const SPATIAL_MAX: f32 = 1.0;

/// The most rounds of [`BuildOptions::reinsert`].
pub const REINSERT_MAX: u32 = 1000;

/// The largest [`BuildOptions::small_sweep`].
pub const SMALL_SWEEP_MAX: usize = 32;

/// The binned builder's steps, cumulative: each one adds one change to the
/// one before, so that each change's gain is measured on its own
/// (`strahl bench MESH --variant build=STEP`). With fixed bins
/// ([`BuildOptions::adaptive_bins`] off) every step builds the same tree
/// (the same splits, leaves and primitive sets; the node and primitive
/// order within it may differ); with adaptive bins every step but
/// [`Steps::Legacy`] (which ignores them) builds the adaptive tree. The
/// tree is the same on any thread count.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum Steps {
    /// The first builder: 40-byte primitives, per node a bounds pass, one
    /// binning pass per axis and a partition pass; parallel subtrees
    /// grafted (copied) into their parents; the collapse to the wide BVH
    /// sequential.
    Legacy,
    /// 32-byte primitive references; one binning pass for all three axes;
    /// the partition pass computes both children's boxes and centroid
    /// boxes.
    Merged,
    /// And binning and partition in parallel over blocks of
    /// primitives in nodes of at least [`PARALLEL_BIN_MIN`] primitives.
    /// Measured not to pay on two threads, so the later steps leave it
    /// out again: they are `merged` and their own change.
    Parallel,
    /// And parallel subtrees written once into the final node array
    /// (no grafting copies); without the parallel binning and partition.
    InPlace,
    /// And the collapse to the wide BVH in parallel (all of it).
    Full,
}

crate::named_enum!(Steps, "builder step", [
    Legacy => "legacy",
    Merged => "merged",
    Parallel => "parallel",
    InPlace => "in-place",
    Full => "full",
]);

/// Nodes with at least this many primitives bin and partition in parallel
/// (from [`Steps::Parallel`] on).
pub const PARALLEL_BIN_MIN: usize = 4 * 1024;

impl Default for BuildOptions {
    fn default() -> Self {
        BuildOptions {
            algorithm: Algorithm::Binned(32),
            traversal_cost: 1.0,
            intersect_cost: 1.0,
            max_leaf: 8,
            block_size: 1,
            steps: Steps::Full,
            adaptive_bins: true,
            small_sweep: 0,
            reinsert: 0,
            spatial: 0.0,
            area_slots: true,
        }
    }
}

impl BuildOptions {
    /// Check the options before building.
    pub fn check(&self) -> crate::Result<()> {
        if self.max_leaf == 0 || self.max_leaf > 64 {
            return Err(crate::Error::invalid(format!(
                "max leaf size {} is out of range 1..=64",
                self.max_leaf
            )));
        }
        let costs_ok = self.traversal_cost.is_finite()
            && self.traversal_cost >= 0.0
            && self.intersect_cost.is_finite()
            && self.intersect_cost > 0.0;
        if !costs_ok {
            return Err(crate::Error::invalid(
                "SAH cost constants must be finite and positive",
            ));
        }
        if !(1..=16).contains(&self.block_size) {
            return Err(crate::Error::invalid(format!(
                "block size {} is out of range 1..=16",
                self.block_size
            )));
        }
        if let Algorithm::Binned(b) = self.algorithm
            && !(2..=256).contains(&b)
        {
            return Err(crate::Error::invalid(format!(
                "bin count {b} is out of range 2..=256"
            )));
        }
        if self.reinsert > REINSERT_MAX {
            return Err(crate::Error::invalid(format!(
                "{} reinsertion rounds are more than {REINSERT_MAX}",
                self.reinsert
            )));
        }
        if !(0.0..=SPATIAL_MAX).contains(&self.spatial) {
            return Err(crate::Error::invalid(format!(
                "spatial split budget {} is out of range 0..={SPATIAL_MAX}",
                self.spatial
            )));
        }
        if self.spatial > 0.0 && !matches!(self.algorithm, Algorithm::Binned(_)) {
            return Err(crate::Error::invalid(format!(
                "spatial splits need a binned builder, not {}",
                self.algorithm.name()
            )));
        }
        Ok(())
    }
}

impl BuildOptions {
    /// The cost-model size of `n` primitives: the number of blocks they fill.
    #[inline]
    pub fn blocks(&self, n: usize) -> f32 {
        n.div_ceil(self.block_size) as f32
    }
}

/// A primitive as the builder sees it.
#[derive(Clone, Copy, Debug)]
pub struct BuildPrim {
    /// The primitive's bounding box.
    pub bounds: Aabb,
    /// The point the splits sort and bin it by: the centre of `bounds`.
    pub centroid: Vec3,
    /// The caller's number for it, stored in [`Bvh2::prim_ids`].
    pub id: u32,
}

/// The builder's reference to primitives: boxes and ids, from a mesh or any
/// list of boxes (spheres, boxes and planes later use the same builder).
pub fn prims_of_mesh(mesh: &TriangleMesh) -> Vec<BuildPrim> {
    (0..mesh.len())
        .into_par_iter()
        .map(|i| {
            let b = mesh.triangle_bounds(i);
            BuildPrim {
                bounds: b,
                centroid: b.center(),
                id: i as u32,
            }
        })
        .collect()
}

/// Build a binary BVH over a triangle mesh.
pub fn build_mesh(mesh: &TriangleMesh, opts: &BuildOptions) -> crate::Result<Bvh2> {
    opts.check()?;
    if opts.spatial > 0.0 {
        let mut b = spatial::build(mesh, opts);
        reinsert::optimize(&mut b, opts.reinsert);
        return Ok(b);
    }
    if refs::applies(opts) {
        let mut b = refs::build(refs::refs_of_mesh(mesh), opts);
        reinsert::optimize(&mut b, opts.reinsert);
        return Ok(b);
    }
    Ok(build(prims_of_mesh(mesh), opts))
}

/// Build a binary BVH over primitive boxes. Zero primitives give an empty
/// tree (one empty leaf).
pub fn build(mut prims: Vec<BuildPrim>, opts: &BuildOptions) -> Bvh2 {
    if prims.is_empty() {
        return Bvh2 {
            nodes: vec![Bvh2Node::leaf(Aabb::EMPTY, 0, 0)],
            prim_ids: Vec::new(),
        };
    }
    if refs::applies(opts) {
        let mut b = refs::build(refs::refs_of_prims(&prims), opts);
        reinsert::optimize(&mut b, opts.reinsert);
        return b;
    }
    let nodes = match opts.algorithm {
        Algorithm::Sweep => {
            let (nodes, order) = sweep::build(&prims, opts);
            prims = order.iter().map(|&i| prims[i as usize]).collect();
            nodes
        }
        _ => {
            let ctx = Ctx { opts };
            ctx.subtree(&mut prims, 0, 0)
        }
    };
    let mut b = Bvh2 {
        nodes,
        prim_ids: prims.iter().map(|p| p.id).collect(),
    };
    reinsert::optimize(&mut b, opts.reinsert);
    b
}

/// The bins' scale, `BIN_SCALE * bins / extent` of the centroid box
/// (Embree's `0.99`): the largest centroid falls inside the last bin
/// rather than on its far boundary, and on regular meshes, whose centroids
/// sit on a lattice, bin boundaries fall between lattice points instead
/// of on them. Measured with the bin-index partition
/// ([`Split::Bin`]), SAH of the bvh4 against Embree's own tree
/// (`rtcBuildBVH` over the same boxes, 25.3065 / 31.1383 / 38.0250):
/// bunny 25.3175 -> 25.3065, terrain:725 31.1701 -> 31.1387, dragon
/// 38.0227 -> 38.0242 (with the plane partition and scale 1: 25.3175,
/// 31.1920, 38.0331).
pub(crate) const BIN_SCALE: f32 = 0.99;

/// The result of choosing a split: the side of each primitive is decided by
/// `goes_left`, evaluated on the primitive.
pub(crate) enum Split {
    /// Make a leaf.
    Leaf,
    /// Partition by centroid `< pos` on `axis` (the spatial median).
    Plane { axis: usize, pos: f32 },
    /// Partition by bin (the binned SAH's cut): a centroid `c` goes left
    /// where `(c[axis] - origin) * scale < bin`, the arithmetic that put it
    /// in its bin, so the sides are the ones the SAH costed. (A plane at
    /// `origin + bin / scale` rounds: on regular meshes, where centroids
    /// sit on bin boundaries, it sent some to the other side than their
    /// bin, so the tree was not the one the SAH chose.)
    Bin {
        axis: usize,
        origin: f32,
        scale: f32,
        bin: f32,
    },
    /// Partition at index `mid` after ordering by centroid on `axis`.
    Median { axis: usize },
}

struct Ctx<'o> {
    opts: &'o BuildOptions,
}

pub(crate) fn bounds_of(prims: &[BuildPrim]) -> (Aabb, Aabb) {
    prims.iter().fold((Aabb::EMPTY, Aabb::EMPTY), |(b, c), p| {
        (b.union(p.bounds), c.grow(p.centroid))
    })
}

impl Ctx<'_> {
    /// Build the subtree over `prims` (which start at `offset` in the final
    /// primitive order). Returns the subtree's nodes with the root at index 0
    /// and children stored in adjacent pairs.
    fn subtree(&self, prims: &mut [BuildPrim], offset: usize, depth: usize) -> Vec<Bvh2Node> {
        let mut nodes = Vec::with_capacity(2 * prims.len() / self.opts.max_leaf.max(1) + 1);
        nodes.push(Bvh2Node::leaf(Aabb::EMPTY, 0, 0));
        self.node(prims, offset, depth, 0, &mut nodes);
        nodes
    }

    fn node(
        &self,
        prims: &mut [BuildPrim],
        offset: usize,
        depth: usize,
        at: usize,
        nodes: &mut Vec<Bvh2Node>,
    ) {
        let (bounds, cbounds) = bounds_of(prims);
        let n = prims.len();
        let split = if n <= 1 {
            Split::Leaf
        } else if depth >= MEDIAN_DEPTH {
            if n <= self.opts.max_leaf {
                Split::Leaf
            } else {
                Split::Median {
                    axis: cbounds.largest_axis(),
                }
            }
        } else {
            match self.opts.algorithm {
                Algorithm::Binned(bins) => {
                    binned::choose(prims, &bounds, &cbounds, bins, self.opts)
                }
                Algorithm::MedianPrim | Algorithm::MedianSpace if n <= self.opts.max_leaf => {
                    Split::Leaf
                }
                Algorithm::MedianPrim => Split::Median {
                    axis: cbounds.largest_axis(),
                },
                Algorithm::MedianSpace => {
                    let axis = cbounds.largest_axis();
                    Split::Plane {
                        axis,
                        pos: cbounds.center()[axis],
                    }
                }
                Algorithm::Sweep => unreachable!("the sweep builder has its own recursion"),
            }
        };
        let mid = match split {
            Split::Leaf => {
                nodes[at] = Bvh2Node::leaf(bounds, offset as u32, n as u32);
                return;
            }
            Split::Plane { .. } | Split::Bin { .. } => {
                let mid = match split {
                    Split::Bin {
                        axis,
                        origin,
                        scale,
                        bin,
                    } => partition(prims, |p| (p.centroid[axis] - origin) * scale < bin),
                    Split::Plane { axis, pos } => partition(prims, |p| p.centroid[axis] < pos),
                    _ => unreachable!(),
                };
                if mid == 0 || mid == n {
                    median_split(prims, cbounds.largest_axis())
                } else {
                    mid
                }
            }
            Split::Median { axis } => median_split(prims, axis),
        };
        let left = nodes.len();
        nodes.push(Bvh2Node::leaf(Aabb::EMPTY, 0, 0));
        nodes.push(Bvh2Node::leaf(Aabb::EMPTY, 0, 0));
        nodes[at] = Bvh2Node::inner(bounds, left as u32);
        let (lp, rp) = prims.split_at_mut(mid);
        if n >= PARALLEL_MIN {
            let (ln, rn) = rayon::join(
                || self.subtree(lp, offset, depth + 1),
                || self.subtree(rp, offset + mid, depth + 1),
            );
            graft(nodes, left, ln);
            graft(nodes, left + 1, rn);
        } else {
            self.node(lp, offset, depth + 1, left, nodes);
            self.node(rp, offset + mid, depth + 1, left + 1, nodes);
        }
    }
}

/// Put a subtree built on its own (root at 0) into `nodes`, its root at `at`.
pub(crate) fn graft(nodes: &mut Vec<Bvh2Node>, at: usize, sub: Vec<Bvh2Node>) {
    let base = nodes.len() as u32;
    // Children in `sub` are never its root, so local index c >= 1 maps to
    // base + c - 1.
    let fix = |mut n: Bvh2Node| {
        if !n.is_leaf() {
            n.first = base + n.first - 1;
        }
        n
    };
    let mut it = sub.into_iter();
    nodes[at] = fix(it.next().expect("a subtree has a root"));
    nodes.extend(it.map(fix));
}

/// Stable-free in-place partition; returns the count of elements for which
/// `left` holds (they come first).
fn partition(prims: &mut [BuildPrim], left: impl Fn(&BuildPrim) -> bool) -> usize {
    let mut i = 0;
    let mut j = prims.len();
    while i < j {
        if left(&prims[i]) {
            i += 1;
        } else {
            j -= 1;
            prims.swap(i, j);
        }
    }
    i
}

/// Split at the middle index after a partial order by centroid on `axis`
/// (ties broken by id, so the tree does not depend on the input order's luck).
fn median_split(prims: &mut [BuildPrim], axis: usize) -> usize {
    let mid = prims.len() / 2;
    prims.select_nth_unstable_by(mid, |a, b| {
        a.centroid[axis]
            .total_cmp(&b.centroid[axis])
            .then(a.id.cmp(&b.id))
    });
    mid
}
