//! Streams: a ray set traced in batches, as packets or single rays by the
//! measured coherence, optionally sorted into SoA wavefronts.
//!
//! A ray set is split into batches of [`BATCH`] rays (sized so that a
//! batch's SoA arrays and answers stay in L2), traced in parallel with
//! rayon, each worker with its own bumpalo arena, reset per batch and reused
//! (no allocation per batch after the first). Per batch:
//! 1. the batch's coherence is measured ([`direction_spread`]: the mean
//!    extent of the unit directions within runs of 8 rays);
//! 2. [`StreamPolicy::Auto`]: coherent batches go to the packet kernel in the
//!    order given, and so do batches whose directions spread but whose
//!    consecutive origins lie close ([`origin_spread`]: diffuse bounces,
//!    which the packet kernel's per-subtree lane masks trace faster than
//!    single rays); the rest ray by ray (packets do not pay for rays
//!    incoherent in origin and direction — the lesson that led Embree 4 to
//!    drop streams);
//! 3. [`StreamPolicy::Sorted`]: a key per ray — the direction octant (3
//!    bits), a Morton code of the origin quantised to 7 bits per axis in the
//!    batch's bounds (21 bits) and of the direction quantised to 9 bits per
//!    axis (27 bits), the ray's index in the low 12 bits — radix-sorted, the
//!    rays gathered into a [`Wavefront`] (SoA) in the arena and cut into
//!    packets of 8 rays of one octant;
//! 4. the answers scattered back to the caller's order.
//!
//! Measured on the bunny (README): sorting makes the packets of a primary
//! set about 10% faster to trace, but the key and the radix sort cost more
//! than that (about a third of the sorted stream's time), and sorted diffuse
//! or random rays are still too incoherent for packets; so `Auto` does not
//! sort. Sorting pays where the input order is not coherent but the rays are
//! (a shuffled primary set, secondary rays gathered from many tiles).

use super::Intersector;
use crate::math::packet::{LANES, Packet8, SoaRays};
use crate::math::{Aabb, Hit, Ray};
use bumpalo::Bump;
use glam::Vec3;
use rayon::prelude::*;

thread_local! {
    /// One arena per worker thread, reset per batch and kept for the thread's
    /// life: after the first batch no batch allocates (`for_each_init` would
    /// make a fresh arena per rayon split, and with it fresh pages: measured
    /// 2x slower on the primary set).
    static ARENA: std::cell::RefCell<Bump> = std::cell::RefCell::new(Bump::new());
}

/// Rays per batch.
pub const BATCH: usize = 4096;
const _: () = assert!(BATCH <= 4096, "the sort key holds a 12-bit index");

/// Below this mean direction extent (of unit directions, per packet of 8
/// sorted rays, summed over the axes) a batch is traced as packets.
/// Measured on the standard sets: primary and shadow rays of the bunny
/// measure 0.01–0.1, diffuse and random rays 1.5–3.
pub const COHERENT_BELOW: f32 = 0.5;

/// How a stream picks its kernel per batch.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum StreamPolicy {
    /// By the measured coherence of the batch: coherent batches as packets in
    /// the given order, incoherent ones ray by ray.
    Auto,
    /// Always sorted into a wavefront and cut into packets of one octant.
    Sorted,
    /// Always packets, in the given order.
    Packets,
    /// Always single rays.
    Single,
}

crate::named_enum!(StreamPolicy, "stream policy", [
    Auto => "auto", Sorted => "sorted", Packets => "packets", Single => "single",
]);

/// A batch of rays in SoA, in sorted order, with their positions in the
/// caller's array.
pub struct Wavefront<'a> {
    /// Origins: x, y, z, one entry per ray.
    pub org: [&'a mut [f32]; 3],
    /// Directions: x, y, z, one entry per ray.
    pub dir: [&'a mut [f32]; 3],
    /// The rays' `tmin`.
    pub tmin: &'a mut [f32],
    /// The rays' `tmax`.
    pub tmax: &'a mut [f32],
    /// For entry `i`, the index in the caller's array of the ray it holds.
    pub index: &'a mut [u32],
}

impl<'a> Wavefront<'a> {
    /// Gather `rays` in the order of `order` (indices into `rays`).
    pub fn gather(
        arena: &'a Bump,
        rays: &[Ray],
        order: impl ExactSizeIterator<Item = u32>,
    ) -> Self {
        let n = order.len();
        let f = || arena.alloc_slice_fill_copy(n, 0f32);
        let wf = Wavefront {
            org: [f(), f(), f()],
            dir: [f(), f(), f()],
            tmin: f(),
            tmax: f(),
            index: arena.alloc_slice_fill_copy(n, 0u32),
        };
        for (i, k) in order.enumerate() {
            let r = &rays[k as usize];
            for a in 0..3 {
                wf.org[a][i] = r.org[a];
                wf.dir[a][i] = r.dir[a];
            }
            wf.tmin[i] = r.tmin;
            wf.tmax[i] = r.tmax;
            wf.index[i] = k;
        }
        wf
    }

    /// The number of rays.
    pub fn len(&self) -> usize {
        self.index.len()
    }

    /// Whether the batch holds no ray.
    pub fn is_empty(&self) -> bool {
        self.index.is_empty()
    }

    /// Entry `i` as a ray (the caller's ray `index[i]`).
    #[inline]
    pub fn ray(&self, i: usize) -> Ray {
        Ray::new(
            Vec3::new(self.org[0][i], self.org[1][i], self.org[2][i]),
            Vec3::new(self.dir[0][i], self.dir[1][i], self.dir[2][i]),
            self.tmin[i],
            self.tmax[i],
        )
    }
}

/// The coherence measure of a batch: the mean extent of the unit
/// directions over runs of 8 consecutive rays, sampled on every fourth run.
/// Primary and shadow sets in pixel order measure well below
/// [`COHERENT_BELOW`], diffuse and random sets far above.
pub fn direction_spread(rays: &[Ray]) -> f32 {
    let mut sum = 0.0;
    let mut runs = 0;
    for run in rays.chunks(LANES).step_by(4) {
        let mut b = Aabb::EMPTY;
        for r in run {
            b = b.grow(r.dir.normalize_or_zero());
        }
        let e = b.extent();
        sum += e.x + e.y + e.z;
        runs += 1;
    }
    if runs == 0 { 0.0 } else { sum / runs as f32 }
}

/// Below this [`origin_spread`] a batch whose directions are spread (rays
/// leaving a surface in all directions, as diffuse bounces of a primary
/// set) is still traced as packets: its packets start in one subtree and
/// part ways there, and the packet kernel's per-subtree lane masks make that
/// pay. Measured (tests/packets.rs, 256 x 256 sets of a terrain and the
/// bunny): diffuse batches 0.03-0.12, random 0.78-0.81; on the bunny at
/// 1024 x 1024, as packets instead of single rays, diffuse +21% (fast) /
/// +23% (watertight), random -13% / -14% (bvh8, 2 threads, CPU-seconds
/// clock).
pub const ORIGINS_CLOSE_BELOW: f32 = 0.2;

/// How close the origins of consecutive rays lie: the median extent of
/// runs of 8 consecutive origins, sampled on every fourth run, over the
/// extent of all the batch's origins (summed over the axes; non-finite
/// origins left out). 0 for a common origin, near 1 for origins scattered
/// through the batch's box. The median, not the mean: a diffuse set's runs
/// jump where the primary rays behind them left the mesh, and a batch's few
/// such runs must not decide.
pub fn origin_spread(rays: &[Ray]) -> f32 {
    let mut all = Aabb::EMPTY;
    for r in rays {
        if r.org.is_finite() {
            all = all.grow(r.org);
        }
    }
    let e = all.extent();
    let total = e.x + e.y + e.z;
    if all.is_empty() || total <= 0.0 || !total.is_finite() {
        return 0.0;
    }
    let mut ext = [0f32; BATCH / LANES / 4];
    let mut runs = 0;
    for run in rays.chunks(LANES).step_by(4).take(ext.len()) {
        let mut b = Aabb::EMPTY;
        for r in run.iter().filter(|r| r.org.is_finite()) {
            b = b.grow(r.org);
        }
        if !b.is_empty() {
            let e = b.extent();
            ext[runs] = (e.x + e.y + e.z) / total;
            runs += 1;
        }
    }
    if runs == 0 {
        return 0.0;
    }
    let ext = &mut ext[..runs];
    *ext.select_nth_unstable_by(runs / 2, f32::total_cmp).1
}

/// Spread the bits of a 7-bit value to every third bit.
#[inline]
fn part1by2(x: u32) -> u64 {
    let mut x = x as u64 & 0x7f;
    x = (x | (x << 8)) & 0x0000_f00f;
    x = (x | (x << 4)) & 0x000c_30c3;
    x = (x | (x << 2)) & 0x0024_9249;
    x
}

/// The sort key of a ray: octant (3 bits, the sign bits of the direction,
/// which are those of its inverse), the origin's Morton code (7 bits per
/// axis), the direction's (9 bits per axis, the direction scaled by its
/// largest component), then the index (12 bits).
#[inline]
fn key(r: &Ray, lo: Vec3, scale: Vec3, index: u32) -> u64 {
    let d = r.dir;
    let oct = (d.x.is_sign_negative() as u64)
        | (d.y.is_sign_negative() as u64) << 1
        | (d.z.is_sign_negative() as u64) << 2;
    let q = ((r.org - lo) * scale).clamp(Vec3::ZERO, Vec3::splat(127.0));
    let morton_o = part1by2(q.x as u32) | part1by2(q.y as u32) << 1 | part1by2(q.z as u32) << 2;
    let m = d.abs().max_element();
    let dq = ((d / m) * 255.5 + 255.5).clamp(Vec3::ZERO, Vec3::splat(511.0));
    let morton_d =
        part1by3x9(dq.x as u32) | part1by3x9(dq.y as u32) << 1 | part1by3x9(dq.z as u32) << 2;
    (oct << 60) | (morton_o << 39) | (morton_d << 12) | (index as u64 & 0xfff)
}

/// Spread the bits of a 10-bit value to every third bit.
#[inline]
fn part1by3x9(x: u32) -> u64 {
    let mut x = x & 0x3ff;
    x = (x | (x << 16)) & 0x0300_00ff;
    x = (x | (x << 8)) & 0x0300_f00f;
    x = (x | (x << 4)) & 0x030c_30c3;
    x = (x | (x << 2)) & 0x0924_9249;
    x as u64
}

/// LSD radix sort of `keys` on bits 12..64 (the index in the low 12 bits is
/// unique, so the order is total), 8 bits a pass; passes in which every key
/// has the same digit are skipped (the octant of a primary set, say).
pub fn radix_sort(keys: &mut [u64], scratch: &mut [u64]) {
    assert_eq!(keys.len(), scratch.len());
    let mut src: &mut [u64] = keys;
    let mut dst: &mut [u64] = scratch;
    let mut swapped = false;
    for shift in (12..64).step_by(8) {
        let mut count = [0usize; 256];
        for &k in src.iter() {
            count[((k >> shift) & 0xff) as usize] += 1;
        }
        if count.contains(&src.len()) {
            continue;
        }
        let mut sum = 0;
        for c in count.iter_mut() {
            let n = *c;
            *c = sum;
            sum += n;
        }
        for &k in src.iter() {
            let d = ((k >> shift) & 0xff) as usize;
            dst[count[d]] = k;
            count[d] += 1;
        }
        std::mem::swap(&mut src, &mut dst);
        swapped = !swapped;
    }
    if swapped {
        // the sorted keys are in `scratch`
        dst.copy_from_slice(src);
    }
}

/// Sort a batch of rays: the order, as indices into `rays`.
pub fn sort_batch<'a>(arena: &'a Bump, rays: &[Ray]) -> &'a [u64] {
    let mut b = Aabb::EMPTY;
    for r in rays {
        if r.org.is_finite() {
            b = b.grow(r.org);
        }
    }
    let (lo, scale) = if b.is_empty() {
        (Vec3::ZERO, Vec3::ZERO)
    } else {
        let e = b.extent().max(Vec3::splat(f32::MIN_POSITIVE));
        (b.min, Vec3::splat(127.99) / e)
    };
    let keys = arena.alloc_slice_fill_iter(
        rays.iter()
            .enumerate()
            .map(|(i, r)| key(r, lo, scale, i as u32)),
    );
    let scratch = arena.alloc_slice_fill_copy(keys.len(), 0u64);
    radix_sort(keys, scratch);
    keys
}

/// Trace up to [`BATCH`] rays into `out` (the batch's order; `conv` turns a
/// hit into the answer type) by the policy ([`StreamPolicy`]): `Auto`
/// traces the batch as packets of 8 in the given order when it is coherent
/// (the caller says so with `coherent`, as for primary rays in tile order,
/// or [`direction_spread`] measures below [`COHERENT_BELOW`]), one ray at a
/// time when not; `Sorted` sorts it into a wavefront (octant, then Morton
/// order of origin and direction, [`sort_batch`]) in `arena` and cuts it
/// into packets of one octant; `Packets` and `Single` force one kernel.
/// The one batch kernel of the stream mode and of the renderer.
pub fn trace_batch<A: Intersector, const ANY_HIT: bool, O>(
    accel: &A,
    arena: &mut Bump,
    rays: &[Ray],
    out: &mut [O],
    coherent: bool,
    policy: StreamPolicy,
    conv: impl Fn(&Hit) -> O,
) {
    assert!(rays.len() <= BATCH && rays.len() == out.len());
    let policy = match policy {
        StreamPolicy::Auto
            if coherent
                || direction_spread(rays) < COHERENT_BELOW
                || origin_spread(rays) < ORIGINS_CLOSE_BELOW =>
        {
            StreamPolicy::Packets
        }
        StreamPolicy::Auto => StreamPolicy::Single,
        p => p,
    };
    match policy {
        StreamPolicy::Single => {
            for (r, o) in rays.iter().zip(out.iter_mut()) {
                *o = conv(&accel.trace1::<ANY_HIT>(r));
            }
            return;
        }
        StreamPolicy::Packets => {
            for (r8, o8) in rays.chunks(LANES).zip(out.chunks_mut(LANES)) {
                let p = Packet8::new(r8);
                let mut hits = [Hit::MISS; LANES];
                accel.trace8::<ANY_HIT>(&p, &mut hits);
                for (o, h) in o8.iter_mut().zip(&hits) {
                    *o = conv(h);
                }
            }
            return;
        }
        _ => {}
    }
    arena.reset();
    let keys = sort_batch(arena, rays);
    let wf = Wavefront::gather(arena, rays, keys.iter().map(|k| (*k & 0xfff) as u32));
    let n = wf.len();
    // Cut into packets of up to 8 rays of one octant.
    let octant = |i: usize| keys[i] >> 60;
    let mut start = 0;
    let cols = [
        &*wf.org[0],
        &*wf.org[1],
        &*wf.org[2],
        &*wf.dir[0],
        &*wf.dir[1],
        &*wf.dir[2],
        &*wf.tmin,
        &*wf.tmax,
    ];
    while start < n {
        let o = octant(start);
        let mut end = start + 1;
        while end < n && end - start < LANES && octant(end) == o {
            end += 1;
        }
        let p = Packet8::from_soa(cols, start, end - start);
        let mut hits = [Hit::MISS; LANES];
        accel.trace8::<ANY_HIT>(&p, &mut hits);
        for (l, i) in (start..end).enumerate() {
            out[wf.index[i] as usize] = conv(&hits[l]);
        }
        start = end;
    }
}

/// Answers of a ray set as sorted wavefronts, in parallel: `conv` turns a
/// hit into the answer type (`Hit` for closest-hit, `bool` for any-hit).
pub fn trace<A: Intersector, const ANY_HIT: bool, O: Send>(
    accel: &A,
    rays: &[Ray],
    out: &mut [O],
    policy: StreamPolicy,
    conv: impl Fn(&Hit) -> O + Sync,
) {
    assert_eq!(rays.len(), out.len());
    out.par_chunks_mut(BATCH)
        .zip(rays.par_chunks(BATCH))
        .for_each(|(o, r)| {
            ARENA.with_borrow_mut(|arena| {
                trace_batch::<A, ANY_HIT, O>(accel, arena, r, o, false, policy, &conv);
            })
        });
}

/// Answers of a ray set by packets of 8 consecutive rays, unsorted, in
/// parallel (the `packet` mode).
pub fn trace_packets<A: Intersector, const ANY_HIT: bool, O: Send>(
    accel: &A,
    rays: &[Ray],
    out: &mut [O],
    conv: impl Fn(&Hit) -> O + Sync,
) {
    assert_eq!(rays.len(), out.len());
    const G: usize = super::GROUP * LANES;
    let groups = accel.traces_groups();
    out.par_chunks_mut(super::driver::CHUNK)
        .zip(rays.par_chunks(super::driver::CHUNK))
        .for_each(|(o, r)| {
            if !groups {
                for (oc, rc) in o.chunks_mut(LANES).zip(r.chunks(LANES)) {
                    let p = Packet8::new(rc);
                    let mut h = [Hit::MISS; LANES];
                    accel.trace8::<ANY_HIT>(&p, &mut h);
                    for (x, y) in oc.iter_mut().zip(&h) {
                        *x = conv(y);
                    }
                }
                return;
            }
            for (og, rg) in o.chunks_mut(G).zip(r.chunks(G)) {
                let ps: [Packet8; super::GROUP] = std::array::from_fn(|g| {
                    Packet8::new(
                        rg.get(g * LANES..rg.len().min((g + 1) * LANES))
                            .unwrap_or(&[]),
                    )
                });
                let mut h = [[Hit::MISS; LANES]; super::GROUP];
                accel.trace_group::<ANY_HIT>(&ps, &mut h);
                for (x, y) in og.iter_mut().zip(h.iter().flatten()) {
                    *x = conv(y);
                }
            }
        });
}

/// [`trace_packets`] over a ray set already in SoA form ([`SoaRays`]): the
/// packets are loads, not transposes. The same answers as
/// [`trace_packets`] of the same rays, bit for bit.
pub fn trace_packets_soa<A: Intersector, const ANY_HIT: bool, O: Send>(
    accel: &A,
    rays: &SoaRays,
    out: &mut [O],
    conv: impl Fn(&Hit) -> O + Sync,
) {
    assert_eq!(rays.len(), out.len());
    const G: usize = super::GROUP * LANES;
    let per_task = super::driver::CHUNK / LANES;
    let groups = accel.traces_groups();
    out.par_chunks_mut(super::driver::CHUNK)
        .enumerate()
        .for_each(|(task, o)| {
            if !groups {
                for (j, oc) in o.chunks_mut(LANES).enumerate() {
                    let p = rays.packet(task * per_task + j);
                    let mut h = [Hit::MISS; LANES];
                    accel.trace8::<ANY_HIT>(&p, &mut h);
                    for (x, y) in oc.iter_mut().zip(&h) {
                        *x = conv(y);
                    }
                }
                return;
            }
            for (j, og) in o.chunks_mut(G).enumerate() {
                let k0 = task * per_task + j * super::GROUP;
                let ps: [Packet8; super::GROUP] = std::array::from_fn(|g| {
                    if k0 + g < rays.packets() {
                        rays.packet(k0 + g)
                    } else {
                        Packet8::new(&[])
                    }
                });
                let mut h = [[Hit::MISS; LANES]; super::GROUP];
                accel.trace_group::<ANY_HIT>(&ps, &mut h);
                for (x, y) in og.iter_mut().zip(h.iter().flatten()) {
                    *x = conv(y);
                }
            }
        });
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn radix_sort_matches_comparison_sort() {
        let mut x = 0x9e37_79b9_7f4a_7c15u64;
        for n in [0usize, 1, 2, 7, 100, 4096] {
            let mut keys: Vec<u64> = (0..n)
                .map(|i| {
                    x ^= x << 13;
                    x ^= x >> 7;
                    x ^= x << 17;
                    // few distinct high digits, like real keys
                    (x & 0xf0ff_ff00_0000_0000) | ((x >> 20) & 0x0000_00ff_ffff_f000) | i as u64
                })
                .collect();
            let mut want = keys.clone();
            want.sort_unstable();
            let mut scratch = vec![0; n];
            radix_sort(&mut keys, &mut scratch);
            assert_eq!(keys, want);
        }
    }

    #[test]
    fn morton_spreads_bits() {
        assert_eq!(part1by3x9(0b111), 0b1001001);
        assert_eq!(part1by3x9(0x3ff), 0x0924_9249);
        assert_eq!(part1by2(0x7f), 0x0004_9249);
    }
}
