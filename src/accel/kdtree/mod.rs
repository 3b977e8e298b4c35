//! The SAH kd-tree: built in O(N log N) by sweeping sorted split events,
//! traversed front to back.
//!
//! - Build (`build`): Wald and Havran, "On building fast kd-Trees for Ray
//!   Tracing, and on doing that in O(N log N)", IEEE RT 2006. Per axis one
//!   list of events (start, end, planar) sorted once; each node sweeps its
//!   three lists for the plane of least SAH cost, with the empty-space bonus
//!   (cost × (1 − bonus) when a side is empty) and planar triangles put on
//!   the cheaper side; the lists are split in linear time, and only the
//!   triangles that straddle the plane are clipped to the two child boxes
//!   ("perfect splits", `clip`) and their new events sorted and merged
//!   back. A straddling triangle is referenced in both children. A node
//!   becomes a leaf when no plane beats the cost of a leaf (`C_i · n`), at
//!   `min_leaf` triangles, or at the depth limit (default `8 + 1.3 log2 N`,
//!   clipped to [`MAX_KD_DEPTH`], which sizes the traversal stacks).
//! - Layout: 8-byte nodes ([`KdNode`], as in pbrt's `KdAccelNode`): an
//!   inner node holds the split position and, packed with the axis, the
//!   index of its far ("above") child; the near child follows it. A leaf
//!   holds the offset and length of its list of triangle numbers. The tree
//!   owns a copy of the triangles (the exact corners), indexed by number.
//! - Traversal (`traverse`, the single-ray kernel, and `packet`, 8 rays):
//!   the ray's interval in the root box, split at each node by the plane's
//!   `t`; the child on the ray's side first, the other pushed with its
//!   interval; a popped node is skipped when the closest hit lies before it
//!   (so a hit beyond the current leaf is kept but not accepted early). The
//!   plane's `t` is widened by a few ulps on each side, so that rounding
//!   does not drop a cell the ray touches; a ray lying in a split plane
//!   (`t` NaN) visits both children.
//! - Leaves: the scalar triangle test on each triangle (the oracle's: a
//!   hit on the oracle's triangle is its hit bit for bit), the closest by
//!   [`Hit::closer`](crate::math::Hit::closer); with mailboxing, a small
//!   direct-mapped table of the triangles already tested by this ray (on
//!   the stack, so threads share nothing) skips the repeated tests of
//!   triangles referenced by several leaves.
//!
//! Measured on the bunny (69 451 triangles, its standard sets at 512²,
//! one thread, best of 7 interleaved passes on a 2-core machine shared with
//! other builds; Mrays/s primary / shadow / diffuse / random):
//! - Costs: Wald and Havran's `C_t = 15, C_i = 20` gives 5.2 list entries
//!   and 127 bytes per triangle and the slowest builds (3× the default's),
//!   for 4.9 / 1.7 / 1.3 / 1.4; the default `C_t = 40` gives 3.0 entries
//!   and 69 bytes per triangle for 4.7 / 1.7 / 1.3 / 1.6 (30: 3.6 entries,
//!   4.9 / 1.7 / 1.4 / 1.6; 60: 2.4 entries, 4.4 / 1.7 / 1.3 / 1.5). Dead
//!   ends: pbrt's `C_t = 1, C_i = 80` with bonus 0.5, and bonus 0.5 in
//!   general (3.8 / 1.4 / 1.1 / 1.3: the empty cuts use up the depth limit
//!   before the real splits); `min_leaf` 2 (no gain).
//! - Mailbox: with the default costs 4.7 / 1.7 / 1.3 / 1.6 against
//!   4.7 / 1.6 / 1.3 / 1.5 without (0–5 %), with W&H's (more duplicates)
//!   +3–6 %; on by default, never measurably slower.
//! - Packets: 6.7 / 2.5 / 1.4 / 1.5 (+40 % on the coherent sets, nothing
//!   on the incoherent ones), single rays below 2 active lanes (0 alike, 3
//!   and 5 slower).
//! - Build: the event sweep and list splitting dominate, then the clipping;
//!   subtrees of 4096 triangles or more, near the root, are built in
//!   parallel (deterministic: each node's reference budget is its own).

mod build;
mod packet;
pub(crate) mod traverse;
mod validate;

use crate::geometry::{TriangleMesh, TriangleTest};
use crate::math::Aabb;
use glam::Vec3;
use std::marker::PhantomData;

/// The deepest kd-tree built; the traversal stacks hold this many entries.
pub const MAX_KD_DEPTH: usize = 64;

/// The packet kernel traces the rest of a subtree one ray at a time when
/// fewer lanes than this are active (measured on the bunny's sets).
pub const SINGLE_BELOW: u32 = 2;

/// Options of the kd-tree build.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct KdOptions {
    /// Cost of one traversal step (`C_t`; Wald and Havran use 15; the
    /// default 40 is measured, see the module notes).
    pub traversal_cost: f32,
    /// Cost of one triangle test (`C_i`, 20 as in Wald and Havran).
    pub intersection_cost: f32,
    /// The empty-space bonus: a split with an empty side costs `1 - bonus`
    /// times as much (Wald and Havran: 0.2). In `[0, 1)`.
    pub empty_bonus: f32,
    /// The depth limit; `None`: `8 + 1.3 log2 N`. At most [`MAX_KD_DEPTH`].
    pub max_depth: Option<usize>,
    /// Nodes with at most this many triangles become leaves.
    pub min_leaf: usize,
    /// Skip triangles already tested by the same ray (a stack mailbox).
    pub mailbox: bool,
}

impl Default for KdOptions {
    fn default() -> Self {
        KdOptions {
            traversal_cost: 40.0,
            intersection_cost: 20.0,
            empty_bonus: 0.2,
            max_depth: None,
            min_leaf: 1,
            mailbox: true,
        }
    }
}

impl KdOptions {
    /// Bad options are errors.
    pub fn check(&self) -> crate::Result<()> {
        let pos = |x: f32| x.is_finite() && x > 0.0;
        if !pos(self.traversal_cost) || !pos(self.intersection_cost) {
            return Err(crate::Error::invalid(format!(
                "kd-tree costs must be finite and positive (traversal {}, intersection {})",
                self.traversal_cost, self.intersection_cost
            )));
        }
        if !(self.empty_bonus >= 0.0 && self.empty_bonus < 1.0) {
            return Err(crate::Error::invalid(format!(
                "kd-tree empty bonus {} is out of range [0, 1)",
                self.empty_bonus
            )));
        }
        if let Some(d) = self.max_depth
            && d > MAX_KD_DEPTH
        {
            return Err(crate::Error::invalid(format!(
                "kd-tree depth {d} is out of range 0..={MAX_KD_DEPTH}"
            )));
        }
        Ok(())
    }

    /// The depth limit for `n` triangles.
    pub fn depth_for(&self, n: usize) -> usize {
        match self.max_depth {
            Some(d) => d,
            None => {
                let d = 8.0 + 1.3 * (n.max(1) as f64).log2();
                (d.round() as usize).min(MAX_KD_DEPTH)
            }
        }
    }
}

/// One node in 8 bytes. Inner: `a` is the split position's bits, `b` is
/// `axis | above << 2` (the near child is the next node). Leaf: `a` is the
/// first entry of its list in [`KdTree::refs`], `b` is `3 | count << 2`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(C)]
pub struct KdNode {
    a: u32,
    b: u32,
}

/// Nodes, list entries and triangles are indexed with 30 bits.
pub const MAX_KD_INDEX: usize = (1 << 30) - 1;

impl KdNode {
    /// An inner node splitting `axis` (0..3) at `split`; `above` is the index of
    /// the child above the plane, the child below is the next node.
    #[inline]
    pub fn inner(axis: usize, split: f32, above: u32) -> Self {
        debug_assert!(axis < 3 && above as usize <= MAX_KD_INDEX);
        KdNode {
            a: split.to_bits(),
            b: axis as u32 | above << 2,
        }
    }

    /// A leaf listing `refs[first .. first + count]`.
    #[inline]
    pub fn leaf(first: u32, count: u32) -> Self {
        debug_assert!(count as usize <= MAX_KD_INDEX);
        KdNode {
            a: first,
            b: 3 | count << 2,
        }
    }

    /// Whether this is a leaf (axis bits `3`).
    #[inline(always)]
    pub fn is_leaf(&self) -> bool {
        self.b & 3 == 3
    }

    /// The split axis of an inner node (3 for a leaf).
    #[inline(always)]
    pub fn axis(&self) -> usize {
        (self.b & 3) as usize
    }

    /// The split position of an inner node.
    #[inline(always)]
    pub fn split(&self) -> f32 {
        f32::from_bits(self.a)
    }

    /// The far ("above") child of an inner node.
    #[inline(always)]
    pub fn above(&self) -> u32 {
        self.b >> 2
    }

    /// A leaf's first entry in [`KdTree::refs`].
    #[inline(always)]
    pub fn first(&self) -> usize {
        self.a as usize
    }

    /// A leaf's number of entries.
    #[inline(always)]
    pub fn count(&self) -> usize {
        (self.b >> 2) as usize
    }
}

/// An SAH kd-tree over a triangle mesh, with triangle test `T`. Owns a copy
/// of the triangles, so it does not borrow the mesh.
#[derive(Clone, Debug)]
pub struct KdTree<T: TriangleTest> {
    /// Depth first, the near child right after its parent; node 0 is the root.
    pub nodes: Vec<KdNode>,
    /// The leaves' lists of triangle numbers (each list ascending).
    pub refs: Vec<u32>,
    /// The corners of triangle `i` (the mesh's, exactly).
    pub tris: Vec<[Vec3; 3]>,
    /// The triangles again as the test's SoA blocks, in number order
    /// (triangle `i` is lane `i % 4` of block `i / 4`), for the packet
    /// kernel's leaf test: 8 lanes against one triangle, loads instead of a
    /// scalar test per lane (the block form's arithmetic, so bit-identical
    /// answers).
    pub blocks: Vec<T::Block>,
    /// The root box: the bounds of the mesh's finite triangles.
    pub bounds: Aabb,
    /// The depth limit the tree was built with.
    pub max_depth: usize,
    /// Whether the kernels use the stack mailbox.
    pub mailbox: bool,
    /// The packet kernel traces single rays below this many active lanes.
    pub single_below: u32,
    sah: f32,
    _t: PhantomData<T>,
}

/// The triangles as blocks of 4 in number order; a triangle with a
/// non-finite corner (never listed by a leaf) is packed as a point.
fn number_blocks<T: TriangleTest>(tris: &[[Vec3; 3]]) -> Vec<T::Block> {
    tris.chunks(4)
        .enumerate()
        .map(|(c, ch)| {
            let four: Vec<([Vec3; 3], u32)> = ch
                .iter()
                .enumerate()
                .map(|(i, t)| {
                    let t = if t.iter().all(|v| v.is_finite()) {
                        *t
                    } else {
                        [Vec3::ZERO; 3]
                    };
                    (t, (4 * c + i) as u32)
                })
                .collect();
            T::make_block(&four)
        })
        .collect()
}

impl<T: TriangleTest> KdTree<T> {
    /// Build over `mesh` with `opts`. Triangles with a non-finite corner are
    /// left out (no ray hits them in the oracle either).
    pub fn build(mesh: &TriangleMesh, opts: &KdOptions) -> crate::Result<Self> {
        opts.check()?;
        let tris = crate::accel::clip::copy_triangles(mesh, MAX_KD_INDEX)?;
        let out = build::build(&tris, opts)?;
        let blocks = number_blocks::<T>(&tris);
        Ok(KdTree {
            nodes: out.nodes,
            refs: out.refs,
            tris,
            blocks,
            bounds: out.bounds,
            max_depth: out.max_depth,
            mailbox: opts.mailbox,
            single_below: SINGLE_BELOW,
            sah: out.sah,
            _t: PhantomData,
        })
    }

    /// Nodes, inner and leaf.
    pub fn node_count(&self) -> usize {
        self.nodes.len()
    }

    /// Bytes of the nodes.
    pub fn node_bytes(&self) -> usize {
        self.nodes.len() * std::mem::size_of::<KdNode>()
    }

    /// Bytes of the leaf lists, the copied triangles and their blocks.
    pub fn leaf_bytes(&self) -> usize {
        self.refs.len() * 4
            + self.tris.len() * std::mem::size_of::<[Vec3; 3]>()
            + self.blocks.len() * std::mem::size_of::<T::Block>()
    }

    /// Bytes of nodes, leaf lists and the copied triangles.
    pub fn bytes(&self) -> usize {
        self.node_bytes() + self.leaf_bytes()
    }

    /// The SAH cost of the tree (`C_t` per inner node and `C_i` per list
    /// entry, weighted by area relative to the root), with the build's costs.
    pub fn sah_cost(&self) -> f32 {
        self.sah
    }

    /// Check the tree against `mesh`: every node reached once, children
    /// after their parent, the depth within the limit, split planes strictly
    /// inside their node's box, list ranges in bounds and ascending, the
    /// copied triangles equal to the mesh's, no leaf listing a triangle that
    /// misses its box, and every triangle listed by every leaf it overlaps.
    pub fn validate(&self, mesh: &TriangleMesh) -> Result<(), String> {
        validate::validate(self, mesh)
    }
}
