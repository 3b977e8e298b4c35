//! Single-ray traversal of the kd-tree, front to back: one body for
//! closest-hit and any-hit (`const ANY_HIT`), with or without the stack
//! mailbox (`const MB`: its size, 0 for none).
//!
//! Kept apart: the node step (the plane's `t`, widened outward, splits the
//! ray's interval; the child on the ray's side of the plane first), the
//! stack (the other child with its interval; a popped entry is skipped when
//! the closest hit lies before it), and the leaf (the scalar triangle test
//! on each listed triangle not in the mailbox).

use super::{KdTree, MAX_KD_DEPTH};
use crate::accel::mailbox::{Mailbox, fmax, fmin, widen};
use crate::geometry::TriangleTest;
use crate::math::packet::{LANES, Packet8};
use crate::math::{Hit, Ray};
use crate::trace::Intersector;
use std::mem::MaybeUninit;

/// The mailbox size the kernels use when mailboxing is on.
pub(crate) const KD_MAILBOX: usize = 16;

impl<T: TriangleTest> Intersector for KdTree<T> {
    type Test = T;

    #[inline]
    fn trace1<const ANY_HIT: bool>(&self, ray: &Ray) -> Hit {
        if !ray.is_valid() {
            return Hit::MISS;
        }
        let r = T::setup(ray);
        let Some((t0, t1)) = self.bounds.intersect(r.org, r.inv_dir, r.tmin, r.tmax) else {
            return Hit::MISS;
        };
        let mut best = Hit::MISS;
        if self.mailbox {
            self.traverse1::<ANY_HIT, KD_MAILBOX>(0, t0, t1, &r, &mut best);
        } else {
            self.traverse1::<ANY_HIT, 0>(0, t0, t1, &r, &mut best);
        }
        best
    }

    #[inline]
    fn trace8<const ANY_HIT: bool>(&self, p: &Packet8, hits: &mut [Hit; LANES]) {
        self.trace8::<ANY_HIT>(p, hits, self.single_below);
    }
}

impl<T: TriangleTest> KdTree<T> {
    /// The single-ray kernel from node `start` over the ray interval
    /// `[tnear, tfar]`, keeping the closest hit in `best` (which may hold a
    /// hit already: its `t` bounds the search). The packet kernel calls it
    /// for its last few active lanes.
    #[inline(always)]
    pub(crate) fn traverse1<const ANY_HIT: bool, const MB: usize>(
        &self,
        start: u32,
        tnear: f32,
        tfar: f32,
        r: &T::Ray1,
        best: &mut Hit,
    ) {
        let mut tmax = if best.is_hit() { best.t } else { r.tmax };
        let mut mb = Mailbox::<MB>::new();
        let mut stack = [const { MaybeUninit::<(u32, f32, f32)>::uninit() }; MAX_KD_DEPTH];
        let mut sp = 0usize;
        let (mut node, mut tn, mut tf) = (start, tnear, tfar);
        loop {
            let nd = self.nodes[node as usize];
            if !nd.is_leaf() {
                // -- inner node: split [tn, tf] at the plane
                let a = nd.axis();
                let (lo, hi) = widen((nd.split() - r.org[a]) * r.inv_dir[a]);
                let hi1 = fmin(hi, tf);
                let lo2 = fmax(lo, tn);
                let (first, second) = if r.octant[a] == 0 {
                    (node + 1, nd.above())
                } else {
                    (nd.above(), node + 1)
                };
                let (v1, v2) = (tn <= hi1, lo2 <= tf);
                if v1 {
                    if v2 {
                        stack[sp].write((second, lo2, tf));
                        sp += 1;
                    }
                    node = first;
                    tf = hi1;
                    continue;
                }
                if v2 {
                    node = second;
                    tn = lo2;
                    continue;
                }
            } else {
                // -- leaf: every listed triangle not tested yet
                let first = nd.first();
                for &id in &self.refs[first..first + nd.count()] {
                    if mb.seen(id) {
                        continue;
                    }
                    if let Some((t, u, v)) = T::intersect(r, self.tris[id as usize], tmax)
                        && best.closer(t, id)
                    {
                        *best = Hit { t, prim: id, u, v };
                        tmax = t;
                        if ANY_HIT {
                            return;
                        }
                    }
                }
            }
            // -- pop the next node that starts before the closest hit
            loop {
                if sp == 0 {
                    return;
                }
                sp -= 1;
                // SAFETY: entries below `sp` were written by the pushes above.
                let (n, lo, hi) = unsafe { stack[sp].assume_init() };
                if lo <= tmax {
                    node = n;
                    tn = lo;
                    tf = hi;
                    break;
                }
            }
        }
    }
}
