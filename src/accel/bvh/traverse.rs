//! Single-ray traversal of the wide BVH: one body for closest-hit and
//! any-hit (`const ANY_HIT`), and for every width `N` (the node test uses
//! the vector type [`Width`] picks for `N`).
//!
//! Kept apart, as in Embree's `bvh_traverser1`: the node test, the child
//! order and stack, and the leaf test (the triangle test's block form).
//!
//! - **Node test.** The robust form of Embree: `(bound - org) * rdir` with
//!   Ize's conservative factor folded into the far planes' inverse
//!   direction at setup (two operations per plane, where the first kernel
//!   took three), for both triangle tests. Embree's fused form for its
//!   default scenes, `bound * rdir - org * rdir` (one FMA per plane,
//!   `org * rdir` precomputed), is the variant `fma-nodes`: its rounding is
//!   not conservative, so a hit on a box face can be culled by one kernel
//!   and found by another (a ray in the plane of an axis-aligned quad grid,
//!   tests/suite/edges.rs section 2, got different answers from the stream and
//!   the single-ray kernels with it, once with the inverse direction
//!   clamped to ±1e18 as Embree's `rcp_safe` does); modes must agree bit
//!   for bit, so it stays a measured variant (figure in the README's
//!   kernel table).
//! - **Order.** Closest-hit: the children hit are sorted nearest first by
//!   insertion into a local array, the nearest visited next, the others
//!   pushed far to near; popped entries behind the closest hit are
//!   skipped. Any-hit: no ordering.
//! - **Prefetch** of the children hit (the node's cache lines, or a leaf's
//!   first block), as Embree does.
//! - **Leaf.** The triangle test's block form, run to its end.
//!
//! Measured (bunny, 512 x 512 sets, 2 threads, 15 interleaved passes;
//! Mrays/s of the variant over the kernel as it is, fast / watertight test;
//! `best` against itself gives 0.994-1.013, the noise; load average 1.7):
//! - the folded far factor pays: `legacy-nodes` 0.951-0.990 / 0.969-0.991;
//! - Embree's fused node test would gain 1-4 % (`fma-nodes` 1.010-1.043 /
//!   1.022-1.040) but is not conservative (see above): a variant;
//! - **dead end**: a branch-free sorting network over keys `(monotone bits
//!   of tnear & !7) | slot` (Embree's AVX-512 order) loses to the insertion
//!   sort on the closest-hit sets: `network-order` 0.960 / 0.979-0.993
//!   (shadow rays, which are not ordered: 0.998); kept as a variant;
//! - prefetch pays on random rays (`no-prefetch` 0.931 / 0.965) and costs
//!   1-3 % on coherent ones (1.002-1.013 / 1.016-1.028); kept for the
//!   incoherent sets, which are furthest behind Embree;
//! - **dead end**: the leaf's early exit when no lane of a block passes the
//!   edge tests loses 5-6 % on shadow and diffuse rays (`leaf-exit`
//!   0.941-0.948 / 0.944-0.951; the branch mispredicts where blocks are
//!   often partly hit) and gains at most 1.4 % elsewhere; the blocks run to
//!   their end (the barycentrics' divisions stay deferred), the exit is a
//!   variant.
//! - Fewer prefetches (session of 2026-12-17, bvh8, 512² sets, 9
//!   interleaved passes, CPU-seconds clock, load 4.3 from other builds):
//!   the first line only of each inner child (`prefetch-one`) 0.92-1.05
//!   (random 0.93 / 0.96: the node's other lines are needed); prefetch only
//!   where two or more children are hit (`prefetch-multi`) 0.96-1.11,
//!   within the noise of that run on every set but fast diffuse (1.11)
//!   and watertight diffuse (0.96): not taken, both kept as variants to
//!   measure on a quiet machine.
//!
//! - **dead end**: Embree's two-child path (two children hit: one compare,
//!   push the far one, no insertion into a local array), session of
//!   2026-12-17 (bunny, bvh8, fast, 1024² sets, 9 interleaved passes, two
//!   runs, no other work running): primary 0.987 / 0.992, shadow (not ordered, so
//!   the same code: the noise) 0.969 / 1.012, diffuse 0.986 / 1.032,
//!   random 1.087 / 0.942 against the general insertion. Removed.
//!
//! - **dead end**: prefetching a leaf child's whole first block (208
//!   bytes, up to 5 lines) instead of its first line, session of
//!   2026-12-22 (AMD EPYC, AVX2, 2 threads, 1024² sets, 7-9 interleaved
//!   passes, the old form as a variant in the same process, load 1.5):
//!   whole block over first line, primary / shadow / diffuse / random,
//!   bunny fast 1.04 / 0.99 / 1.01 / 1.02, watertight 0.97 / 1.01 / 1.01 /
//!   0.96; dragon fast 1.00 / 1.04 / 1.02 / 1.00, watertight 1.02 / 1.02 /
//!   1.00 / 1.06; crown fast 1.01 / 0.98 / 1.01 / 1.00, watertight 1.01 /
//!   0.97 / 1.00 / 1.06: within the noise, removed.
//!
//! [`Kernel1`] names the earlier form of each step, so that each can be
//! measured on its own against the kernel as it is (`strahl bench
//! --variant kernel=NAME`); the figures are in the README's kernel table.

use super::{Bvh, NodeRef, STACK};
use crate::geometry::{LeafTest, TriangleTest};
use crate::math::aabb::IZE_FAR;
use crate::math::simd::{Lanes, W, Width};
use crate::math::{Hit, Ray, TravRay};
use crate::trace::Intersector;
use std::mem::MaybeUninit;

/// The single-ray kernel as it is (`best`), or with one of its steps in
/// another form, to measure that step: `legacy-nodes` (the node test with
/// Ize's factor as a third multiply per far plane), `fma-nodes` (Embree's
/// fused, non-conservative node test), `network-order` (the children
/// sorted by a sorting network instead of by insertion), `no-prefetch`,
/// `leaf-exit` (the block test returns as soon as no lane passes the edge
/// tests), `prefetch-one`, `prefetch-multi` (fewer prefetches).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Kernel1 {
    /// Every step in its current form.
    #[default]
    Best,
    /// The node test of the first kernel.
    LegacyNodes,
    /// Embree's fused node test (not conservative).
    FmaNodes,
    /// Sorting-network child order.
    NetworkOrder,
    /// No prefetch of the children hit.
    NoPrefetch,
    /// Early exit in the leaf test.
    LeafExit,
    /// Prefetch only the first cache line of each inner child hit.
    PrefetchOne,
    /// Prefetch the children only where two or more are hit (a lone child
    /// is loaded next anyway).
    PrefetchMulti,
}

crate::named_enum!(Kernel1, "single-ray kernel variant", [
    Best => "best",
    LegacyNodes => "legacy-nodes",
    FmaNodes => "fma-nodes",
    NetworkOrder => "network-order",
    NoPrefetch => "no-prefetch",
    LeafExit => "leaf-exit",
    PrefetchOne => "prefetch-one",
    PrefetchMulti => "prefetch-multi",
]);

const BEST: u8 = 0;
const LEGACY_NODES: u8 = 1;
const NETWORK_ORDER: u8 = 2;
const NO_PREFETCH: u8 = 3;
const LEAF_EXIT: u8 = 4;
const FMA_NODES: u8 = 5;
const PREFETCH_ONE: u8 = 6;
const PREFETCH_MULTI: u8 = 7;

/// The node test's per-ray constants.
pub(crate) struct NodeRay<V: Lanes> {
    org: [V; 3],
    inv: [V; 3],
    /// `inv * IZE_FAR`: the conservative far planes' inverse direction.
    inv_far: [V; 3],
    /// `org * inv`, for the fused form.
    org_inv: [V; 3],
    /// Row of `Bvh4Node::b` holding the near / far plane of each axis.
    near: [usize; 3],
    far: [usize; 3],
    tmin: V,
}

impl<V: Lanes> NodeRay<V> {
    #[inline(always)]
    fn new(r: &TravRay) -> Self {
        // `& 1`: the octant bits are public fields; the node test reads
        // its rows unchecked and relies on them being 0 or 1.
        let oct = r.octant.map(|o| o & 1);
        let near = [0, 1, 2].map(|a| a + 3 * oct[a]);
        let inv = [r.inv_dir.x, r.inv_dir.y, r.inv_dir.z];
        let org = [r.org.x, r.org.y, r.org.z];
        NodeRay {
            org: org.map(V::splat),
            inv: inv.map(V::splat),
            inv_far: inv.map(|i| V::splat(i * IZE_FAR)),
            org_inv: [0, 1, 2].map(|a| V::splat(org[a] * inv[a])),
            near,
            far: [0, 1, 2].map(|a| a + 3 * (1 - oct[a])),
            tmin: V::splat(r.tmin),
        }
    }

    /// Entry distances of the children and the bitmask of those hit in
    /// `[tmin, tmax]`. A NaN from `0 * inf` (the origin on a plane of a
    /// parallel ray; in the fused form also `inf - inf`) is dropped by
    /// `max`/`min`'s operand order, so the ray counts as inside that slab.
    #[inline(always)]
    fn test<const N: usize, const K: u8>(&self, b: &[[f32; N]; 6], tmax: f32) -> (u32, V) {
        let mut tn = self.tmin;
        let mut tf = V::splat(tmax);
        for a in 0..3 {
            // SAFETY: `near` and `far` are `a + 3 * bit` with `a < 3` and a
            // bit masked to 0 or 1 in `NodeRay::new`, so below 6. Checked
            // indexing cost a compare and branch per plane (six per node).
            let (bn, bf) = unsafe {
                (
                    V::load(b.get_unchecked(self.near[a])),
                    V::load(b.get_unchecked(self.far[a])),
                )
            };
            let (n, f) = if K == LEGACY_NODES {
                (
                    (bn - self.org[a]) * self.inv[a],
                    (bf - self.org[a]) * self.inv[a] * V::splat(IZE_FAR),
                )
            } else if K == FMA_NODES {
                (
                    bn.fmsub(self.inv[a], self.org_inv[a]),
                    bf.fmsub(self.inv[a], self.org_inv[a]),
                )
            } else {
                (
                    (bn - self.org[a]) * self.inv[a],
                    (bf - self.org[a]) * self.inv_far[a],
                )
            };
            // maxps/minps return the second operand when either is NaN.
            tn = n.fast_max(tn);
            tf = f.fast_min(tf);
        }
        (tn.le_bits(tf), tn)
    }
}

/// An order key: the entry distance's bits made monotone as unsigned
/// integers (negative distances flipped), the low 3 bits replaced by the
/// slot, so that keys sort by distance, then slot.
#[inline(always)]
fn order_key(t: f32, slot: usize) -> u32 {
    (crate::math::ordered_bits(t) & !7) | slot as u32
}

/// Compare-exchange: `k[i] <= k[j]` afterwards.
#[inline(always)]
fn cx(k: &mut [u32], i: usize, j: usize) {
    let (a, b) = (k[i], k[j]);
    k[i] = a.min(b);
    k[j] = a.max(b);
}

/// Sort 4 or 8 keys with an optimal sorting network (5 and 19
/// compare-exchanges; branch-free).
#[inline(always)]
fn sort_keys<const N: usize>(k: &mut [u32; N]) {
    const NET4: [(usize, usize); 5] = [(0, 1), (2, 3), (0, 2), (1, 3), (1, 2)];
    const NET8: [(usize, usize); 19] = [
        (0, 2),
        (1, 3),
        (4, 6),
        (5, 7),
        (0, 4),
        (1, 5),
        (2, 6),
        (3, 7),
        (0, 1),
        (2, 3),
        (4, 5),
        (6, 7),
        (2, 4),
        (3, 5),
        (1, 4),
        (3, 6),
        (1, 2),
        (3, 4),
        (5, 6),
    ];
    let net: &[(usize, usize)] = if N == 4 { &NET4 } else { &NET8 };
    for &(i, j) in net {
        cx(k, i, j);
    }
}

/// Prefetch the cache lines at `p` (`lines` of 64 bytes) into all levels.
#[inline(always)]
fn prefetch<T>(p: *const T, lines: usize) {
    #[cfg(target_arch = "x86_64")]
    for l in 0..lines {
        // SAFETY: a prefetch never faults; `p` points into a live pool.
        unsafe {
            std::arch::x86_64::_mm_prefetch::<{ std::arch::x86_64::_MM_HINT_T0 }>(
                (p as *const i8).wrapping_add(64 * l),
            )
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = (p, lines);
}

impl<T: TriangleTest, const N: usize> Intersector for Bvh<T, N>
where
    W<N>: Width,
{
    type Test = T;

    #[inline]
    fn trace1<const ANY_HIT: bool>(&self, ray: &Ray) -> Hit {
        if !ray.is_valid() || self.root.is_empty() {
            return Hit::MISS;
        }
        let r = T::setup(ray);
        let mut best = Hit::MISS;
        self.traverse1::<ANY_HIT>(self.root, &r, &mut best);
        best
    }

    #[inline]
    fn trace8<const ANY_HIT: bool>(&self, p: &crate::math::packet::Packet8, hits: &mut [Hit; 8]) {
        self.trace8::<ANY_HIT>(p, hits, self.single_below);
    }

    #[inline]
    fn trace16<const ANY_HIT: bool>(
        &self,
        p: &crate::math::packet::Packet16,
        hits: &mut [Hit; 16],
    ) {
        self.trace16::<ANY_HIT>(p, hits, self.single_below);
    }

    fn has_packet16(&self) -> bool {
        true
    }

    fn traces_groups(&self) -> bool {
        self.kernelp == super::KernelP::Group
    }

    #[inline]
    fn trace_group<const ANY_HIT: bool>(
        &self,
        ps: &[crate::math::packet::Packet8; crate::trace::GROUP],
        hits: &mut [[Hit; 8]; crate::trace::GROUP],
    ) {
        self.trace_group::<ANY_HIT, { crate::trace::GROUP }>(ps, hits, self.single_below);
    }
}

impl<T: LeafTest, const N: usize> Bvh<T, N>
where
    W<N>: Width,
{
    /// The single-ray kernel from node `start`, keeping the closest hit in
    /// `best` (which may hold a hit already: its `t` bounds the search), in
    /// the tree's [`Kernel1`] variant. Packet kernels call it for their last
    /// few active lanes.
    #[inline(always)]
    pub(crate) fn traverse1<const ANY_HIT: bool>(
        &self,
        start: NodeRef,
        r: &T::Ray1,
        best: &mut Hit,
    ) {
        match self.kernel1 {
            Kernel1::Best => self.walk1::<ANY_HIT, BEST>(start, r, best),
            Kernel1::LegacyNodes => self.walk1::<ANY_HIT, LEGACY_NODES>(start, r, best),
            Kernel1::FmaNodes => self.walk1::<ANY_HIT, FMA_NODES>(start, r, best),
            Kernel1::NetworkOrder => self.walk1::<ANY_HIT, NETWORK_ORDER>(start, r, best),
            Kernel1::NoPrefetch => self.walk1::<ANY_HIT, NO_PREFETCH>(start, r, best),
            Kernel1::LeafExit => self.walk1::<ANY_HIT, LEAF_EXIT>(start, r, best),
            Kernel1::PrefetchOne => self.walk1::<ANY_HIT, PREFETCH_ONE>(start, r, best),
            Kernel1::PrefetchMulti => self.walk1::<ANY_HIT, PREFETCH_MULTI>(start, r, best),
        }
    }

    /// Out of line: [`Bvh::traverse1`] dispatches on the variant at run
    /// time, and inlined, every variant's body was compiled into each of its
    /// callers (the packet kernels' fallbacks held eight copies, 1.7 MB of
    /// the binary's 10, and the crate's compile time followed).
    #[inline(never)]
    fn walk1<const ANY_HIT: bool, const K: u8>(&self, start: NodeRef, r: &T::Ray1, best: &mut Hit) {
        let nr = NodeRay::<<W<N> as Width>::V>::new(r);
        let mut tmax = if best.is_hit() { best.t } else { r.tmax };
        // Not initialised: a 1.5 KB fill per ray is measurable.
        let mut stack = [const { MaybeUninit::<(NodeRef, f32)>::uninit() }; STACK];
        let mut sp = 0usize;
        let mut cur = start;
        let node_lines = std::mem::size_of::<super::BvhNode<N>>().div_ceil(64);
        loop {
            // -- descend inner nodes
            while cur.is_inner() {
                let node = &self.nodes[cur.index()];
                let (mut mask, tn) = nr.test::<N, K>(&node.b, tmax);
                if mask == 0 {
                    break;
                }
                if K != NO_PREFETCH && (K != PREFETCH_MULTI || mask & (mask - 1) != 0) {
                    let lines = if K == PREFETCH_ONE { 1 } else { node_lines };
                    let mut m = mask;
                    while m != 0 {
                        let c = node.child[m.trailing_zeros() as usize];
                        m &= m - 1;
                        if c.is_inner() {
                            prefetch(self.nodes.as_ptr().wrapping_add(c.index()), lines);
                        } else {
                            prefetch(self.blocks.as_ptr().wrapping_add(c.first_block()), 1);
                        }
                    }
                }
                let mut tn_a = [0f32; 8];
                tn.store(&mut tn_a);
                let tn = tn_a;
                let c0 = mask.trailing_zeros() as usize;
                mask &= mask - 1;
                if mask == 0 {
                    cur = node.child[c0];
                    continue;
                }
                if ANY_HIT {
                    // no ordering: push all but the first
                    cur = node.child[c0];
                    while mask != 0 {
                        let c = mask.trailing_zeros() as usize;
                        mask &= mask - 1;
                        stack[sp].write((node.child[c], tn[c]));
                        sp += 1;
                    }
                    continue;
                }
                if K != NETWORK_ORDER {
                    // closest-hit: order the 2..N hit children by entry distance
                    let mut hit = [(NodeRef::EMPTY, f32::INFINITY); N];
                    let mut k = 0;
                    hit[k] = (node.child[c0], tn[c0]);
                    k += 1;
                    while mask != 0 {
                        let c = mask.trailing_zeros() as usize;
                        mask &= mask - 1;
                        // insertion sort, nearest first
                        let mut j = k;
                        while j > 0 && hit[j - 1].1 > tn[c] {
                            hit[j] = hit[j - 1];
                            j -= 1;
                        }
                        hit[j] = (node.child[c], tn[c]);
                        k += 1;
                    }
                    for j in (1..k).rev() {
                        stack[sp].write(hit[j]);
                        sp += 1;
                    }
                    cur = hit[0].0;
                    continue;
                }
                // closest-hit: a sorting network over the keys of the hit children
                let all = mask | 1 << c0;
                let mut keys = [u32::MAX; N];
                for (c, k) in keys.iter_mut().enumerate() {
                    if all >> c & 1 != 0 {
                        *k = order_key(tn[c], c);
                    }
                }
                sort_keys(&mut keys);
                let k = all.count_ones() as usize;
                for j in (1..k).rev() {
                    let c = (keys[j] & 7) as usize;
                    stack[sp].write((node.child[c], tn[c]));
                    sp += 1;
                }
                cur = node.child[(keys[0] & 7) as usize];
            }
            // -- leaf
            if cur.is_leaf() {
                let first = cur.first_block();
                for blk in &self.blocks[first..first + cur.leaf_blocks()] {
                    if ANY_HIT {
                        let h = if K == LEAF_EXIT {
                            T::intersect_block::<true>(r, blk, tmax)
                        } else {
                            T::intersect_block::<false>(r, blk, tmax)
                        };
                        if h.mask != 0 {
                            let i = h.mask.trailing_zeros() as usize;
                            let (u, v) = h.uv(i);
                            *best = Hit {
                                t: h.t[i],
                                prim: T::block_ids(blk)[i],
                                u,
                                v,
                            };
                            return;
                        }
                    } else if let Some((t, prim, u, v)) = if K == LEAF_EXIT {
                        T::closest_in_block::<true>(r, blk, tmax)
                    } else {
                        T::closest_in_block::<false>(r, blk, tmax)
                    } && best.closer(t, prim)
                    {
                        *best = Hit { t, prim, u, v };
                        tmax = t;
                    }
                }
            }
            // -- pop the next node still in front of the closest hit
            loop {
                if sp == 0 {
                    return;
                }
                sp -= 1;
                // SAFETY: entries below `sp` were written by the pushes above.
                let (node, tn) = unsafe { stack[sp].assume_init() };
                if tn <= tmax {
                    cur = node;
                    break;
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The 0-1 principle: a comparator network sorts every input iff it
    /// sorts every 0-1 input.
    #[test]
    fn networks_sort() {
        for bits in 0u32..(1 << 8) {
            let mut k8: [u32; 8] = std::array::from_fn(|i| bits >> i & 1);
            sort_keys(&mut k8);
            assert!(k8.windows(2).all(|w| w[0] <= w[1]), "{bits:08b}");
            if bits < 16 {
                let mut k4: [u32; 4] = std::array::from_fn(|i| bits >> i & 1);
                sort_keys(&mut k4);
                assert!(k4.windows(2).all(|w| w[0] <= w[1]), "{bits:04b}");
            }
        }
    }

    #[test]
    fn keys_order_by_distance_then_slot() {
        let ts = [
            -3.0f32,
            -0.5,
            -0.0,
            0.0,
            1e-30,
            0.25,
            7.5,
            1e30,
            f32::INFINITY,
        ];
        for w in ts.windows(2) {
            // distinct beyond the low 3 bits, in order
            if w[0] != w[1] {
                assert!(order_key(w[0], 7) < order_key(w[1], 0), "{w:?}");
            }
        }
        assert!(order_key(1.0, 2) < order_key(1.0, 3));
    }
}
