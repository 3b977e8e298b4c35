//! The 8-wide packet kernel over the wide BVH: one body for closest-hit
//! and any-hit (`const ANY_HIT`) and every node width `N`.
//!
//! - Node test: each of the N child boxes against the 8 rays (`f32x8`), with
//!   the near planes of the packet's common octant; a child is visited when
//!   any active ray hits it. Packets whose lanes differ in octant are traced
//!   once per octant group, the other lanes masked off.
//! - Order and stack: children visited nearest first by the smallest entry
//!   distance over the rays that hit them; a popped entry is skipped when no
//!   active ray's closest hit lies beyond it.
//! - Leaf: each triangle of a block against the active rays
//!   ([`TriangleTest::intersect8`], bit-identical to the single-ray test).
//! - Policy: inactive lanes are never written; the any-hit kernel retires a
//!   lane at its first hit and returns when none is left; when fewer than
//!   `single_below` lanes remain active, the rest of the subtree is traced
//!   one ray at a time with the single-ray kernel (Embree's hybrid
//!   traversal switches the same way).

use super::{Bvh, NodeRef, STACK};
use crate::geometry::TriangleTest;
use crate::geometry::triangle::NO_PRIM;
use crate::math::Hit;
use crate::math::aabb::IZE_FAR;
use crate::math::packet::{LANES, Packet8, hmax, hmin, lane_mask};
use crate::math::simd::{Lanes, W, Width};
use std::mem::MaybeUninit;
use wide::f32x8;

/// The default switch to single rays: fewer active lanes than this. Measured
/// on the standard sets (see the README's packet table).
pub const SINGLE_BELOW: u32 = 3;

impl<T: TriangleTest, const N: usize> Bvh<T, N>
where
    W<N>: Width,
{
    /// Trace a packet: `hits[l]` receives lane `l`'s answer for every valid
    /// lane; other lanes of `hits` are left as they are.
    pub fn trace8<const ANY_HIT: bool>(
        &self,
        p: &Packet8,
        hits: &mut [Hit; LANES],
        single_below: u32,
    ) {
        if self.root.is_empty() {
            return;
        }
        for (l, h) in hits.iter_mut().enumerate() {
            if p.valid >> l & 1 != 0 {
                *h = Hit::MISS;
            }
        }
        for (octant, lanes) in p.octant_groups(p.valid) {
            self.trace8_octant::<ANY_HIT>(p, octant, lanes, hits, single_below);
        }
    }

    fn trace8_octant<const ANY_HIT: bool>(
        &self,
        p: &Packet8,
        octant: u8,
        lanes: u32,
        hits: &mut [Hit; LANES],
        single_below: u32,
    ) {
        let oct = [0, 1, 2].map(|a| ((octant >> a) & 1) as usize);
        let near = [0, 1, 2].map(|a| a + 3 * oct[a]);
        let far = [0, 1, 2].map(|a| a + 3 * (1 - oct[a]));
        let ize = f32x8::splat(IZE_FAR);
        let mut active = lanes;
        let mut active_v = lane_mask(active);
        let inf = f32x8::splat(f32::INFINITY);
        let ninf = f32x8::splat(f32::NEG_INFINITY);
        let mut tmax = p.tmax;
        // -- the packet's interval bounds (origin and inverse direction per
        // axis, over the active lanes) for the whole-packet early-out below;
        // off when an inverse direction is infinite (a zero component).
        let lo = |v: f32x8| hmin(active_v.select(v, inf));
        let hi = |v: f32x8| hmax(active_v.select(v, ninf));
        let o_lo = [0, 1, 2].map(|a| lo(p.org[a]));
        let o_hi = [0, 1, 2].map(|a| hi(p.org[a]));
        let i_lo = [0, 1, 2].map(|a| lo(p.inv[a]));
        let i_hi = [0, 1, 2].map(|a| hi(p.inv[a]));
        let interval =
            self.packet_interval && (0..3).all(|a| i_lo[a].is_finite() && i_hi[a].is_finite());
        let tmin_lo = lo(p.tmin);
        let mut reach = hi(tmax);
        let mut stack = [const { MaybeUninit::<(NodeRef, f32)>::uninit() }; STACK];
        let mut sp = 0usize;
        let mut cur = self.root;
        loop {
            // -- descend inner nodes
            while cur.is_inner() {
                if active.count_ones() < single_below {
                    // -- few lanes left: the rest of this subtree one ray at a time
                    let mut m = active;
                    while m != 0 {
                        let l = m.trailing_zeros() as usize;
                        m &= m - 1;
                        self.traverse1::<ANY_HIT>(cur, &T::setup(&p.ray(l)), &mut hits[l]);
                        if hits[l].is_hit() {
                            tmax.as_mut_array()[l] = hits[l].t;
                            if ANY_HIT {
                                active &= !(1 << l);
                            }
                        }
                    }
                    active_v = lane_mask(active);
                    cur = NodeRef::EMPTY;
                    break;
                }
                let node = &self.nodes[cur.index()];
                let mut kids = [(NodeRef::EMPTY, f32::INFINITY); N];
                let mut k = 0;
                // -- whole-packet early-out: interval arithmetic over the
                // packet's origins and inverse directions bounds every lane's
                // entry distance from below and exit distance from above
                // (rounding is monotone, so the bounds hold in f32 too).
                let mut cand = (1u32 << N) - 1;
                if interval {
                    type V<const N: usize> = <W<N> as Width>::V;
                    let mut tn4 = V::<N>::splat(tmin_lo);
                    let mut tf4 = V::<N>::splat(reach);
                    for a in 0..3 {
                        let (il, ih) = (V::<N>::splat(i_lo[a]), V::<N>::splat(i_hi[a]));
                        let (ol, oh) = (V::<N>::splat(o_lo[a]), V::<N>::splat(o_hi[a]));
                        let n = V::<N>::load(&node.b[near[a]]);
                        let f = V::<N>::load(&node.b[far[a]]);
                        let (d0, d1) = (n - oh, n - ol);
                        let nlo = (d0 * il)
                            .fast_min(d0 * ih)
                            .fast_min((d1 * il).fast_min(d1 * ih));
                        let (e0, e1) = (f - oh, f - ol);
                        let fhi = (e0 * il)
                            .fast_max(e0 * ih)
                            .fast_max((e1 * il).fast_max(e1 * ih));
                        tn4 = tn4.fast_max(nlo);
                        tf4 = tf4.fast_min(fhi.fast_max(fhi * V::<N>::splat(IZE_FAR)));
                    }
                    cand = tn4.le_bits(tf4);
                    if cand == 0 {
                        break;
                    }
                }
                while cand != 0 {
                    let c = cand.trailing_zeros() as usize;
                    cand &= cand - 1;
                    let mut tn = p.tmin;
                    let mut tf = tmax;
                    for a in 0..3 {
                        let n = (f32x8::splat(node.b[near[a]][c]) - p.org[a]) * p.inv[a];
                        let f = (f32x8::splat(node.b[far[a]][c]) - p.org[a]) * p.inv[a] * ize;
                        tn = n.fast_max(tn);
                        tf = f.fast_min(tf);
                    }
                    let hm = tn.simd_le(tf) & active_v;
                    if hm.any() {
                        let d = if ANY_HIT {
                            0.0
                        } else {
                            hmin(hm.select(tn, inf))
                        };
                        // insertion by distance, nearest first
                        let mut j = k;
                        while !ANY_HIT && j > 0 && kids[j - 1].1 > d {
                            kids[j] = kids[j - 1];
                            j -= 1;
                        }
                        kids[j] = (node.child[c], if ANY_HIT { f32::NEG_INFINITY } else { d });
                        k += 1;
                    }
                }
                if k == 0 {
                    break;
                }
                for j in (1..k).rev() {
                    stack[sp].write(kids[j]);
                    sp += 1;
                }
                cur = kids[0].0;
            }
            // -- leaf: each triangle against the active rays
            if cur.is_leaf() {
                let first = cur.first_block();
                for blk in &self.blocks[first..first + cur.leaf_blocks()] {
                    let ids = T::block_ids(blk);
                    for (i, &id) in ids.iter().enumerate() {
                        if id == NO_PRIM {
                            break;
                        }
                        let (mut m, t, u, v) = T::intersect8(p, blk, i, tmax, active);
                        while m != 0 {
                            let l = m.trailing_zeros() as usize;
                            m &= m - 1;
                            let (t, u, v) = (t.as_array()[l], u.as_array()[l], v.as_array()[l]);
                            if ANY_HIT {
                                hits[l] = Hit { t, prim: id, u, v };
                                active &= !(1 << l);
                            } else if hits[l].closer(t, id) {
                                hits[l] = Hit { t, prim: id, u, v };
                                tmax.as_mut_array()[l] = t;
                            }
                        }
                    }
                    if ANY_HIT {
                        if active == 0 {
                            return;
                        }
                        active_v = lane_mask(active);
                    }
                }
            }
            if ANY_HIT && active == 0 {
                return;
            }
            // -- pop the next node some active ray may still hit in front of its closest hit
            reach = hmax(active_v.select(tmax, ninf));
            loop {
                if sp == 0 {
                    return;
                }
                sp -= 1;
                // SAFETY: entries below `sp` were written by the pushes above.
                let (node, d) = unsafe { stack[sp].assume_init() };
                if d <= reach {
                    cur = node;
                    break;
                }
            }
        }
    }
}
