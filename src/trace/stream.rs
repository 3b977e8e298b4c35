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
//! 3. [`StreamPolicy::Sorted`]: the cheap sort ([`sort_keys32`]): a 32-bit
//!    key per ray computed 8 rays at a time — the direction octant (3 bits),
//!    a 15-bit Morton code of the coordinates that vary within the batch
//!    (origin and octahedral direction, each quantised in the batch's
//!    bounds, [`KeyFrame`]; a common origin gives all the bits to the
//!    direction), the ray's index in the low 12 bits — two 9-bit LSD radix
//!    passes, and the sorted keys are the permutation: packets of up to 8
//!    rays of one octant are gathered through it, the answers scattered
//!    back through it (no SoA copy of the batch). The first sort
//!    ([`StreamPolicy::Sorted64`]: 64-bit keys, up to 7 passes, a SoA
//!    [`Wavefront`] gathered and scattered) stays to measure against.
//! 4. the answers in the caller's order.
//!
//! **Where sorting pays: nowhere measured yet, so `Auto` does not sort.**
//! Bunny, bvh8, fast test, 1024² sets, 2 threads, CPU-seconds clock (load
//! 4.2-5.3 from two other builds; Mrays per CPU-second, 5 interleaved
//! passes; `strahl bench MESH --mode stream --clock cpu --variant
//! stream=sorted ...`, `--shuffle` for the shuffled sets):
//!
//! | set | packets in order | single | sorted (32-bit) | sorted-64 |
//! |---|---:|---:|---:|---:|
//! | primary | 27.2 | 12.1 | 14.7 | 11.2 |
//! | shadow | 14.5 | 7.0 | 10.7 | 8.3 |
//! | diffuse | 7.5 | 5.9 | 4.0 | 4.8 |
//! | random | 4.5 | 4.9 | 2.2 | 2.3 |
//! | primary, shuffled | 5.1 | 7.0 | 5.4 | 4.5 |
//! | shadow, shuffled | 1.8 | 4.8 | 3.4 | 3.8 |
//! | diffuse, shuffled | 4.1 | 4.7 | 2.0 | 2.4 |
//!
//! The cheap sort is 1.3x the first one's speed on coherent sets, and
//! the renderer's sorted wavefronts 1.5x (card 16 spp, 1 thread, CPU s:
//! tile-order packets 0.50, sorted 0.59, sorted-64 0.89; whitted-pov 4 spp:
//! 0.89, 0.96, 1.44; images identical), but sorted packets never beat the
//! better of packets in the given order and single rays: the sets and the
//! renderer's tile wavefronts arrive in an order at least as coherent as a
//! batch's sort can make, and a shuffled set's batch of 4096 rays is too
//! sparse (its sorted packets span about 1/22 of the image a side, 46
//! pixels at 1024², where a row's packet spans 8). The sort alone (keys
//! and radix) takes 12-17 ns a ray (CPU), most of it the first read of
//! the rays from memory, which the trace pays anyway.

use super::{Intersector, PacketWidth};
use crate::math::packet::{LANES, Packet8, SoaRays};
use crate::math::{Aabb, Hit, Ray};
use bumpalo::Bump;
use glam::Vec3;
use rayon::prelude::*;
use wide::f32x8;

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
    /// Always sorted (32-bit keys, two radix passes, an index permutation:
    /// [`sort_keys32`]) and cut into packets of one octant.
    Sorted,
    /// The first sort, to measure against: 64-bit keys, up to 7 radix
    /// passes, the rays gathered into a SoA [`Wavefront`].
    Sorted64,
    /// Always packets, in the given order.
    Packets,
    /// Always single rays.
    Single,
}

crate::named_enum!(StreamPolicy, "stream policy", [
    Auto => "auto", Sorted => "sorted", Sorted64 => "sorted-64", Packets => "packets",
    Single => "single",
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
/// pay. Measured (tests/suite/packets.rs, 256 x 256 sets of a terrain and the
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
    lsd_radix::<u64, 256>(keys, scratch, (12..64).step_by(8));
}

/// The one LSD radix sort of both key widths: stable passes over the
/// digits `(key >> shift) & (B - 1)` for each shift in order, a pass
/// skipped where every key has the same digit; the sorted keys end in
/// `keys`.
fn lsd_radix<K: Copy + Into<u64>, const B: usize>(
    keys: &mut [K],
    scratch: &mut [K],
    shifts: impl IntoIterator<Item = u32>,
) {
    assert_eq!(keys.len(), scratch.len());
    let digit = |k: K, shift: u32| (k.into() >> shift) as usize & (B - 1);
    let mut src: &mut [K] = keys;
    let mut dst: &mut [K] = scratch;
    let mut swapped = false;
    for shift in shifts {
        let mut count = [0u32; B];
        for &k in src.iter() {
            count[digit(k, shift)] += 1;
        }
        if count.contains(&(src.len() as u32)) {
            continue;
        }
        let mut sum = 0;
        for c in count.iter_mut() {
            let n = *c;
            *c = sum;
            sum += n;
        }
        for &k in src.iter() {
            let d = digit(k, shift);
            dst[count[d] as usize] = k;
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

/// Where the 32-bit key's index ends: bits 0..12 hold the ray's index in
/// its batch, bits 12..14 are zero, bits 14..29 the Morton code, bits
/// 29..32 the octant.
const KEY32_LOW: u32 = 14;
/// Bits of the Morton code in a 32-bit key.
const MORTON_BITS: u32 = 15;

/// Deposit the low bits of `x` at the set bits of `mask`, lowest first
/// (BMI2's `pdep` where the build has it).
#[inline(always)]
fn deposit(x: u32, mask: u32) -> u32 {
    #[cfg(all(target_arch = "x86_64", target_feature = "bmi2"))]
    {
        // SAFETY: the build enables BMI2.
        unsafe { std::arch::x86_64::_pdep_u32(x, mask) }
    }
    #[cfg(not(all(target_arch = "x86_64", target_feature = "bmi2")))]
    {
        let (mut m, mut out, mut bit) = (mask, 0u32, 0);
        while m != 0 {
            let low = m & m.wrapping_neg();
            if x >> bit & 1 != 0 {
                out |= low;
            }
            bit += 1;
            m &= m - 1;
        }
        out
    }
}

/// How a batch's keys are made ([`keys32`]): the five coordinates' lower
/// bounds, their scales to cells, and where each coordinate's bits go in
/// the Morton code.
#[derive(Clone, Copy, Debug)]
pub struct KeyFrame {
    lo: [f32; 5],
    scale: [f32; 5],
    /// The Morton code's bits of each coordinate (none for a coordinate
    /// without extent: a common origin, a plane of origins).
    mask: [u32; 5],
    /// The number of coordinates with an extent, which share the bits.
    pub dims: u32,
}

/// The frame is measured on every `FRAME_STRIDE`-th ray (coordinates
/// beyond the sample's bounds clamp to the outer cells).
const FRAME_STRIDE: usize = 4;

/// Eight rays' rows (ox, oy, oz, dx, dy, dz, tmin, tmax) from a run of up
/// to 8 rays (a short run repeats its first ray).
#[inline(always)]
fn rows8(r8: &[Ray]) -> [f32x8; 8] {
    f32x8::transpose(std::array::from_fn(|l| {
        let r = r8.get(l).unwrap_or(&r8[0]);
        f32x8::new([
            r.org.x, r.org.y, r.org.z, r.dir.x, r.dir.y, r.dir.z, r.tmin, r.tmax,
        ])
    }))
}

/// The five sort coordinates of 8 rays' rows: the origin and the
/// octahedral coordinates of the direction, `|dx| / |d|_1`, `|dy| / |d|_1`
/// (with the octant, they name the direction).
#[inline(always)]
fn coords5x8(rows: &[f32x8; 8]) -> [f32x8; 5] {
    let (ax, ay, az) = (rows[3].abs(), rows[4].abs(), rows[5].abs());
    let inv = f32x8::ONE / (ax + ay + az);
    [rows[0], rows[1], rows[2], ax * inv, ay * inv]
}

impl KeyFrame {
    /// The frame of a batch: the bounds of its finite coordinates, measured
    /// 8 rays at a time on every `FRAME_STRIDE`-th run of 8.
    pub fn new(rays: &[Ray]) -> Self {
        let mut lo = [f32x8::splat(f32::INFINITY); 5];
        let mut hi = [f32x8::splat(f32::NEG_INFINITY); 5];
        for r8 in rays.chunks(LANES).step_by(FRAME_STRIDE) {
            let rows = rows8(r8);
            let c = coords5x8(&rows);
            let mut ok = c[0].is_finite();
            for x in &c[1..] {
                ok &= x.is_finite();
            }
            for j in 0..5 {
                lo[j] = ok.select(c[j], lo[j]).fast_min(lo[j]);
                hi[j] = ok.select(c[j], hi[j]).fast_max(hi[j]);
            }
        }
        let rmin = |v: f32x8| v.to_array().into_iter().fold(f32::INFINITY, f32::min);
        let rmax = |v: f32x8| v.to_array().into_iter().fold(f32::NEG_INFINITY, f32::max);
        let lo = lo.map(rmin);
        let hi = hi.map(rmax);
        // an extent below the coordinates' own rounding is none
        let active: [bool; 5] =
            std::array::from_fn(|j| hi[j] - lo[j] > 1e-6 * lo[j].abs().max(hi[j].abs()));
        let k = active.iter().filter(|a| **a).count() as u32;
        let bits = MORTON_BITS.checked_div(k).unwrap_or(0);
        let cells = (1u32 << bits) as f32;
        let mut mask = [0u32; 5];
        let mut i = 0;
        for j in 0..5 {
            if active[j] {
                for b in 0..bits {
                    mask[j] |= 1 << (b * k + i);
                }
                i += 1;
            }
        }
        let scale = std::array::from_fn(|j| {
            if active[j] {
                cells * 0.9999 / (hi[j] - lo[j])
            } else {
                0.0
            }
        });
        KeyFrame {
            lo: lo.map(|x| if x.is_finite() { x } else { 0.0 }),
            scale,
            mask,
            dims: k,
        }
    }
}

/// The 32-bit sort keys of a batch (the cheap sort of [`StreamPolicy::Sorted`]),
/// computed 8 rays at a time: the direction octant (3 bits, the sign bits
/// of the direction, which are those of its inverse), then a 15-bit Morton
/// code of the coordinates that vary within the batch ([`KeyFrame`]: origin
/// and octahedral direction, each quantised in the batch's bounds; all 15
/// bits go to the direction where the origin is common, as for camera
/// rays), then the ray's index (12 bits). Non-finite coordinates quantise
/// to cell 0 (their rays are answered as misses by every kernel whatever
/// their packet).
pub fn keys32<'a>(arena: &'a Bump, rays: &[Ray], f: &KeyFrame) -> &'a mut [u32] {
    assert!(rays.len() <= BATCH);
    let keys = arena.alloc_slice_fill_copy(rays.len(), 0u32);
    let lo = f.lo.map(f32x8::splat);
    let scale = f.scale.map(f32x8::splat);
    let top = f32x8::splat(32767.0);
    for (c, (r8, k8)) in rays.chunks(LANES).zip(keys.chunks_mut(LANES)).enumerate() {
        let rows = rows8(r8);
        let x = coords5x8(&rows);
        // NaN: max/min return their second operand, so NaN becomes 0
        let q: [[i32; LANES]; 5] = std::array::from_fn(|j| {
            ((x[j] - lo[j]) * scale[j])
                .fast_max(f32x8::ZERO)
                .fast_min(top)
                .fast_trunc_int()
                .to_array()
        });
        let oct = (
            rows[3].to_bitmask(),
            rows[4].to_bitmask(),
            rows[5].to_bitmask(),
        );
        for (l, k) in k8.iter_mut().enumerate() {
            let mut m = 0;
            for (qj, mj) in q.iter().zip(&f.mask) {
                m |= deposit(qj[l] as u32, *mj);
            }
            let o = (oct.0 >> l & 1) | (oct.1 >> l & 1) << 1 | (oct.2 >> l & 1) << 2;
            *k = o << 29 | m << KEY32_LOW | (c * LANES + l) as u32;
        }
    }
    keys
}

/// LSD radix sort of 32-bit keys on bits `KEY32_LOW..32` (18 bits, two
/// passes of 9; a pass in which every key has the same digit is skipped),
/// stable, so keys with equal high bits stay in index order.
pub fn radix_sort32(keys: &mut [u32], scratch: &mut [u32]) {
    lsd_radix::<u32, 512>(keys, scratch, [KEY32_LOW, KEY32_LOW + 9]);
}

/// The cheap sort of a batch: [`keys32`] in the batch's [`KeyFrame`], then
/// [`radix_sort32`]; the sorted keys' low 12 bits are the permutation
/// (indices into `rays`), the top 3 the octant.
pub fn sort_keys32<'a>(arena: &'a Bump, rays: &[Ray], f: &KeyFrame) -> &'a [u32] {
    let keys = keys32(arena, rays, f);
    let scratch = arena.alloc_slice_fill_copy(keys.len(), 0u32);
    radix_sort32(keys, scratch);
    keys
}

/// Trace up to [`BATCH`] rays into `out` (the batch's order; `conv` turns a
/// hit into the answer type) by the policy ([`StreamPolicy`]): `Auto`
/// traces the batch as packets of 8 in the given order when it is coherent
/// (the caller says so with `coherent`, as for primary rays in tile order,
/// or [`direction_spread`] measures below [`COHERENT_BELOW`]), one ray at a
/// time when not; `Sorted` sorts it ([`sort_keys32`], in `arena`) and
/// cuts it into packets of one octant (`Sorted64` with the first sort,
/// [`sort_batch`], into a SoA [`Wavefront`]); `Packets` and `Single` force
/// one kernel.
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
    if policy == StreamPolicy::Sorted {
        let keys = sort_keys32(arena, rays, &KeyFrame::new(rays));
        let n = keys.len();
        let mut start = 0;
        while start < n {
            let o = keys[start] >> 29;
            let mut end = start + 1;
            while end < n && end - start < LANES && keys[end] >> 29 == o {
                end += 1;
            }
            let mut r8 = [Ray::new(Vec3::ZERO, Vec3::X, 0.0, -1.0); LANES];
            for (l, k) in keys[start..end].iter().enumerate() {
                r8[l] = rays[(k & 0xfff) as usize];
            }
            let p = Packet8::new(&r8[..end - start]);
            let mut hits = [Hit::MISS; LANES];
            accel.trace8::<ANY_HIT>(&p, &mut hits);
            for (k, h) in keys[start..end].iter().zip(&hits) {
                out[(k & 0xfff) as usize] = conv(h);
            }
            start = end;
        }
        return;
    }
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

/// Answers of a ray set by packets of `V::LANES` (8 or 16) consecutive
/// rays, unsorted, in parallel (the `packet` and `packet16` modes).
pub fn trace_packets<A: Intersector, V: PacketWidth, const ANY_HIT: bool, O: Send>(
    accel: &A,
    rays: &[Ray],
    out: &mut [O],
    conv: impl Fn(&Hit) -> O + Sync,
) {
    assert_eq!(rays.len(), out.len());
    const G: usize = super::GROUP * LANES;
    let groups = V::LANES == LANES && accel.traces_groups();
    out.par_chunks_mut(super::driver::CHUNK)
        .zip(rays.par_chunks(super::driver::CHUNK))
        .for_each(|(o, r)| {
            if !groups {
                for (oc, rc) in o.chunks_mut(V::LANES).zip(r.chunks(V::LANES)) {
                    let p = V::pack(rc);
                    let mut h = [Hit::MISS; 16];
                    V::trace::<A, ANY_HIT>(accel, &p, &mut h[..V::LANES]);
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

/// [`trace_packets`] over a ray set already in SoA form ([`SoaRays`] of
/// the packet width `V`): the packets are loads, not transposes. The same
/// answers as [`trace_packets`] of the same rays, bit for bit.
pub fn trace_packets_soa<A: Intersector, V: PacketWidth, const ANY_HIT: bool, O: Send>(
    accel: &A,
    rays: &SoaRays<V>,
    out: &mut [O],
    conv: impl Fn(&Hit) -> O + Sync,
) {
    assert_eq!(rays.len(), out.len());
    let per_task = super::driver::CHUNK / V::LANES;
    if accel.traces_groups()
        && let Some(rays) = (rays as &dyn std::any::Any).downcast_ref::<SoaRays<f32x8>>()
    {
        return trace_groups_soa::<A, ANY_HIT, O>(accel, rays, out, conv);
    }
    out.par_chunks_mut(super::driver::CHUNK)
        .enumerate()
        .for_each(|(task, o)| {
            for (j, oc) in o.chunks_mut(V::LANES).enumerate() {
                let p = rays.packet(task * per_task + j);
                let mut h = [Hit::MISS; 16];
                V::trace::<A, ANY_HIT>(accel, &p, &mut h[..V::LANES]);
                for (x, y) in oc.iter_mut().zip(&h) {
                    *x = conv(y);
                }
            }
        });
}

/// [`trace_packets_soa`] for a structure that traces groups of packets as
/// one ([`Intersector::traces_groups`]).
fn trace_groups_soa<A: Intersector, const ANY_HIT: bool, O: Send>(
    accel: &A,
    rays: &SoaRays,
    out: &mut [O],
    conv: impl Fn(&Hit) -> O + Sync,
) {
    const G: usize = super::GROUP * LANES;
    let per_task = super::driver::CHUNK / LANES;
    out.par_chunks_mut(super::driver::CHUNK)
        .enumerate()
        .for_each(|(task, o)| {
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

    fn rays(n: usize, seed: u64, common_origin: bool) -> Vec<Ray> {
        let mut rng = crate::math::rng::SplitMix64::new(seed);
        (0..n)
            .map(|_| {
                let o = if common_origin {
                    Vec3::new(1.0, -2.0, 3.0)
                } else {
                    rng.point_in(Vec3::splat(-5.0), Vec3::splat(5.0))
                };
                Ray::new(o, rng.unit_vector(), 0.0, f32::INFINITY)
            })
            .collect()
    }

    #[test]
    fn radix_sort32_matches_comparison_sort() {
        let arena = Bump::new();
        for n in [0usize, 1, 2, 7, 9, 100, 4096] {
            for common in [false, true] {
                let rs = rays(n, n as u64 + 3, common);
                let f = KeyFrame::new(&rs);
                let want = if n < 2 {
                    0
                } else if common {
                    2
                } else {
                    5
                };
                assert_eq!(f.dims, want, "n {n}");
                let mut keys = keys32(&arena, &rs, &f).to_vec();
                // the low 12 bits are the index: a permutation
                assert!(
                    keys.iter()
                        .enumerate()
                        .all(|(i, k)| (k & 0xfff) as usize == i)
                );
                let mut want = keys.clone();
                want.sort_unstable();
                let mut scratch = vec![0; n];
                radix_sort32(&mut keys, &mut scratch);
                assert_eq!(keys, want);
            }
        }
    }

    #[test]
    fn keys32_follow_the_octant_and_the_direction() {
        let arena = Bump::new();
        // a common origin: the Morton code is the direction's alone, so
        // rays along one direction share every key bit above the index
        let mut rs = rays(64, 7, true);
        rs[5].dir = Vec3::new(0.3, -0.4, 0.5);
        rs[9].dir = Vec3::new(0.6, -0.8, 1.0);
        let f = KeyFrame::new(&rs);
        let k = keys32(&arena, &rs, &f);
        assert_eq!(k[5] >> KEY32_LOW, k[9] >> KEY32_LOW);
        assert_eq!(k[5] >> 29, 0b010);
        // NaN and infinite rays still get a key (cell 0 where non-finite)
        rs[1].org = Vec3::NAN;
        rs[2].dir = Vec3::new(f32::INFINITY, 0.0, 0.0);
        let f = KeyFrame::new(&rs);
        let k = keys32(&arena, &rs, &f);
        assert_eq!(k[1] & 0xfff, 1);
        assert_eq!(k[2] & 0xfff, 2);
    }

    #[test]
    fn deposit_is_pdep() {
        assert_eq!(deposit(0b101, 0b1001_0010), 0b1000_0010);
        assert_eq!(deposit(0xffff_ffff, 0x8421_0842), 0x8421_0842);
        assert_eq!(deposit(0, u32::MAX), 0);
    }

    #[test]
    fn morton_spreads_bits() {
        assert_eq!(part1by3x9(0b111), 0b1001001);
        assert_eq!(part1by3x9(0x3ff), 0x0924_9249);
        assert_eq!(part1by2(0x7f), 0x0004_9249);
    }
}
