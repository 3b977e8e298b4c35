//! The binary BVH's two traversals, written once: one ray ([`traverse1`])
//! and eight rays ([`traverse8`]), each with the leaf test as a parameter
//! (a closure, monomorphised into the kernel: no `dyn`), as in madmann91/bvh's
//! `intersect<IsAnyHit, ..., LeafFn>`. The triangle kernel
//! ([`super::Bvh2Tracer`]) is these traversals with its leaves (the
//! renderer's sphere and box trees were too, until they moved into the
//! wide BVH as `render::tracer::ShapeTree`).
//!
//! The leaf owns the answer: the traversal only hands it a node's primitive
//! range and the current interval end(s), and learns back whether to stop.
//!
//! Measured (bunny, 2 threads, 512 x 512 sets, `--mode packet`, two
//! interleaved runs against the packet kernels these replace, 2-core Xeon
//! with AVX-512): the ordered packet traversal over mixed octants (the old
//! triangle kernel split each packet by octant) is 1.00x on primary, 0.92x
//! on shadow, 1.47x on diffuse and 1.00x on random rays; the renderer's
//! unordered sphere and box traversal renders scenes/whitted.toml at
//! 1.12-1.27x and scenes/card.toml at 0.97-1.04x the old speed (images bit
//! for bit the same). Dead end: picking each slab's near and far plane
//! once per node when the active lanes share an octant, instead of per lane
//! with a select: no gain (0.9-1.04x, within noise on all four sets).

use super::Bvh2Node;
use crate::accel::MAX_DEPTH;
use crate::math::aabb::IZE_FAR;
use crate::math::packet::{Packet8, hmax, hmin, lane_mask};
use glam::Vec3;
use wide::f32x8;

/// One ray through `nodes`, the nearer child first.
///
/// `leaf(first, count, tmax)` tests primitives `first .. first + count`
/// below `*tmax`, lowers `*tmax` to a closer hit, and returns `true` to end
/// the traversal (an any-hit query's first hit). With `ANY_HIT` the
/// children are not ordered. Popped nodes entered beyond `*tmax` are
/// skipped.
#[inline(always)]
pub fn traverse1<const ANY_HIT: bool>(
    nodes: &[Bvh2Node],
    org: Vec3,
    inv: Vec3,
    tmin: f32,
    tmax: f32,
    mut leaf: impl FnMut(u32, u32, &mut f32) -> bool,
) {
    let mut tmax = tmax;
    if nodes[0].bounds().intersect(org, inv, tmin, tmax).is_none() {
        return;
    }
    let mut stack = [(0u32, 0f32); 2 * MAX_DEPTH];
    let mut sp = 0;
    let mut cur = 0usize;
    loop {
        let n = &nodes[cur];
        if n.is_leaf() {
            // -- leaf: the caller's test
            if leaf(n.first, n.count, &mut tmax) {
                return;
            }
        } else {
            // -- interior: both children, the nearer first
            let a = n.first as usize;
            let ha = nodes[a].bounds().intersect(org, inv, tmin, tmax);
            let hb = nodes[a + 1].bounds().intersect(org, inv, tmin, tmax);
            match (ha, hb) {
                (Some(x), Some(y)) => {
                    let (near, far, tfar) = if ANY_HIT || x.0 <= y.0 {
                        (a, a + 1, y.0)
                    } else {
                        (a + 1, a, x.0)
                    };
                    stack[sp] = (far as u32, tfar);
                    sp += 1;
                    cur = near;
                    continue;
                }
                (Some(_), None) => {
                    cur = a;
                    continue;
                }
                (None, Some(_)) => {
                    cur = a + 1;
                    continue;
                }
                (None, None) => {}
            }
        }
        // -- pop the next node still in front of the closest hit
        loop {
            if sp == 0 {
                return;
            }
            sp -= 1;
            let (node, tn) = stack[sp];
            if tn <= tmax {
                cur = node as usize;
                break;
            }
        }
    }
}

/// Eight rays through `nodes`: the lanes of `active`, each below its lane of
/// `*tmax`.
///
/// A node is visited when some active lane's slab interval is not empty
/// (near and far planes chosen per lane by the sign of its inverse
/// direction, the far distance widened by Ize's factor, so every lane sees
/// exactly the box test of the single-ray traversal). With `ORDERED` (deep
/// trees: the triangle kernel) of two children the one with the smaller
/// entry distance goes first, and a popped node is skipped when it is
/// entered beyond every active lane's `tmax`; without (shallow trees of a
/// few dozen primitives: the renderer's spheres and boxes, where the
/// ordering costs more than it saves) the first child goes first and the
/// second is tested again, against the lanes and intervals left, when it
/// is popped.
/// `leaf(first, count, active, tmax)` tests primitives `first .. first +
/// count` against the lanes of `*active`, lowers their `tmax` lanes to
/// closer hits and, for an any-hit query, clears the lanes that are done;
/// the traversal ends when no lane is left.
#[inline(always)]
pub fn traverse8<const ANY_HIT: bool, const ORDERED: bool>(
    nodes: &[Bvh2Node],
    p: &Packet8,
    active: u32,
    tmax: &mut f32x8,
    mut leaf: impl FnMut(u32, u32, &mut u32, &mut f32x8),
) {
    let mut active = active;
    let near_is_max = p.neg.map(lane_mask);
    let far_scale = f32x8::splat(IZE_FAR);
    let inf = f32x8::splat(f32::INFINITY);
    let ninf = f32x8::splat(f32::NEG_INFINITY);
    // Whether some lane of `active` has a non-empty interval through node
    // `k`: with `ORDERED`, the smallest entry distance over those lanes.
    let test = |k: usize, active: u32, tmax: f32x8| -> Option<f32> {
        let n = &nodes[k];
        let mut tn = p.tmin;
        let mut tf = tmax;
        for (a, swap) in near_is_max.iter().enumerate() {
            let (lo, hi) = (f32x8::splat(n.min[a]), f32x8::splat(n.max[a]));
            let (near, far) = (swap.select(hi, lo), swap.select(lo, hi));
            tn = ((near - p.org[a]) * p.inv[a]).fast_max(tn);
            tf = ((far - p.org[a]) * p.inv[a] * far_scale).fast_min(tf);
        }
        let hit = tn.simd_le(tf) & lane_mask(active);
        if !hit.any() {
            None
        } else if ORDERED {
            Some(hmin(hit.select(tn, inf)))
        } else {
            Some(0.0)
        }
    };
    let Some(d0) = test(0, active, *tmax) else {
        return;
    };
    let mut stack = [(0u32, 0f32); 2 * MAX_DEPTH];
    stack[0] = (0, d0);
    let mut sp = 1;
    while sp > 0 {
        sp -= 1;
        let (k, d) = stack[sp];
        if ORDERED {
            if d > hmax(lane_mask(active).select(*tmax, ninf)) {
                continue;
            }
        } else if d.is_nan() && test(k as usize, active, *tmax).is_none() {
            // a deferred sibling that no lane reaches any more
            continue;
        }
        let n = &nodes[k as usize];
        if n.is_leaf() {
            // -- leaf: the caller's test
            leaf(n.first, n.count, &mut active, tmax);
            if ANY_HIT && active == 0 {
                return;
            }
            continue;
        }
        // -- interior: the children some lane enters, the nearer on top
        let a = n.first;
        match (
            test(a as usize, active, *tmax),
            test(a as usize + 1, active, *tmax),
        ) {
            (Some(da), Some(db)) => {
                let (near, far) = if !ORDERED {
                    // the second child waits, marked to be tested again
                    ((a, da), (a + 1, f32::NAN))
                } else if da <= db {
                    ((a, da), (a + 1, db))
                } else {
                    ((a + 1, db), (a, da))
                };
                stack[sp] = far;
                stack[sp + 1] = near;
                sp += 2;
            }
            (Some(da), None) => {
                stack[sp] = (a, da);
                sp += 1;
            }
            (None, Some(db)) => {
                stack[sp] = (a + 1, db);
                sp += 1;
            }
            (None, None) => {}
        }
    }
}
