//! The 8-wide packet kernel over the wide BVH: one body for closest-hit
//! and any-hit (`const ANY_HIT`), every node width `N`, and the packet
//! variants ([`KernelP`]).
//!
//! - Node test: each of the N child boxes against the 8 rays (`f32x8`). A
//!   packet whose lanes share one octant reads the near and far planes of
//!   that octant; a packet of mixed octants is traced once, each lane
//!   reading the planes of its own octant by a blend (two per axis), so the
//!   answer per lane is the one-octant test's. A child is visited when any
//!   active ray hits it.
//! - Whole-packet interval early-out (one-octant packets with finite inverse
//!   directions): interval arithmetic over the packet's origins and inverse
//!   directions bounds every lane's entry distance from below, for all N
//!   children at once; its lower bound is also the ordering key.
//! - Order and stack: children visited nearest first by that key (by the
//!   smallest entry over the rays that hit them where there is no interval
//!   bound); a popped entry is skipped when no active ray's closest hit lies
//!   beyond it.
//! - Leaf: each triangle of a block against the active rays
//!   ([`LeafTest::intersect8`], bit-identical to the single-ray test);
//!   the closest hit so far is SoA state (`t`, triangle, `u`, `v` as
//!   vectors) updated by selects, with the tie rule of [`Hit::closer`].
//! - Policy: inactive lanes are never written; the any-hit kernel retires a
//!   lane at its first hit and returns when none is left; when fewer than
//!   `single_below` lanes remain active, the rest of the subtree is traced
//!   one ray at a time with the single-ray kernel (Embree's hybrid
//!   traversal switches the same way), set up from the packet's own
//!   inverse directions (no division).
//!
//! - Lane masks: a packet of mixed octants traces each subtree with the
//!   lanes that hit its box (the mask travels on the stack, as in Embree's
//!   hybrid kernel), so its lanes part ways and fall back to single rays
//!   where they diverge; a one-octant packet keeps one mask for the whole
//!   traversal (cheaper for coherent rays, measured below).
//!
//! ## Measured, change by change
//! `strahl bench bunny --accel bvh8 --mode packet --clock cpu --variant
//! packet=NAME`: every variant interleaved in one process, 7-9 passes, the
//! CPU-seconds clock (the machine was shared with two builds, load average
//! 4-6; variants of identical code differ by up to 4% by code layout, so
//! that is the noise floor), 2 threads, Intel Xeon with AVX-512 (model
//! hidden), 2026-12-17. Gain of the default over the variant, watertight /
//! fast test (the variants `lane-hits`, `octant-split`, `global-mask`,
//! `hmin-order` and `fresh-setup` were removed after these measurements: each
//! compiled another copy of the kernel for every tree type):
//! - SoA hit state instead of per-lane stores (`lane-hits`): primary +5% /
//!   +8%, shadow +4% / -1%.
//! - The watertight corners permuted once per packet when its lanes share
//!   one permutation (`blend-permute`): primary +6%, shadow +8%.
//! - Mixed-octant packets traced once (`octant-split`): diffuse +29% / +30%
//!   and random +21% / +18% (with the per-subtree masks); primary and shadow
//!   unchanged (their packets are of one octant).
//! - Per-subtree lane masks for mixed packets (`global-mask`): diffuse +10%
//!   / +6%, random +72% / +52%; per-subtree masks for one-octant packets too
//!   (`subtree-mask`) win another 6-15% on diffuse but lose 1-6% on primary
//!   and shadow, so they stay a variant.
//! - The rays of the packet mode in SoA form, made before the timed region
//!   as Embree's are (`--variant soa=off` transposes them inside it):
//!   primary +4% / +2%, shadow 0%.
//! - Kept although they do not measure beyond the noise: the ordering key
//!   from the interval bound instead of a horizontal minimum per child
//!   (`hmin-order`: -1% to +2%), the fallback's lane setup from the packet
//!   (`fresh-setup`: within 3%, either way by run).
//! - Out-of-line groups (`#[inline(never)]` on the group kernel and the
//!   fallback): inlined into one function, the watertight packets ran 13%
//!   slower or faster by which variant the compiler's allocation favoured.
//! - Dead end, kept as the variant `group`: large packets, 4 packets of 8
//!   traced together ([`Bvh::trace_group`]: one interval test per node for
//!   32 rays, each child tested packet by packet only until one hits it, a
//!   leaf by the packets that reach its box). Bunny primary +5% / +12%,
//!   shadow 0% / -4%; dragon primary -12% / -10%, shadow -11% / -11%. The
//!   protocol's primary rays are in row order, so a group is a 32 x 1 strip
//!   of pixels; on the dragon its packets part ways within a few levels and
//!   the leaf tests of every packet that reaches a leaf cost more than the
//!   node tests saved.
//! - Dead end, removed: the fast test's packet form returning before its
//!   division when no lane is inside the triangle: shadow -14% to -20%
//!   (wall clock, quiet machine, against the previous build in alternated
//!   runs), as the block form's early exit before it (`kernel=leaf-exit`).
//!   The watertight form keeps its exit (its plane and barycentric work
//!   after the edge tests is larger).
//! - The packet drivers hand a structure groups of packets only where it
//!   traces them as one ([`crate::trace::Intersector::traces_groups`]):
//!   building four packets per call and going through the group entry cost
//!   the fast packets 10% on primary and shadow rays.
//! - Against the previous build (a59f0e2), alternated runs on a quiet
//!   machine (load 1.2-1.5), bunny, bvh8, packet mode, wall clock: fast
//!   primary +5% to +12%, shadow -1% to -4%; watertight primary +36% to
//!   +44%, shadow +15% to +21%, diffuse +38% to +64%.
//! - Dead end, removed: visiting every child the interval bound accepts
//!   without the per-lane test (a frustum-only traversal): primary +5% /
//!   0%, shadow -53% / -45% (shadow rays' origins spread, so their
//!   interval is loose).
//! - **16-wide packets** (`--mode packet16`, [`Bvh::trace16`]): the same
//!   generic body at 16 lanes (`f32x16`; [`crate::math::packet::PacketLanes`]).
//!   Measured on an AMD EPYC with AVX2 and no AVX-512 (2026-12-22, 2
//!   threads, 7 passes; each `f32x16` operation is two 256-bit ones there):
//!   16 over 8 lanes, primary / shadow / diffuse / random, fast test, bunny
//!   0.98 / 0.89 / 0.98 / 0.91, dragon 0.84 / 0.78 / 0.91 / 0.93; watertight
//!   bunny 0.92 / 0.86 / 0.94 / 0.95. Without 512-bit registers the wider
//!   packet only adds the lanes that miss a box to the work, so `bench`
//!   times it by default only in builds with AVX-512F
//!   ([`crate::measure::bench::measured_by_default`]); on the Xeons seen
//!   earlier (AVX-512) Embree's 16-wide packets were its best mode on primary
//!   rays (bunny 69.4 against its 8-wide 56.0 Mrays/s), which is the case
//!   this option is for; not yet measured there.
//! - The 8-wide kernel after it became generic over the width (the same
//!   machine, alternated runs against the build before): primary, shadow
//!   and random within 1 %, watertight diffuse 3 % slower in every run
//!   (10.45 against 10.8 Mrays/s; the profiles have the same shape); the
//!   lane-bit constant of `lane_mask` built per call in the first generic
//!   form cost primary 1 % and random 2 %, fixed.
//! - With the per-subtree masks, diffuse packets beat single rays (bunny,
//!   fast: 6.5 against 5.5 Mrays per CPU-second); random rays still do not
//!   (4.2 against 5.1), whatever the switch threshold (`single-below` 3, 5,
//!   8: 4.3, 4.5, 4.6).

use super::{Bvh, NodeRef, STACK};
use crate::geometry::triangle::NO_PRIM;
use crate::geometry::{LeafTest, PacketLeaf};
use crate::math::Hit;
use crate::math::aabb::IZE_FAR;
use crate::math::packet::{LANES, Packet, Packet8, Packet16, PacketLanes, hmax, hmin, lane_mask};
use crate::math::simd::{Lanes, W, Width};
use std::mem::MaybeUninit;
use wide::f32x8;

/// The default switch to single rays: fewer active lanes than this. Measured
/// on the standard sets (see the README's packet table).
pub const SINGLE_BELOW: u32 = 3;

/// The packet kernel's variants, to measure each step against its
/// predecessor in one run (`strahl bench --variant packet=NAME`):
/// `best`, `blend-permute` (the watertight test permutes each
/// lane's corners by blends even where the packet's lanes share one
/// permutation), `subtree-mask` (each subtree with the lanes that hit its
/// box, in one-octant packets too), `group` (the packet mode's groups of
/// [`crate::trace::GROUP`] packets traced as one large packet,
/// [`Bvh::trace_group`], instead of packet by packet). The predecessors
/// whose gains the module doc records (`hmin-order`, `lane-hits`,
/// `octant-split`, `fresh-setup`, `global-mask`) were removed once measured:
/// each was a compiled copy of the kernel (a third of the binary's packet
/// code) for a comparison already made.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum KernelP {
    /// Every step in its current form.
    #[default]
    Best,
    /// Watertight corners permuted per lane.
    BlendPermute,
    /// A lane mask per subtree in every packet.
    SubtreeMask,
    /// Large packets.
    Group,
}

crate::named_enum!(KernelP, "packet kernel variant", [
    Best => "best",
    BlendPermute => "blend-permute",
    SubtreeMask => "subtree-mask",
    Group => "group",
]);

const BEST: u8 = 0;
const SUBTREE_MASK: u8 = 1;

/// Per-axis bounds over a packet's (or a group's) lanes: origins low and
/// high, inverse directions low and high.
type Bounds = ([f32; 3], [f32; 3], [f32; 3], [f32; 3]);

/// The whole-packet early-out of a node: interval arithmetic over the lanes'
/// origins and inverse directions bounds every lane's entry distance from
/// below and exit distance from above (rounding is monotone, so the bounds
/// hold in f32 too), for all N children at once. The children that some
/// lane may hit, and each child's entry bound (the ordering key).
#[inline(always)]
fn interval_test<const N: usize>(
    node: &super::BvhNode<N>,
    near: [usize; 3],
    far: [usize; 3],
    (o_lo, o_hi, i_lo, i_hi): Bounds,
    tmin_lo: f32,
    reach: f32,
) -> (u32, [f32; 8])
where
    W<N>: Width,
{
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
    let mut key = [0f32; 8];
    tn4.store(&mut key);
    (tn4.le_bits(tf4), key)
}

/// The closest (or, for any-hit, the first) hit of each lane as SoA state.
struct Best<V: PacketLanes> {
    /// The end of each lane's interval: its hit's `t` once it has one.
    tmax: V,
    /// The hit's triangle, `NO_PRIM` for none.
    prim: V::U,
    u: V,
    v: V,
}

impl<V: PacketLanes> Best<V> {
    /// No hit yet: each lane's interval ends at `tmax`.
    #[inline(always)]
    fn new(tmax: V) -> Self {
        Best {
            tmax,
            prim: V::u_splat(NO_PRIM),
            u: V::ZERO,
            v: V::ZERO,
        }
    }

    /// Copy lane `l` into `h` (a lane without a hit is left as it is).
    #[inline]
    fn store(&self, l: usize, h: &mut Hit) {
        let prim = V::u_lanes(&self.prim)[l];
        if prim != NO_PRIM {
            *h = Hit {
                t: self.tmax.lanes()[l],
                prim,
                u: self.u.lanes()[l],
                v: self.v.lanes()[l],
            };
        }
    }

    /// Read lane `l` back from `h` after a single-ray trace.
    #[inline]
    fn load(&mut self, l: usize, h: &Hit) {
        if h.is_hit() {
            self.tmax.lanes_mut()[l] = h.t;
            V::u_lanes_mut(&mut self.prim)[l] = h.prim;
            self.u.lanes_mut()[l] = h.u;
            self.v.lanes_mut()[l] = h.v;
        }
    }
}

impl<T: LeafTest, const N: usize> Bvh<T, N>
where
    W<N>: Width,
{
    /// Trace a packet of 8: `hits[l]` receives lane `l`'s answer for every
    /// valid lane; other lanes of `hits` are left as they are.
    pub fn trace8<const ANY_HIT: bool>(
        &self,
        p: &Packet8,
        hits: &mut [Hit; LANES],
        single_below: u32,
    ) {
        self.trace_p::<f32x8, ANY_HIT>(p, hits, single_below)
    }

    /// Trace a packet of 16 (the 16-wide option; every triangle test has
    /// it): as [`Bvh::trace8`], 16 lanes at a time.
    pub fn trace16<const ANY_HIT: bool>(
        &self,
        p: &Packet16,
        hits: &mut [Hit; 16],
        single_below: u32,
    ) where
        T: PacketLeaf<wide::f32x16>,
    {
        self.trace_p::<wide::f32x16, ANY_HIT>(p, hits, single_below)
    }

    /// A packet of either width (`V`: 8 or 16 lanes), the one body of
    /// [`Bvh::trace8`] and [`Bvh::trace16`]: `hits[l]` (`V::LANES` of
    /// them) receives lane `l`'s answer for every valid lane.
    pub fn trace_p<V: PacketLanes, const ANY_HIT: bool>(
        &self,
        p: &Packet<V>,
        hits: &mut [Hit],
        single_below: u32,
    ) where
        T: PacketLeaf<V>,
    {
        assert_eq!(hits.len(), V::LANES);
        if self.root.is_empty() {
            return;
        }
        for (l, h) in hits.iter_mut().enumerate() {
            if p.valid >> l & 1 != 0 {
                *h = Hit::MISS;
            }
        }
        match self.kernelp {
            KernelP::Best | KernelP::Group => {
                self.trace_pk::<V, ANY_HIT, BEST>(p, hits, single_below)
            }
            KernelP::SubtreeMask => {
                self.trace_pk::<V, ANY_HIT, SUBTREE_MASK>(p, hits, single_below)
            }
            KernelP::BlendPermute => {
                let mut q = p.clone();
                q.k_uniform = None;
                self.trace_pk::<V, ANY_HIT, BEST>(&q, hits, single_below)
            }
        }
    }

    #[inline(always)]
    fn trace_pk<V: PacketLanes, const ANY_HIT: bool, const K: u8>(
        &self,
        p: &Packet<V>,
        hits: &mut [Hit],
        single_below: u32,
    ) where
        T: PacketLeaf<V>,
    {
        let Some((octant, lanes)) = p.octant_groups(p.valid).next() else {
            return;
        };
        if lanes == p.valid {
            self.trace_lanes::<V, ANY_HIT, K, false>(p, octant, lanes, hits, single_below);
        } else {
            self.trace_lanes::<V, ANY_HIT, K, true>(p, 0, p.valid, hits, single_below);
        }
    }

    /// Trace `G` packets together (a large packet, Wald et al. 2007): one
    /// traversal, one interval test per node for the whole group, and per
    /// child the packets tested in order only until one hits it (the first
    /// packet that does is pushed with the child: the packets before it miss
    /// the whole subtree); a leaf child's packets are all tested, so that a
    /// leaf is intersected only by the packets that reach its box. Answers
    /// are [`Bvh::trace8`]'s, bit for bit. Groups whose packets are not all
    /// of one octant, or whose interval bound is off, are traced packet by
    /// packet, as is every group unless the tree's variant is
    /// [`KernelP::Group`] (measured: it does not pay, see the module doc).
    pub fn trace_group<const ANY_HIT: bool, const G: usize>(
        &self,
        ps: &[Packet8; G],
        hits: &mut [[Hit; LANES]; G],
        single_below: u32,
    ) {
        let octant = ps[0].octant(ps[0].valid.trailing_zeros().min(7) as usize);
        let one_octant = ps.iter().all(|p| {
            p.valid != 0
                && p.octant_groups(p.valid).next() == Some((octant, p.valid))
                && (0..3).all(|a| p.inv[a].is_finite().to_bitmask() & p.valid == p.valid)
        });
        if self.root.is_empty()
            || !one_octant
            || !self.packet_interval
            || self.kernelp != KernelP::Group
        {
            for (p, h) in ps.iter().zip(hits.iter_mut()) {
                self.trace8::<ANY_HIT>(p, h, single_below);
            }
            return;
        }
        for (p, h) in ps.iter().zip(hits.iter_mut()) {
            for (l, h) in h.iter_mut().enumerate() {
                if p.valid >> l & 1 != 0 {
                    *h = Hit::MISS;
                }
            }
        }
        self.trace_group_octant::<ANY_HIT, G>(ps, octant, hits);
    }

    #[inline(never)]
    fn trace_group_octant<const ANY_HIT: bool, const G: usize>(
        &self,
        ps: &[Packet8; G],
        octant: u8,
        hits: &mut [[Hit; LANES]; G],
    ) {
        let oct = [0, 1, 2].map(|a| ((octant >> a) & 1) as usize);
        let near = [0, 1, 2].map(|a| a + 3 * oct[a]);
        let far = [0, 1, 2].map(|a| a + 3 * (1 - oct[a]));
        let ize = f32x8::splat(IZE_FAR);
        let inf = f32x8::splat(f32::INFINITY);
        let ninf = f32x8::splat(f32::NEG_INFINITY);
        let mut active: [u32; G] = std::array::from_fn(|g| ps[g].valid);
        let mut active_v: [f32x8; G] = std::array::from_fn(|g| lane_mask(active[g]));
        let mut best: [Best<f32x8>; G] = std::array::from_fn(|g| Best::new(ps[g].tmax));
        // -- the group's interval bounds, over every valid lane of every packet
        let fold = |f: &dyn Fn(&Packet8, f32x8) -> f32, init: f32, pick: fn(f32, f32) -> f32| {
            ps.iter()
                .fold(init, |m, p| pick(m, f(p, lane_mask(p.valid))))
        };
        let bound = |a: usize, org: bool, low: bool| {
            let get = |p: &Packet8| if org { p.org[a] } else { p.inv[a] };
            if low {
                fold(&|p, v| hmin(v.select(get(p), inf)), f32::INFINITY, f32::min)
            } else {
                fold(
                    &|p, v| hmax(v.select(get(p), ninf)),
                    f32::NEG_INFINITY,
                    f32::max,
                )
            }
        };
        let o_lo = [0, 1, 2].map(|a| bound(a, true, true));
        let o_hi = [0, 1, 2].map(|a| bound(a, true, false));
        let i_lo = [0, 1, 2].map(|a| bound(a, false, true));
        let i_hi = [0, 1, 2].map(|a| bound(a, false, false));
        let bounds = (o_lo, o_hi, i_lo, i_hi);
        let tmin_lo = fold(&|p, v| hmin(v.select(p.tmin, inf)), f32::INFINITY, f32::min);
        let reach_from = |best: &[Best<f32x8>; G], active_v: &[f32x8; G], first: usize| {
            (first..G).fold(f32::NEG_INFINITY, |m, g| {
                m.max(hmax(active_v[g].select(best[g].tmax, ninf)))
            })
        };
        let mut reach = reach_from(&best, &active_v, 0);
        // a child's test against packet g: the lanes of g that hit it
        let test = |p: &Packet8, tmax: f32x8, act: f32x8, node: &super::BvhNode<N>, c: usize| {
            let mut tn = p.tmin;
            let mut tf = tmax;
            for a in 0..3 {
                let n = (f32x8::splat(node.b[near[a]][c]) - p.org[a]) * p.inv[a];
                let f = (f32x8::splat(node.b[far[a]][c]) - p.org[a]) * p.inv[a] * ize;
                tn = n.fast_max(tn);
                tf = f.fast_min(tf);
            }
            (tn.simd_le(tf) & act).to_bitmask()
        };
        // stack: node, entry key, the first packet that may hit it and,
        // for a leaf, the packets that do
        let mut stack = [const { MaybeUninit::<(NodeRef, f32, u32)>::uninit() }; STACK];
        let mut sp = 0usize;
        let mut cur = self.root;
        let all = (1u32 << G) - 1;
        let mut pmask = all;
        loop {
            while cur.is_inner() {
                let node = &self.nodes[cur.index()];
                let first = pmask.trailing_zeros() as usize;
                let (mut cand, key) = interval_test(node, near, far, bounds, tmin_lo, reach);
                let mut kids = [(NodeRef::EMPTY, f32::INFINITY, 0u32); N];
                let mut k = 0;
                while cand != 0 {
                    let c = cand.trailing_zeros() as usize;
                    cand &= cand - 1;
                    let child = node.child[c];
                    let mut m = 0u32;
                    for g in first..G {
                        if active[g] != 0 && test(&ps[g], best[g].tmax, active_v[g], node, c) != 0 {
                            m |= 1 << g;
                            if child.is_inner() {
                                // the first packet that hits an inner child
                                // starts its subtree
                                m |= all & !((1 << g) - 1);
                                break;
                            }
                        }
                    }
                    if m == 0 {
                        continue;
                    }
                    let d = if ANY_HIT { f32::NEG_INFINITY } else { key[c] };
                    let mut j = k;
                    while !ANY_HIT && j > 0 && kids[j - 1].1 > d {
                        kids[j] = kids[j - 1];
                        j -= 1;
                    }
                    kids[j] = (child, d, m);
                    k += 1;
                }
                if k == 0 {
                    break;
                }
                for j in (1..k).rev() {
                    stack[sp].write(kids[j]);
                    sp += 1;
                }
                cur = kids[0].0;
                pmask = kids[0].2;
            }
            if cur.is_leaf() {
                let first = cur.first_block();
                let mut pm = pmask;
                while pm != 0 {
                    let g = pm.trailing_zeros() as usize;
                    pm &= pm - 1;
                    if active[g] == 0 {
                        continue;
                    }
                    let mut done = 0;
                    self.leaf_p::<f32x8, ANY_HIT>(
                        &ps[g],
                        &self.blocks[first..first + cur.leaf_blocks()],
                        &mut best[g],
                        &mut active[g],
                        &mut done,
                    );
                    active_v[g] = lane_mask(active[g]);
                }
            }
            if ANY_HIT && active.iter().all(|&a| a == 0) {
                break;
            }
            let mut next = false;
            while sp > 0 {
                sp -= 1;
                // SAFETY: entries below `sp` were written by the pushes above.
                let (node, d, m) = unsafe { stack[sp].assume_init() };
                if !ANY_HIT {
                    reach = reach_from(&best, &active_v, m.trailing_zeros() as usize);
                    if d > reach {
                        continue;
                    }
                }
                cur = node;
                pmask = m;
                next = true;
                break;
            }
            if !next {
                break;
            }
        }
        for g in 0..G {
            let mut m = ps[g].valid;
            while m != 0 {
                let l = m.trailing_zeros() as usize;
                m &= m - 1;
                best[g].store(l, &mut hits[g][l]);
            }
        }
    }

    /// A leaf's triangles against the lanes `active` of `p`, the closest hits
    /// (or any-hit: the first) kept in `best`; any-hit lanes that hit leave
    /// `active` and join `done`.
    #[inline(always)]
    fn leaf_p<V: PacketLanes, const ANY_HIT: bool>(
        &self,
        p: &Packet<V>,
        blocks: &[T::Block],
        best: &mut Best<V>,
        active: &mut u32,
        done: &mut u32,
    ) where
        T: PacketLeaf<V>,
    {
        for blk in blocks {
            let ids = T::block_ids(blk);
            for (i, &id) in ids.iter().enumerate() {
                if id == NO_PRIM {
                    break;
                }
                let (m, t, u, v) = <T as PacketLeaf<V>>::intersect_p(p, blk, i, best.tmax, *active);
                if m == 0 {
                    continue;
                }
                let idv = V::u_splat(id);
                let upd = if ANY_HIT {
                    V::lane_mask(m)
                } else {
                    // Hit::closer: a smaller t, or the same t and a lower
                    // triangle (a lane without a hit holds NO_PRIM)
                    let tie = t.simd_eq(best.tmax) & V::u_lt(idv, best.prim);
                    V::lane_mask(m) & (t.simd_lt(best.tmax) | tie)
                };
                best.tmax = upd.select(t, best.tmax);
                best.u = upd.select(u, best.u);
                best.v = upd.select(v, best.v);
                best.prim = V::u_select(upd, idv, best.prim);
                if ANY_HIT {
                    *done |= m;
                    *active &= !m;
                    if *active == 0 {
                        return;
                    }
                }
            }
        }
    }

    /// The rest of the subtree at `cur` for the lanes of `active`, one ray
    /// at a time; returns the lanes still active. Out of line: the packet
    /// loop stays small (inlined, the watertight lane setup cost the
    /// watertight packets 13% on the bunny's primary set).
    #[cold]
    #[inline(never)]
    fn fallback<V: PacketLanes, const ANY_HIT: bool>(
        &self,
        cur: NodeRef,
        p: &Packet<V>,
        mut active: u32,
        best: &mut Best<V>,
        hits: &mut [Hit],
    ) -> u32
    where
        T: PacketLeaf<V>,
    {
        let mut m = active;
        while m != 0 {
            let l = m.trailing_zeros() as usize;
            m &= m - 1;
            let r = <T as PacketLeaf<V>>::setup_lane_p(p, l);
            best.store(l, &mut hits[l]);
            self.traverse1::<ANY_HIT>(cur, &r, &mut hits[l]);
            if hits[l].is_hit() {
                best.load(l, &hits[l]);
                if ANY_HIT {
                    active &= !(1 << l);
                }
            }
        }
        active
    }

    /// Trace the lanes `lanes` of `p`: all of one octant `octant`, or, with
    /// `MIXED`, of any octants (`octant` unused). Out of line: one function
    /// per variant, each compiled on its own (inlined into one `trace8`, the
    /// variants' register allocation and layout interfered: up to 13% on
    /// the watertight packets, by which variant the compiler favoured).
    #[inline(never)]
    fn trace_lanes<V: PacketLanes, const ANY_HIT: bool, const K: u8, const MIXED: bool>(
        &self,
        p: &Packet<V>,
        octant: u8,
        lanes: u32,
        hits: &mut [Hit],
        single_below: u32,
    ) where
        T: PacketLeaf<V>,
    {
        let oct = [0, 1, 2].map(|a| ((octant >> a) & 1) as usize);
        let near = [0, 1, 2].map(|a| a + 3 * oct[a]);
        let far = [0, 1, 2].map(|a| a + 3 * (1 - oct[a]));
        // MIXED: per lane, whether the near plane of axis a is the max plane
        let neg_v = [0, 1, 2].map(|a| V::lane_mask(p.neg[a]));
        let ize = V::splat(IZE_FAR);
        // the lanes that may still hit something in the current subtree
        let mut active = lanes;
        let mut active_v = V::lane_mask(active);
        // any-hit: the lanes that have their answer
        let mut done = 0u32;
        let inf = V::splat(f32::INFINITY);
        let ninf = V::splat(f32::NEG_INFINITY);
        let mut best = Best::new(p.tmax);
        // -- the packet's interval bounds (origin and inverse direction per
        // axis, over its lanes) for the whole-packet early-out below; off
        // when an inverse direction is infinite (a zero component) or the
        // octants are mixed. Bounds over all lanes hold for any subset.
        let lo = |v: V| active_v.select(v, inf).hmin();
        let hi = |v: V| active_v.select(v, ninf).hmax();
        let o_lo = [0, 1, 2].map(|a| lo(p.org[a]));
        let o_hi = [0, 1, 2].map(|a| hi(p.org[a]));
        let i_lo = [0, 1, 2].map(|a| lo(p.inv[a]));
        let i_hi = [0, 1, 2].map(|a| hi(p.inv[a]));
        let bounds = (o_lo, o_hi, i_lo, i_hi);
        let interval = !MIXED
            && self.packet_interval
            && (0..3).all(|a| i_lo[a].is_finite() && i_hi[a].is_finite());
        let tmin_lo = lo(p.tmin);
        let mut reach = hi(best.tmax);
        let mut stack = [const { MaybeUninit::<(NodeRef, f32, u32)>::uninit() }; STACK];
        let mut sp = 0usize;
        let mut cur = self.root;
        loop {
            // -- descend inner nodes
            while cur.is_inner() {
                if active.count_ones() < single_below {
                    // -- few lanes left: the rest of this subtree one ray at a time
                    let left = self.fallback::<V, ANY_HIT>(cur, p, active, &mut best, hits);
                    done |= active & !left;
                    cur = NodeRef::EMPTY;
                    break;
                }
                let node = &self.nodes[cur.index()];
                let mut kids = [(NodeRef::EMPTY, f32::INFINITY, 0u32); N];
                let mut k = 0;
                // -- whole-packet early-out: interval arithmetic over the
                // packet's origins and inverse directions bounds every lane's
                // entry distance from below and exit distance from above
                // (rounding is monotone, so the bounds hold in f32 too).
                let mut cand = (1u32 << N) - 1;
                let mut key = [0f32; 8];
                if interval {
                    (cand, key) = interval_test(node, near, far, bounds, tmin_lo, reach);
                    if cand == 0 {
                        break;
                    }
                }
                while cand != 0 {
                    let c = cand.trailing_zeros() as usize;
                    cand &= cand - 1;
                    let mut tn = p.tmin;
                    let mut tf = best.tmax;
                    for a in 0..3 {
                        let (bn, bf) = if MIXED {
                            let (lo, hi) = (V::splat(node.b[a][c]), V::splat(node.b[a + 3][c]));
                            (neg_v[a].select(hi, lo), neg_v[a].select(lo, hi))
                        } else {
                            (V::splat(node.b[near[a]][c]), V::splat(node.b[far[a]][c]))
                        };
                        let n = (bn - p.org[a]) * p.inv[a];
                        let f = (bf - p.org[a]) * p.inv[a] * ize;
                        tn = n.fast_max(tn);
                        tf = f.fast_min(tf);
                    }
                    let hm = tn.simd_le(tf) & active_v;
                    let bits = hm.to_bitmask();
                    if bits != 0 {
                        let d = if ANY_HIT {
                            f32::NEG_INFINITY
                        } else if interval {
                            key[c]
                        } else {
                            hm.select(tn, inf).hmin()
                        };
                        // the child's lanes: those that hit its box
                        let subtree = K == SUBTREE_MASK || MIXED;
                        let bits = if subtree { bits } else { active };
                        // insertion by distance, nearest first
                        let mut j = k;
                        while !ANY_HIT && j > 0 && kids[j - 1].1 > d {
                            kids[j] = kids[j - 1];
                            j -= 1;
                        }
                        kids[j] = (node.child[c], d, bits);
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
                if active != kids[0].2 {
                    active = kids[0].2;
                    active_v = V::lane_mask(active);
                }
            }
            // -- leaf: each triangle against the subtree's lanes
            if cur.is_leaf() {
                let first = cur.first_block();
                let blocks = &self.blocks[first..first + cur.leaf_blocks()];
                self.leaf_p::<V, ANY_HIT>(p, blocks, &mut best, &mut active, &mut done);
                if ANY_HIT {
                    active_v = V::lane_mask(active);
                }
            }
            if ANY_HIT && done == lanes {
                break;
            }
            // -- pop the next node some of its lanes may still hit in front
            // of their closest hit
            let mut next = false;
            while sp > 0 {
                sp -= 1;
                // SAFETY: entries below `sp` were written by the pushes above.
                let (node, d, mask) = unsafe { stack[sp].assume_init() };
                let mask = mask & !done;
                if mask == 0 {
                    continue;
                }
                let mask_v = V::lane_mask(mask);
                if !ANY_HIT {
                    reach = mask_v.select(best.tmax, ninf).hmax();
                    if d > reach {
                        continue;
                    }
                }
                cur = node;
                active = mask;
                active_v = mask_v;
                next = true;
                break;
            }
            if !next {
                break;
            }
        }
        let mut m = lanes;
        while m != 0 {
            let l = m.trailing_zeros() as usize;
            m &= m - 1;
            best.store(l, &mut hits[l]);
        }
    }
}
