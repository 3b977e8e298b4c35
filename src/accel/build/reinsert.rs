//! Reinsertion: a top-down tree improved by moving subtrees to where they
//! cost least (Bittner, Hapala and Havran, "Fast Insertion-Based
//! Optimization of Bounding Volume Hierarchies", CGF 2013), as an option
//! of the builder ([`super::BuildOptions::reinsert`]).
//!
//! A round takes every node but the root and its children, in the order of
//! Bittner et al.'s combined inefficiency (the node's area, times its area
//! over its children's mean and over the smaller child's: big, loose nodes
//! first), and for each: removes it from the tree (its sibling takes its
//! parent's place, the ancestors are refitted) and inserts it as the
//! sibling of the node where the SAH cost grows least, found by branch and
//! bound from the root (the cost of inserting at `x`: the area of the new
//! parent, `A(x ∪ n)`, plus the area each ancestor of `x` grows by; a
//! subtree is searched only while its lower bound, the growth so far plus
//! `A(n)`, beats the best). The old place is one of the candidates, so no
//! move raises the cost. Leaves move whole: the leaves, their primitives and
//! so the leaf costs are those of the top-down build; only the inner nodes'
//! areas change. Rounds repeat until one lowers the inner nodes' summed area
//! by less than [`MIN_GAIN`], or `rounds` have run.
//!
//! Measured (2026-12-17, 2 threads, Intel Xeon with AVX-512, the bunny's
//! fast bvh8, `strahl bench MESH --variant reinsert=N`): the top-down tree
//! (adaptive binned SAH, Embree's tree within 0.1 %) leaves little to gain
//! by moving subtrees. Taking only the top 2 % of nodes per round by area
//! moved 3 subtrees (SAH unchanged); every node per round: 1 round 698
//! moves, inner area -0.34 %, the wide tree's SAH 21.48 -> 21.45, build
//! 13 -> 41 ms; 3 rounds 1065 moves, -0.56 %, 21.42, 96 ms (converged at 5
//! rounds, 148 ms). A 24k-triangle soup: SAH -0.5 %. Trace speed: within
//! the noise at that SAH change. So not the default; an option where a
//! build is amortised over many rays and every 0.3 % counts.
//!
//! The node array keeps its shape (siblings adjacent, the root at 0): the
//! slot pair freed by a removal is the pair the insertion fills. A tree
//! that would end deeper than [`crate::accel::MAX_DEPTH`] is left as built.
//! The pass is sequential and deterministic: the same tree on any number of
//! threads.

use super::super::bvh2::{Bvh2, Bvh2Node};
use crate::math::Aabb;
use std::cmp::Ordering;
use std::collections::BinaryHeap;

/// A round that lowers the inner nodes' summed area by less than this
/// share ends the pass.
pub const MIN_GAIN: f64 = 1e-4;

const NONE: u32 = u32::MAX;

/// What a pass did.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ReinsertStats {
    /// Rounds run.
    pub rounds: u32,
    /// Subtrees moved to another place.
    pub moved: u64,
    /// The inner nodes' summed half-area before and after (the SAH's
    /// traversal term, times the root's area).
    pub inner_area: [f64; 2],
}

#[inline]
fn area(b: &Aabb) -> f64 {
    b.half_area() as f64
}

/// The search's queue entry: a node and the growth of its ancestors'
/// areas if the subtree were inserted below it.
#[derive(PartialEq)]
struct Entry(f64, u32);

impl Eq for Entry {}
impl PartialOrd for Entry {
    fn partial_cmp(&self, o: &Self) -> Option<Ordering> {
        Some(self.cmp(o))
    }
}
impl Ord for Entry {
    // The smallest growth first (a max-heap of the reversed order); ties
    // by node index, so that the pass is deterministic.
    fn cmp(&self, o: &Self) -> Ordering {
        o.0.total_cmp(&self.0).then(o.1.cmp(&self.1))
    }
}

struct Tree<'a> {
    nodes: &'a mut [Bvh2Node],
    parent: Vec<u32>,
}

impl Tree<'_> {
    /// Point the children of the node at `i` (if inner) at `i`.
    fn adopt(&mut self, i: u32) {
        let n = self.nodes[i as usize];
        if !n.is_leaf() {
            self.parent[n.first as usize] = i;
            self.parent[n.first as usize + 1] = i;
        }
    }

    /// Refit the boxes from `i` up to the root, stopping where a box does
    /// not change.
    fn refit(&mut self, mut i: u32) {
        loop {
            let n = self.nodes[i as usize];
            let (l, r) = (
                self.nodes[n.first as usize],
                self.nodes[n.first as usize + 1],
            );
            let b = l.bounds().union(r.bounds());
            if b == n.bounds() {
                return;
            }
            self.nodes[i as usize] = Bvh2Node::inner(b, n.first);
            if i == 0 {
                return;
            }
            i = self.parent[i as usize];
        }
    }

    /// The node where inserting a subtree of box `nb` grows the inner
    /// nodes' areas least, and that growth.
    fn best_place(&self, nb: &Aabb, heap: &mut BinaryHeap<Entry>) -> (u32, f64) {
        let an = area(nb);
        let (mut best, mut best_cost) = (0u32, f64::INFINITY);
        heap.clear();
        heap.push(Entry(0.0, 0));
        while let Some(Entry(induced, x)) = heap.pop() {
            if induced + an >= best_cost {
                break;
            }
            let n = &self.nodes[x as usize];
            let b = n.bounds();
            let merged = area(&b.union(*nb));
            let cost = induced + merged;
            if cost < best_cost {
                (best, best_cost) = (x, cost);
            }
            if !n.is_leaf() {
                let below = induced + merged - area(&b);
                if below + an < best_cost {
                    heap.push(Entry(below, n.first));
                    heap.push(Entry(below, n.first + 1));
                }
            }
        }
        (best, best_cost)
    }

    /// Move the subtree at slot `i` (not the root nor a child of it) to its
    /// best place; whether it went elsewhere.
    fn reinsert(&mut self, i: u32, heap: &mut BinaryHeap<Entry>) -> bool {
        let p = self.parent[i as usize];
        if i == 0 || p == 0 || p == NONE {
            return false;
        }
        let s = if i % 2 == 1 { i + 1 } else { i - 1 };
        let pair = i.min(s);
        let g = self.parent[p as usize];
        let moving = self.nodes[i as usize];
        // -- remove: the sibling takes the parent's place
        self.nodes[p as usize] = self.nodes[s as usize];
        self.adopt(p);
        self.refit(g);
        // -- insert as the sibling of the best place `x`, in the freed pair
        let nb = moving.bounds();
        let (x, _) = self.best_place(&nb, heap);
        let moved = x != p;
        self.nodes[pair as usize] = self.nodes[x as usize];
        self.adopt(pair);
        self.nodes[pair as usize + 1] = moving;
        self.adopt(pair + 1);
        self.parent[pair as usize] = x;
        self.parent[pair as usize + 1] = x;
        let xb = self.nodes[x as usize].bounds().union(nb);
        self.nodes[x as usize] = Bvh2Node::inner(xb, pair);
        if x != 0 {
            self.refit(self.parent[x as usize]);
        }
        moved
    }

    /// Bittner et al.'s combined inefficiency of the node at `i`: its area
    /// times its area over its children's mean and over their smallest (a
    /// leaf: its area), largest for big nodes that bound their children
    /// loosely, the ones worth moving.
    fn inefficiency(&self, i: u32) -> f64 {
        let n = &self.nodes[i as usize];
        let a = area(&n.bounds());
        if n.is_leaf() {
            return a;
        }
        let l = area(&self.nodes[n.first as usize].bounds());
        let r = area(&self.nodes[n.first as usize + 1].bounds());
        let tiny = f64::MIN_POSITIVE;
        a * (a / (0.5 * (l + r)).max(tiny)) * (a / l.min(r).max(tiny))
    }

    fn inner_area(&self) -> f64 {
        self.nodes
            .iter()
            .filter(|n| !n.is_leaf())
            .map(|n| area(&n.bounds()))
            .sum()
    }

    fn depth(&self) -> usize {
        let mut deepest = 0;
        let mut stack = vec![(0u32, 1usize)];
        while let Some((i, d)) = stack.pop() {
            deepest = deepest.max(d);
            let n = &self.nodes[i as usize];
            if !n.is_leaf() {
                stack.push((n.first, d + 1));
                stack.push((n.first + 1, d + 1));
            }
        }
        deepest
    }
}

/// Improve `b` by up to `rounds` rounds of reinsertion (see the module doc).
pub fn optimize(b: &mut Bvh2, rounds: u32) -> ReinsertStats {
    let mut stats = ReinsertStats::default();
    if rounds == 0 || b.nodes.len() < 7 {
        return stats;
    }
    let original = b.nodes.clone();
    let mut parent = vec![NONE; b.nodes.len()];
    for (i, n) in b.nodes.iter().enumerate() {
        if !n.is_leaf() {
            parent[n.first as usize] = i as u32;
            parent[n.first as usize + 1] = i as u32;
        }
    }
    let mut t = Tree {
        nodes: &mut b.nodes,
        parent,
    };
    let before = t.inner_area();
    stats.inner_area = [before, before];
    let mut heap = BinaryHeap::new();
    let mut order: Vec<(f64, u32)> = Vec::with_capacity(t.nodes.len());
    let mut last = before;
    for _ in 0..rounds {
        order.clear();
        order.extend(
            (1..t.nodes.len() as u32)
                .filter(|&i| t.parent[i as usize] != 0)
                .map(|i| (t.inefficiency(i), i)),
        );
        if order.is_empty() {
            break;
        }
        order.sort_unstable_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)));
        for &(_, i) in &order {
            stats.moved += t.reinsert(i, &mut heap) as u64;
        }
        stats.rounds += 1;
        let now = t.inner_area();
        let gain = (last - now) / last.max(f64::MIN_POSITIVE);
        last = now;
        if gain < MIN_GAIN {
            break;
        }
    }
    if t.depth() > crate::accel::MAX_DEPTH {
        b.nodes = original;
        stats.moved = 0;
        return stats;
    }
    stats.inner_area[1] = last;
    stats
}
