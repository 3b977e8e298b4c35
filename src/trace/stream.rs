//! Streams: a ray set traced as sorted SoA wavefronts cut into packets.
//!
//! A ray set is split into batches of [`BATCH`] rays (sized so that a
//! batch's SoA arrays and answers stay in L2), traced in parallel with
//! rayon, each worker with its own bumpalo arena, reset per batch and reused
//! (no allocation per batch after the first). Per batch:
//! 1. a key per ray: the direction octant (3 bits), then a Morton code of the
//!    origin quantised to 7 bits per axis in the batch's bounds (21 bits) and
//!    of the direction quantised to 9 bits per axis (27 bits) — with the
//!    ray's index in the low 12 bits, one `u64` sort orders the batch;
//! 2. the sorted rays gathered into a [`Wavefront`] (SoA) in the arena;
//! 3. coherence measured on the sorted batch (the mean extent of the unit
//!    directions within runs of 8): coherent batches are cut into packets of
//!    8 rays of one octant and traced by the packet kernel, incoherent ones
//!    one ray at a time (packets do not pay for incoherent rays: the same
//!    lesson that led Embree 4 to drop streams);
//! 4. the answers scattered back to the caller's order.

use super::Intersector;
use super::packet8::{LANES, Packet8};
use crate::math::{Aabb, Hit, Ray};
use bumpalo::Bump;
use glam::Vec3;
use rayon::prelude::*;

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
    /// By the measured coherence of the sorted batch.
    Auto,
    /// Always packets.
    Packets,
    /// Always single rays (sorted).
    Single,
}

/// A batch of rays in SoA, in sorted order, with their positions in the
/// caller's array.
pub struct Wavefront<'a> {
    pub org: [&'a mut [f32]; 3],
    pub dir: [&'a mut [f32]; 3],
    pub tmin: &'a mut [f32],
    pub tmax: &'a mut [f32],
    pub index: &'a mut [u32],
}

impl<'a> Wavefront<'a> {
    /// Gather `rays` in the order of `order` (indices into `rays`).
    pub fn gather(arena: &'a Bump, rays: &[Ray], order: impl ExactSizeIterator<Item = u32>) -> Self {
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

    pub fn len(&self) -> usize {
        self.index.len()
    }

    pub fn is_empty(&self) -> bool {
        self.index.is_empty()
    }

    #[inline]
    pub fn ray(&self, i: usize) -> Ray {
        Ray::new(
            Vec3::new(self.org[0][i], self.org[1][i], self.org[2][i]),
            Vec3::new(self.dir[0][i], self.dir[1][i], self.dir[2][i]),
            self.tmin[i],
            self.tmax[i],
        )
    }

    /// The mean extent of the unit directions over runs of 8 rays.
    pub fn direction_spread(&self) -> f32 {
        let n = self.len();
        if n == 0 {
            return 0.0;
        }
        let mut sum = 0.0;
        let mut runs = 0;
        for start in (0..n).step_by(LANES) {
            let mut b = Aabb::EMPTY;
            for i in start..(start + LANES).min(n) {
                let d = Vec3::new(self.dir[0][i], self.dir[1][i], self.dir[2][i]).normalize_or_zero();
                b = b.grow(d);
            }
            let e = b.extent();
            sum += e.x + e.y + e.z;
            runs += 1;
        }
        sum / runs as f32
    }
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
    let oct = (d.x.is_sign_negative() as u64) | (d.y.is_sign_negative() as u64) << 1 | (d.z.is_sign_negative() as u64) << 2;
    let q = ((r.org - lo) * scale).clamp(Vec3::ZERO, Vec3::splat(127.0));
    let morton_o = part1by2(q.x as u32) | part1by2(q.y as u32) << 1 | part1by2(q.z as u32) << 2;
    let m = d.abs().max_element();
    let dq = ((d / m) * 255.5 + 255.5).clamp(Vec3::ZERO, Vec3::splat(511.0));
    let morton_d = part1by3x9(dq.x as u32) | part1by3x9(dq.y as u32) << 1 | part1by3x9(dq.z as u32) << 2;
    (oct << 60) | (morton_o << 39) | (morton_d << 12) | (index as u64 & 0xfff)
}

/// Spread the bits of a 9-bit value to every third bit.
#[inline]
fn part1by3x9(x: u32) -> u64 {
    let mut r = 0u64;
    for b in 0..9 {
        r |= (((x >> b) & 1) as u64) << (3 * b);
    }
    r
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
    let keys = arena.alloc_slice_fill_iter(rays.iter().enumerate().map(|(i, r)| key(r, lo, scale, i as u32)));
    keys.sort_unstable();
    keys
}

/// Trace a batch as a sorted wavefront; answers in `out` (the batch's order).
fn trace_batch<A: Intersector, const ANY_HIT: bool>(
    accel: &A,
    arena: &mut Bump,
    rays: &[Ray],
    policy: StreamPolicy,
    out: &mut dyn FnMut(usize, &Hit),
) {
    arena.reset();
    let keys = sort_batch(arena, rays);
    let wf = Wavefront::gather(arena, rays, keys.iter().map(|k| (*k & 0xfff) as u32));
    let packets = match policy {
        StreamPolicy::Packets => true,
        StreamPolicy::Single => false,
        StreamPolicy::Auto => wf.direction_spread() < COHERENT_BELOW,
    };
    let n = wf.len();
    if !packets {
        for i in 0..n {
            let h = accel.trace1::<ANY_HIT>(&wf.ray(i));
            out(wf.index[i] as usize, &h);
        }
        return;
    }
    // Cut into packets of up to 8 rays of one octant.
    let octant = |i: usize| keys[i] >> 60;
    let mut start = 0;
    let cols = [
        &*wf.org[0], &*wf.org[1], &*wf.org[2], &*wf.dir[0], &*wf.dir[1], &*wf.dir[2], &*wf.tmin, &*wf.tmax,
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
            out(wf.index[i] as usize, &hits[l]);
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
        .for_each_init(Bump::new, |arena, (o, r)| {
            trace_batch::<A, ANY_HIT>(accel, arena, r, policy, &mut |i, h| o[i] = conv(h));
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
    out.par_chunks_mut(super::driver::CHUNK)
        .zip(rays.par_chunks(super::driver::CHUNK))
        .for_each(|(o, r)| {
            for (oc, rc) in o.chunks_mut(LANES).zip(r.chunks(LANES)) {
                let p = Packet8::new(rc);
                let mut h = [Hit::MISS; LANES];
                accel.trace8::<ANY_HIT>(&p, &mut h);
                for (x, y) in oc.iter_mut().zip(&h) {
                    *x = conv(y);
                }
            }
        });
}
