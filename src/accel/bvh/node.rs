//! The 4-wide node and the node reference encoding.

use crate::math::Aabb;
use glam::Vec3;

/// A reference to a child: an inner node index, a leaf (a run of triangle
/// blocks), or empty.
///
/// Encoding: `EMPTY = u32::MAX`; a leaf has bit 31 set, the block count minus
/// one in bits 27..31 (1 to 16 blocks of 4 triangles) and the first block in
/// bits 0..27; otherwise the value is the index of an inner node.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(transparent)]
pub struct NodeRef(pub u32);

impl NodeRef {
    /// No child: `u32::MAX`.
    pub const EMPTY: NodeRef = NodeRef(u32::MAX);
    const LEAF: u32 = 1 << 31;
    const COUNT_SHIFT: u32 = 27;
    /// The most blocks a leaf holds.
    pub const MAX_LEAF_BLOCKS: usize = 16;
    /// The most blocks the pool can hold.
    pub const MAX_BLOCKS: usize = 1 << Self::COUNT_SHIFT;

    /// A reference to inner node `index`; panics unless `index < 2^31`.
    #[inline]
    pub fn inner(index: usize) -> Self {
        assert!(index < Self::LEAF as usize, "too many inner nodes");
        NodeRef(index as u32)
    }
    /// A leaf of `blocks` (1 to [`NodeRef::MAX_LEAF_BLOCKS`]) consecutive blocks
    /// from `first_block`; panics when either is out of range.
    #[inline]
    pub fn leaf(first_block: usize, blocks: usize) -> Self {
        assert!(
            (1..=Self::MAX_LEAF_BLOCKS).contains(&blocks),
            "leaf of {blocks} blocks"
        );
        assert!(
            first_block + blocks <= Self::MAX_BLOCKS,
            "too many leaf blocks"
        );
        NodeRef(Self::LEAF | ((blocks as u32 - 1) << Self::COUNT_SHIFT) | first_block as u32)
    }
    /// Whether this is [`NodeRef::EMPTY`].
    #[inline]
    pub fn is_empty(self) -> bool {
        self.0 == u32::MAX
    }
    /// Whether this is an inner node (bit 31 clear).
    #[inline]
    pub fn is_inner(self) -> bool {
        self.0 & Self::LEAF == 0
    }
    /// Whether this is a leaf (bit 31 set, not [`NodeRef::EMPTY`]).
    #[inline]
    pub fn is_leaf(self) -> bool {
        !self.is_inner() && !self.is_empty()
    }
    /// The inner node's index in the node pool; meaningful only for an inner node.
    #[inline]
    pub fn index(self) -> usize {
        self.0 as usize
    }
    /// A leaf's first block (bits 0..27).
    #[inline]
    pub fn first_block(self) -> usize {
        (self.0 & ((1 << Self::COUNT_SHIFT) - 1)) as usize
    }
    /// A leaf's number of blocks, 1 to 16.
    #[inline]
    pub fn leaf_blocks(self) -> usize {
        (((self.0 >> Self::COUNT_SHIFT) & 0xF) + 1) as usize
    }
}

/// `N` child boxes in SoA and `N` child references, 64-byte aligned: for
/// `N = 4` 112 bytes of data padded to 128 (two cache lines), for `N = 8`
/// 224 padded to 256. `b[0..3]` are the minimum x, y, z of the children,
/// `b[3..6]` the maximum. An empty slot has the empty box (`+inf`, `-inf`),
/// which no ray hits.
#[derive(Clone, Copy, Debug)]
#[repr(C, align(64))]
pub struct BvhNode<const N: usize> {
    /// The child boxes in SoA: `b[a][c]` is child `c`'s minimum on axis `a`
    /// (`a` in 0..3), `b[a + 3][c]` its maximum.
    pub b: [[f32; N]; 6],
    /// The child references; [`NodeRef::EMPTY`] for an unused slot.
    pub child: [NodeRef; N],
}

/// The 4-wide node.
pub type Bvh4Node = BvhNode<4>;

const _: () = assert!(std::mem::size_of::<BvhNode<4>>() == 128);
const _: () = assert!(std::mem::size_of::<BvhNode<8>>() == 256);
const _: () = assert!(std::mem::align_of::<BvhNode<4>>() == 64);

impl<const N: usize> Default for BvhNode<N> {
    fn default() -> Self {
        BvhNode {
            b: [
                [f32::INFINITY; N],
                [f32::INFINITY; N],
                [f32::INFINITY; N],
                [f32::NEG_INFINITY; N],
                [f32::NEG_INFINITY; N],
                [f32::NEG_INFINITY; N],
            ],
            child: [NodeRef::EMPTY; N],
        }
    }
}

impl<const N: usize> BvhNode<N> {
    /// Set slot `c` to reference `r` with box `bounds`.
    pub fn set_child(&mut self, c: usize, r: NodeRef, bounds: Aabb) {
        self.child[c] = r;
        for a in 0..3 {
            self.b[a][c] = bounds.min[a];
            self.b[a + 3][c] = bounds.max[a];
        }
    }

    /// Order the used slots by the surface area of their boxes, largest
    /// first (equal areas keep their order); unused slots stay last.
    ///
    /// The any-hit kernels visit children in slot order (they do not sort
    /// by distance), and the largest box is the likeliest to hold an
    /// occluder. Measured 2026-12-22 (AMD EPYC, AVX2, bvh8, fast test, 2
    /// threads, 7 passes, `--variant slots=index` interleaved in the same
    /// process): shadow rays single / packet, bunny 0.98 / 1.14, Sponza
    /// 1.02 / 1.00, dragon 1.06 / 1.07 against the binary tree's order;
    /// primary and diffuse within 1 % except bunny primary single 1.05;
    /// random packets 1.04-1.06 on the bunny and Sponza, 0.98-1.04 on the
    /// dragon. On by default ([`crate::accel::BuildOptions::area_slots`]).
    pub fn order_slots_by_area(&mut self) {
        let used = self.child.iter().take_while(|c| !c.is_empty()).count();
        let area = |c: usize| self.child_bounds(c).half_area();
        let mut idx: [usize; N] = std::array::from_fn(|c| c);
        idx[..used].sort_by(|&a, &b| area(b).total_cmp(&area(a)).then(a.cmp(&b)));
        let old = *self;
        for (c, &k) in idx.iter().enumerate() {
            self.child[c] = old.child[k];
            for r in 0..6 {
                self.b[r][c] = old.b[r][k];
            }
        }
    }

    /// The box of slot `c` (the empty box for an unused slot).
    pub fn child_bounds(&self, c: usize) -> Aabb {
        Aabb::new(
            Vec3::new(self.b[0][c], self.b[1][c], self.b[2][c]),
            Vec3::new(self.b[3][c], self.b[4][c], self.b[5][c]),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Slots end up largest box first, equal areas in their old order,
    /// references and boxes moved together, unused slots last.
    #[test]
    fn slots_are_ordered_by_area() {
        let mut n = BvhNode::<8> {
            b: [
                [f32::INFINITY; 8],
                [f32::INFINITY; 8],
                [f32::INFINITY; 8],
                [f32::NEG_INFINITY; 8],
                [f32::NEG_INFINITY; 8],
                [f32::NEG_INFINITY; 8],
            ],
            child: [NodeRef::EMPTY; 8],
        };
        // sides 1, 3, 2, 3, 0.5 (two equal): expected order 1, 3, 2, 0, 4
        for (c, side) in [1.0f32, 3.0, 2.0, 3.0, 0.5].into_iter().enumerate() {
            let lo = Vec3::splat(c as f32 * 10.0);
            n.set_child(
                c,
                NodeRef::leaf(c, 1),
                Aabb::new(lo, lo + Vec3::splat(side)),
            );
        }
        let before = n;
        n.order_slots_by_area();
        let order: Vec<usize> = (0..5).map(|c| n.child[c].first_block()).collect();
        assert_eq!(order, [1, 3, 2, 0, 4]);
        for (c, &k) in order.iter().enumerate() {
            assert_eq!(n.child_bounds(c), before.child_bounds(k));
        }
        for c in 5..8 {
            assert!(n.child[c].is_empty());
            assert_eq!(n.child_bounds(c), before.child_bounds(c));
        }
    }
}
