//! The O(N log N) SAH kd-tree build of Wald and Havran (2006).
//!
//! Events: per axis, a triangle's (clipped) bounds give a start and an end
//! event, or one planar event when they are flat on that axis; each axis's
//! list is sorted once by (position, kind: end < planar < start, triangle).
//! A node sweeps its three lists, keeping for every candidate plane the
//! counts left, planar and right, and takes the plane of least
//! `λ (C_t + C_i (P_L n_L + P_R n_R))` (`λ = 1 - bonus` when a side is
//! empty), with the planar triangles on the cheaper side. Triangles are then
//! classified in one pass over the winning axis's events; the lists of
//! triangles on one side only are split keeping their order, and only the
//! straddling ones are clipped to both child boxes, their new events sorted
//! (few: O(√N) for a typical plane) and merged into the children's lists.

use super::{KdNode, KdOptions, MAX_KD_INDEX};
use crate::accel::clip::clip_bounds;
use crate::accel::clip::finite;
use crate::math::Aabb;
use glam::Vec3;
use std::cmp::Ordering;

const END: u8 = 0;
const PLANAR: u8 = 1;
const START: u8 = 2;

/// A split event on one axis.
#[derive(Clone, Copy, Debug)]
struct Event {
    pos: f32,
    kind: u8,
    tri: u32,
}

#[inline]
fn order(a: &Event, b: &Event) -> Ordering {
    a.pos
        .total_cmp(&b.pos)
        .then(a.kind.cmp(&b.kind))
        .then(a.tri.cmp(&b.tri))
}

type Events = [Vec<Event>; 3];

/// Push the events of a triangle with (clipped) bounds `b`. `-0.0` becomes
/// `+0.0`, so that equal positions sort together.
fn push_events(ev: &mut Events, b: &Aabb, tri: u32) {
    for (a, list) in ev.iter_mut().enumerate() {
        let (lo, hi) = (b.min[a] + 0.0, b.max[a] + 0.0);
        if lo == hi {
            list.push(Event {
                pos: lo,
                kind: PLANAR,
                tri,
            });
        } else {
            list.push(Event {
                pos: lo,
                kind: START,
                tri,
            });
            list.push(Event {
                pos: hi,
                kind: END,
                tri,
            });
        }
    }
}

/// The events of `ev` whose triangle is on `side`, merged with `new` (both
/// sorted by [`order`]) into one sorted list of capacity `cap`.
fn split_merge(ev: &[Event], sides: &[u8], side: u8, new: &[Event], cap: usize) -> Vec<Event> {
    let mut out = Vec::with_capacity(cap);
    let mut j = 0;
    for e in ev {
        if sides[e.tri as usize] != side {
            continue;
        }
        while j < new.len() && order(&new[j], e) == Ordering::Less {
            out.push(new[j]);
            j += 1;
        }
        out.push(*e);
    }
    out.extend_from_slice(&new[j..]);
    out
}

/// The build's output.
pub(crate) struct Built {
    pub nodes: Vec<KdNode>,
    pub refs: Vec<u32>,
    pub bounds: Aabb,
    pub max_depth: usize,
    pub sah: f32,
}

/// The winning plane of a node.
#[derive(Clone, Copy, Debug)]
struct Split {
    cost: f32,
    axis: usize,
    pos: f32,
    planar_left: bool,
    /// Triangles on each side, straddlers counted on both.
    n_left: usize,
    n_right: usize,
}

const SIDE_BOTH: u8 = 0;
const SIDE_LEFT: u8 = 1;
const SIDE_RIGHT: u8 = 2;

/// The most list entries a build makes: `REF_FACTOR` times the triangle
/// count, plus a little. Each node gets a share of it (its parent's, in
/// proportion to the children's triangle counts) and becomes a leaf rather
/// than exceed it: bounded memory on adversarial input, decided locally,
/// so that the parallel build is deterministic. Ordinary meshes stay far
/// below (the bunny: 5.2).
const REF_FACTOR: usize = 16;

/// Subtrees of at least this many triangles, above [`PAR_DEPTH`], are built
/// in parallel (rayon's `join`); each parallel branch needs its own
/// per-triangle scratch array, so the depth is small.
const PAR_MIN: usize = 4096;
const PAR_DEPTH: usize = 3;

/// The build's constants.
struct Params<'a> {
    tris: &'a [[Vec3; 3]],
    kt: f32,
    ki: f32,
    lambda: f32,
    min_leaf: usize,
    max_depth: usize,
    root_area: f64,
}

/// A subtree: nodes (its root first, indices local to it) and lists.
#[derive(Default)]
struct Out {
    nodes: Vec<KdNode>,
    refs: Vec<u32>,
    sah: f64,
}

impl Out {
    fn push_node(&mut self, node: KdNode) -> crate::Result<usize> {
        if self.nodes.len() >= MAX_KD_INDEX {
            return Err(too_many("nodes"));
        }
        self.nodes.push(node);
        Ok(self.nodes.len() - 1)
    }

    /// Append a subtree built on its own, moving its indices.
    fn append(&mut self, sub: Out) -> crate::Result<()> {
        let (no, ro) = (self.nodes.len(), self.refs.len());
        if no + sub.nodes.len() > MAX_KD_INDEX {
            return Err(too_many("nodes"));
        }
        if ro + sub.refs.len() > MAX_KD_INDEX {
            return Err(too_many("list entries"));
        }
        self.nodes.extend(sub.nodes.iter().map(|n| {
            if n.is_leaf() {
                KdNode::leaf((n.first() + ro) as u32, n.count() as u32)
            } else {
                KdNode::inner(n.axis(), n.split(), n.above() + no as u32)
            }
        }));
        self.refs.extend_from_slice(&sub.refs);
        self.sah += sub.sah;
        Ok(())
    }
}

fn too_many(what: &str) -> crate::Error {
    crate::Error::invalid(format!(
        "the kd-tree would have more than {MAX_KD_INDEX} {what}"
    ))
}

/// Build over `tris` (the mesh's triangles, by number).
pub(crate) fn build(tris: &[[Vec3; 3]], opts: &KdOptions) -> crate::Result<Built> {
    let mut ev: Events = Default::default();
    let mut bounds = Aabb::EMPTY;
    let mut n = 0;
    for (i, t) in tris.iter().enumerate() {
        if !finite(t) {
            continue;
        }
        let b = Aabb::from_points(t);
        bounds = bounds.union(b);
        push_events(&mut ev, &b, i as u32);
        n += 1;
    }
    for list in &mut ev {
        list.sort_unstable_by(order);
    }
    let max_depth = opts.depth_for(n);
    let params = Params {
        tris,
        kt: opts.traversal_cost,
        ki: opts.intersection_cost,
        lambda: 1.0 - opts.empty_bonus,
        min_leaf: opts.min_leaf,
        max_depth,
        root_area: (bounds.half_area() as f64).max(f64::MIN_POSITIVE),
    };
    let mut out = Out::default();
    let mut side = vec![SIDE_BOTH; tris.len()];
    let cap = REF_FACTOR.saturating_mul(n).saturating_add(4096);
    params.subtree(&mut out, &mut side, bounds, ev, n, 0, cap)?;
    Ok(Built {
        nodes: out.nodes,
        refs: out.refs,
        bounds,
        max_depth,
        sah: out.sah as f32,
    })
}

impl Params<'_> {
    fn weight(&self, b: &Aabb) -> f64 {
        b.half_area() as f64 / self.root_area
    }

    fn leaf(&self, out: &mut Out, bounds: &Aabb, ev: &Events, n: usize) -> crate::Result<()> {
        let first = out.refs.len();
        if first + n > MAX_KD_INDEX {
            return Err(too_many("list entries"));
        }
        out.refs
            .extend(ev[0].iter().filter(|e| e.kind != END).map(|e| e.tri));
        out.refs[first..].sort_unstable();
        out.sah += self.ki as f64 * n as f64 * self.weight(bounds);
        out.push_node(KdNode::leaf(first as u32, n as u32))?;
        Ok(())
    }

    /// Build the subtree of a node with box `bounds`, event lists `ev`, `n`
    /// triangles and a budget of `cap` list entries, appending it to `out`
    /// (its root first). `side` is scratch, one entry per triangle.
    #[allow(clippy::too_many_arguments)]
    fn subtree(
        &self,
        out: &mut Out,
        side: &mut [u8],
        bounds: Aabb,
        ev: Events,
        n: usize,
        depth: usize,
        cap: usize,
    ) -> crate::Result<()> {
        if n <= self.min_leaf || depth >= self.max_depth {
            return self.leaf(out, &bounds, &ev, n);
        }
        let Some(s) = self.best_split(&bounds, &ev, n) else {
            return self.leaf(out, &bounds, &ev, n);
        };
        // a leaf unless the plane is cheaper (a NaN cost is not)
        let cheaper = s.cost.partial_cmp(&(self.ki * n as f32)) == Some(Ordering::Less);
        if !cheaper || s.n_left + s.n_right > cap {
            return self.leaf(out, &bounds, &ev, n);
        }
        let (k, p) = (s.axis, s.pos);

        // -- classify the node's triangles by the winning axis's events
        for e in &ev[0] {
            if e.kind != END {
                side[e.tri as usize] = SIDE_BOTH;
            }
        }
        let planar_side = if s.planar_left { SIDE_LEFT } else { SIDE_RIGHT };
        for e in &ev[k] {
            let to = match e.kind {
                END if e.pos <= p => SIDE_LEFT,
                START if e.pos >= p => SIDE_RIGHT,
                PLANAR if e.pos < p => SIDE_LEFT,
                PLANAR if e.pos > p => SIDE_RIGHT,
                PLANAR => planar_side,
                _ => continue,
            };
            side[e.tri as usize] = to;
        }

        // -- clip the straddlers to both child boxes: their new events
        let mut lb = bounds;
        lb.max[k] = p;
        let mut rb = bounds;
        rb.min[k] = p;
        let mut new_l: Events = Default::default();
        let mut new_r: Events = Default::default();
        for e in &ev[0] {
            if e.kind == END || side[e.tri as usize] != SIDE_BOTH {
                continue;
            }
            let t = &self.tris[e.tri as usize];
            if let Some(c) = clip_bounds(t, &lb) {
                push_events(&mut new_l, &c, e.tri);
            }
            if let Some(c) = clip_bounds(t, &rb) {
                push_events(&mut new_r, &c, e.tri);
            }
        }
        // -- split the lists, merging the new events in on the way
        let mut left: Events = Default::default();
        let mut right: Events = Default::default();
        for a in 0..3 {
            new_l[a].sort_unstable_by(order);
            new_r[a].sort_unstable_by(order);
            // at most two events per triangle of a side
            let cap_l = (2 * s.n_left).min(ev[a].len() + new_l[a].len());
            let cap_r = (2 * s.n_right).min(ev[a].len() + new_r[a].len());
            left[a] = split_merge(&ev[a], side, SIDE_LEFT, &new_l[a], cap_l);
            right[a] = split_merge(&ev[a], side, SIDE_RIGHT, &new_r[a], cap_r);
        }
        drop(ev);
        let count = |ev: &Events| ev[0].iter().filter(|e| e.kind != END).count();
        let (nl, nr) = (count(&left), count(&right));
        // the budget, shared in proportion to the children's counts
        let cap_l = (cap as u128 * nl as u128 / (nl + nr).max(1) as u128) as usize;
        let cap_r = cap - cap_l;

        // -- the node, the near subtree, then the far one
        out.sah += self.kt as f64 * self.weight(&bounds);
        let me = out.push_node(KdNode::leaf(0, 0))?;
        if depth < PAR_DEPTH && nl.min(nr) >= PAR_MIN {
            let mut side_l = vec![SIDE_BOTH; side.len()];
            let (a, b) = rayon::join(
                || {
                    let mut o = Out::default();
                    self.subtree(&mut o, &mut side_l, lb, left, nl, depth + 1, cap_l)
                        .map(|_| o)
                },
                || {
                    let mut o = Out::default();
                    self.subtree(&mut o, side, rb, right, nr, depth + 1, cap_r)
                        .map(|_| o)
                },
            );
            out.append(a?)?;
            let above = out.nodes.len();
            out.nodes[me] = KdNode::inner(k, p, above as u32);
            return out.append(b?);
        }
        self.subtree(out, side, lb, left, nl, depth + 1, cap_l)?;
        let above = out.nodes.len();
        if above > MAX_KD_INDEX {
            return Err(too_many("nodes"));
        }
        out.nodes[me] = KdNode::inner(k, p, above as u32);
        self.subtree(out, side, rb, right, nr, depth + 1, cap_r)
    }

    /// The plane of least SAH cost strictly inside `bounds`, by a sweep over
    /// each axis's sorted events.
    fn best_split(&self, bounds: &Aabb, ev: &Events, n: usize) -> Option<Split> {
        let area = bounds.half_area();
        if !(area > 0.0 && area.is_finite()) {
            return None;
        }
        let inv_area = 1.0 / area;
        let ext = bounds.extent();
        let mut best = Split {
            cost: f32::INFINITY,
            axis: 3,
            pos: 0.0,
            planar_left: false,
            n_left: 0,
            n_right: 0,
        };
        for (k, list) in ev.iter().enumerate() {
            let (lo, hi) = (bounds.min[k], bounds.max[k]);
            if hi.partial_cmp(&lo) != Some(Ordering::Greater) {
                continue;
            }
            // A child's half area is linear in its extent x along k:
            // x (e_u + e_v) + e_u e_v.
            let (eu, ev_) = (ext[(k + 1) % 3], ext[(k + 2) % 3]);
            let (slope, base) = ((eu + ev_) * inv_area, eu * ev_ * inv_area);
            let (mut nl, mut nr) = (0usize, n);
            let mut i = 0;
            while i < list.len() {
                let p = list[i].pos;
                let (mut ends, mut planars, mut starts) = (0, 0, 0);
                while i < list.len() && list[i].pos == p && list[i].kind == END {
                    ends += 1;
                    i += 1;
                }
                while i < list.len() && list[i].pos == p && list[i].kind == PLANAR {
                    planars += 1;
                    i += 1;
                }
                while i < list.len() && list[i].pos == p && list[i].kind == START {
                    starts += 1;
                    i += 1;
                }
                nr -= planars + ends;
                if p > lo && p < hi {
                    let pl = base + slope * (p - lo);
                    let pr = base + slope * (hi - p);
                    let cost = |a: usize, b: usize| {
                        let lambda = if a == 0 || b == 0 { self.lambda } else { 1.0 };
                        lambda * (self.kt + self.ki * (pl * a as f32 + pr * b as f32))
                    };
                    let c = cost(nl + planars, nr);
                    if c < best.cost {
                        best = Split {
                            cost: c,
                            axis: k,
                            pos: p,
                            planar_left: true,
                            n_left: nl + planars,
                            n_right: nr,
                        };
                    }
                    if planars != 0 {
                        let c = cost(nl, nr + planars);
                        if c < best.cost {
                            best = Split {
                                cost: c,
                                axis: k,
                                pos: p,
                                planar_left: false,
                                n_left: nl,
                                n_right: nr + planars,
                            };
                        }
                    }
                }
                nl += starts + planars;
            }
        }
        (best.axis < 3).then_some(best)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn split_merge_keeps_order() {
        let e = |pos: f32, kind: u8, tri: u32| Event { pos, kind, tri };
        let ev = vec![
            e(0.0, START, 1),
            e(0.2, START, 3),
            e(0.7, END, 3),
            e(1.0, END, 1),
        ];
        let sides = [SIDE_BOTH, SIDE_LEFT, SIDE_BOTH, SIDE_RIGHT];
        let new = vec![e(0.5, PLANAR, 2), e(1.0, START, 0)];
        let m = split_merge(&ev, &sides, SIDE_LEFT, &new, 0);
        let keys: Vec<(f32, u8, u32)> = m.iter().map(|e| (e.pos, e.kind, e.tri)).collect();
        assert_eq!(
            keys,
            vec![
                (0.0, START, 1),
                (0.5, PLANAR, 2),
                (1.0, END, 1),
                (1.0, START, 0)
            ]
        );
    }
}
