//! The 8-wide packet kernel of the kd-tree (Wald's packet traversal,
//! "Realtime Ray Tracing and Interactive Global Illumination", 2004, §7):
//! one body for closest-hit and any-hit.
//!
//! - Node step: the plane's `t` for the 8 rays at once (`f32x8`); lanes of
//!   one octant agree on which child is near, so the packet descends as one
//!   and each lane keeps its own interval and its own active bit. The
//!   arithmetic is the single-ray kernel's, lane for lane (`minps`/`maxps`
//!   semantics on both sides), so every lane visits exactly the leaves its
//!   single ray visits, in the same order, and the answers are identical.
//! - Stack: the far child with the lanes that enter it and their intervals;
//!   a popped entry keeps only the lanes whose closest hit lies beyond its
//!   start.
//! - Leaf: each listed triangle against the active lanes 8 at a time, the
//!   test's packet form over the triangle's lane of the tree's blocks
//!   (`KdTree::blocks`, in number order: loads, no per-lane scalar test;
//!   the same arithmetic as the scalar test, hence bit-identical answers);
//!   the packet mailbox remembers which lanes tested a triangle.
//! - Policy: inactive lanes are never written; any-hit lanes retire at
//!   their first hit; below `single_below` active lanes the rest of a
//!   subtree is traced one ray at a time.

use super::KdTree;
use super::MAX_KD_DEPTH;
use super::traverse::KD_MAILBOX;
use crate::accel::mailbox::{T_DOWN, T_UP};
use crate::geometry::TriangleTest;
use crate::math::Hit;
use crate::math::packet::{LANES, Packet8};
use std::mem::MaybeUninit;
use wide::f32x8;

/// The packet's mailbox: per slot a triangle and the lanes that tested it.
struct PacketMailbox<const N: usize> {
    slots: [(u32, u32); N],
}

impl<const N: usize> PacketMailbox<N> {
    #[inline(always)]
    fn new() -> Self {
        PacketMailbox {
            slots: [(u32::MAX, 0); N],
        }
    }

    /// The lanes of `lanes` that have not tested `id` yet; records them.
    #[inline(always)]
    fn todo(&mut self, id: u32, lanes: u32) -> u32 {
        if N == 0 {
            return lanes;
        }
        let s = &mut self.slots[id as usize & (N - 1)];
        if s.0 == id {
            let t = lanes & !s.1;
            s.1 |= lanes;
            t
        } else {
            *s = (id, lanes);
            lanes
        }
    }
}

/// A stack entry: node, lanes, their intervals.
type Entry = (u32, u32, f32x8, f32x8);

impl<T: TriangleTest> KdTree<T> {
    /// Trace a packet: `hits[l]` receives lane `l`'s answer for every valid
    /// lane; other lanes of `hits` are left as they are.
    pub fn trace8<const ANY_HIT: bool>(
        &self,
        p: &Packet8,
        hits: &mut [Hit; LANES],
        single_below: u32,
    ) {
        for (l, h) in hits.iter_mut().enumerate() {
            if p.valid >> l & 1 != 0 {
                *h = Hit::MISS;
            }
        }
        if p.valid == 0 {
            return;
        }
        // The single-ray setups of the lanes, read from the packet's own
        // (no division): the root interval and the single-ray fallback.
        let trav: [T::Ray1; LANES] = std::array::from_fn(|l| T::setup_lane(p, l));
        for (octant, lanes) in p.octant_groups(p.valid) {
            if self.mailbox {
                self.trace8_octant::<ANY_HIT, KD_MAILBOX>(
                    p,
                    &trav,
                    octant,
                    lanes,
                    hits,
                    single_below,
                );
            } else {
                self.trace8_octant::<ANY_HIT, 0>(p, &trav, octant, lanes, hits, single_below);
            }
        }
    }

    fn trace8_octant<const ANY_HIT: bool, const MB: usize>(
        &self,
        p: &Packet8,
        trav: &[T::Ray1; LANES],
        octant: u8,
        lanes: u32,
        hits: &mut [Hit; LANES],
        single_below: u32,
    ) {
        // -- the root interval of each lane, by the single-ray slab test
        let mut tn = [0f32; LANES];
        let mut tf = [0f32; LANES];
        let mut mask = 0u32;
        let mut m = lanes;
        while m != 0 {
            let l = m.trailing_zeros() as usize;
            m &= m - 1;
            let r = &trav[l];
            if let Some((a, b)) = self.bounds.intersect(r.org, r.inv_dir, r.tmin, r.tmax) {
                tn[l] = a;
                tf[l] = b;
                mask |= 1 << l;
            }
        }
        if mask == 0 {
            return;
        }
        let live = mask;
        let mut tnear = f32x8::new(tn);
        let mut tfar = f32x8::new(tf);
        let mut tmax = p.tmax;
        let mut done = 0u32;
        let (up, down, zero) = (f32x8::splat(T_UP), f32x8::splat(T_DOWN), f32x8::ZERO);
        let mut mb = PacketMailbox::<MB>::new();
        let mut stack = [const { MaybeUninit::<Entry>::uninit() }; MAX_KD_DEPTH];
        let mut sp = 0usize;
        let mut node = 0u32;
        loop {
            let nd = self.nodes[node as usize];
            if !nd.is_leaf() {
                if mask.count_ones() < single_below {
                    // -- few lanes left: the rest of this subtree one ray at a time
                    let (tn, tf) = (tnear.to_array(), tfar.to_array());
                    let mut m = mask;
                    while m != 0 {
                        let l = m.trailing_zeros() as usize;
                        m &= m - 1;
                        self.traverse1::<ANY_HIT, MB>(node, tn[l], tf[l], &trav[l], &mut hits[l]);
                        if hits[l].is_hit() {
                            tmax.as_mut_array()[l] = hits[l].t;
                            if ANY_HIT {
                                done |= 1 << l;
                            }
                        }
                    }
                } else {
                    // -- inner node: split every lane's interval at the plane
                    let a = nd.axis();
                    let ts = (f32x8::splat(nd.split()) - p.org[a]) * p.inv[a];
                    let pos = ts.simd_ge(zero);
                    let (t_up, t_down) = (ts * up, ts * down);
                    let hi = pos.select(t_up, t_down);
                    let lo = pos.select(t_down, t_up);
                    let hi1 = hi.fast_min(tfar);
                    let lo2 = lo.fast_max(tnear);
                    let m1 = mask & tnear.simd_le(hi1).to_bitmask();
                    let m2 = mask & lo2.simd_le(tfar).to_bitmask();
                    let (first, second) = if (octant >> a) & 1 == 0 {
                        (node + 1, nd.above())
                    } else {
                        (nd.above(), node + 1)
                    };
                    if m1 != 0 {
                        if m2 != 0 {
                            stack[sp].write((second, m2, lo2, tfar));
                            sp += 1;
                        }
                        node = first;
                        mask = m1;
                        tfar = hi1;
                        continue;
                    }
                    if m2 != 0 {
                        node = second;
                        mask = m2;
                        tnear = lo2;
                        continue;
                    }
                }
            } else {
                // -- leaf: each listed triangle against the active lanes
                let first = nd.first();
                for &id in &self.refs[first..first + nd.count()] {
                    let mut m = mb.todo(id, mask);
                    if m == 0 {
                        continue;
                    }
                    let (hit, t, u, v) =
                        T::intersect_p(p, &self.blocks[id as usize / 4], id as usize % 4, tmax, m);
                    m = hit;
                    while m != 0 {
                        let l = m.trailing_zeros() as usize;
                        m &= m - 1;
                        let t = t.as_array()[l];
                        if hits[l].closer(t, id) {
                            let (u, v) = (u.as_array()[l], v.as_array()[l]);
                            hits[l] = Hit { t, prim: id, u, v };
                            tmax.as_mut_array()[l] = t;
                            if ANY_HIT {
                                done |= 1 << l;
                                mask &= !(1 << l);
                            }
                        }
                    }
                    if ANY_HIT && mask == 0 {
                        break;
                    }
                }
                if ANY_HIT && live & !done == 0 {
                    return;
                }
            }
            // -- pop the next node some lane enters before its closest hit
            loop {
                if sp == 0 {
                    return;
                }
                sp -= 1;
                // SAFETY: entries below `sp` were written by the pushes above.
                let (n, m, lo, hi) = unsafe { stack[sp].assume_init() };
                let m = m & lo.simd_le(tmax).to_bitmask() & !done;
                if m != 0 {
                    node = n;
                    mask = m;
                    tnear = lo;
                    tfar = hi;
                    break;
                }
            }
        }
    }
}
