//! Single-ray traversal of the wide BVH: one body for closest-hit and
//! any-hit (`const ANY_HIT`), and for every width `N` (the node test uses
//! the vector type [`Width`] picks for `N`).
//!
//! Kept apart, as in Embree's `bvh_traverser1`: the node test (N slab tests
//! at once, near planes chosen by the ray's octant, the far
//! distance widened by Ize's factor), the child order and stack (closest-hit:
//! nearest child next, the others pushed far to near with their entry
//! distance, popped entries behind the closest hit skipped; any-hit: no
//! ordering), and the leaf test (the triangle test's block form).

use super::{Bvh, NodeRef, STACK};
use crate::geometry::TriangleTest;
use crate::math::aabb::IZE_FAR;
use crate::math::simd::{Lanes, W, Width};
use crate::math::{Hit, Ray, TravRay};
use crate::trace::Intersector;
use std::mem::MaybeUninit;

/// The node test's per-ray constants.
pub(crate) struct NodeRay<V: Lanes> {
    org: [V; 3],
    inv: [V; 3],
    /// Row of `Bvh4Node::b` holding the near / far plane of each axis.
    near: [usize; 3],
    far: [usize; 3],
    tmin: V,
}

impl<V: Lanes> NodeRay<V> {
    #[inline]
    fn new(r: &TravRay) -> Self {
        let near = [0, 1, 2].map(|a| a + 3 * r.octant[a]);
        NodeRay {
            org: [r.org.x, r.org.y, r.org.z].map(V::splat),
            inv: [r.inv_dir.x, r.inv_dir.y, r.inv_dir.z].map(V::splat),
            near,
            far: [0, 1, 2].map(|a| a + 3 * (1 - r.octant[a])),
            tmin: V::splat(r.tmin),
        }
    }

    /// Entry distances of the children and the bitmask of those hit in
    /// `[tmin, tmax]`. `(plane - org) * inv` (not an FMA with `org * inv`,
    /// which gives `inf - inf` for parallel rays); a NaN from `0 * inf` (the
    /// origin on a plane of a parallel ray) is dropped by `max`/`min`'s
    /// operand order, so the ray counts as inside that slab.
    #[inline(always)]
    fn test<const N: usize>(&self, b: &[[f32; N]; 6], tmax: f32) -> (u32, V) {
        let mut tn = self.tmin;
        let mut tf = V::splat(tmax);
        for a in 0..3 {
            let n = (V::load(&b[self.near[a]]) - self.org[a]) * self.inv[a];
            let f = (V::load(&b[self.far[a]]) - self.org[a]) * self.inv[a] * V::splat(IZE_FAR);
            // maxps/minps return the second operand when either is NaN.
            tn = n.fast_max(tn);
            tf = f.fast_min(tf);
        }
        (tn.le_bits(tf), tn)
    }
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
}

impl<T: TriangleTest, const N: usize> Bvh<T, N>
where
    W<N>: Width,
{
    /// The single-ray kernel from node `start`, keeping the closest hit in
    /// `best` (which may hold a hit already: its `t` bounds the search).
    /// Packet kernels call it for their last few active lanes.
    #[inline(always)]
    pub(crate) fn traverse1<const ANY_HIT: bool>(
        &self,
        start: NodeRef,
        r: &T::Ray1,
        best: &mut Hit,
    ) {
        let nr = NodeRay::<<W<N> as Width>::V>::new(r);
        let mut tmax = if best.is_hit() { best.t } else { r.tmax };
        // Not initialised: a 1.5 KB fill per ray is measurable.
        let mut stack = [const { MaybeUninit::<(NodeRef, f32)>::uninit() }; STACK];
        let mut sp = 0usize;
        let mut cur = start;
        loop {
            // -- descend inner nodes
            while cur.is_inner() {
                let node = &self.nodes[cur.index()];
                let (mut mask, tn) = nr.test(&node.b, tmax);
                if mask == 0 {
                    break;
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
            }
            // -- leaf
            if cur.is_leaf() {
                let first = cur.first_block();
                for blk in &self.blocks[first..first + cur.leaf_blocks()] {
                    if ANY_HIT {
                        let (mask, t, u, v) = T::intersect_block(r, blk, tmax);
                        if mask != 0 {
                            let i = mask.trailing_zeros() as usize;
                            *best = Hit {
                                t: t[i],
                                prim: T::block_ids(blk)[i],
                                u: u[i],
                                v: v[i],
                            };
                            return;
                        }
                    } else if let Some((t, prim, u, v)) = T::closest_in_block(r, blk, tmax)
                        && best.closer(t, prim)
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
