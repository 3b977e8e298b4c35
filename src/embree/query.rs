//! Closest-hit and any-hit queries, one body per [`EmbreeMode`].
//!
//! The two queries differ only in the structures handed to Embree, the call
//! and how an answer is read back; a [`Query`] (implemented by [`Closest`] and
//! [`Occluded`]) names those, and a [`Packet`] does the same for one SoA
//! packet type. Each mode is then written once, generic over the query:
//! [`EmbreeScene::single`], [`EmbreeScene::packets`] (8 and 16 lanes) and
//! [`EmbreeScene::stream`], dispatched by [`EmbreeScene::run`]. The calls,
//! structures and strides are exactly those of one hand-written body per
//! query, so the answers (and what Embree is asked to do) are unchanged.

use super::EmbreeScene;
use super::sys::*;
use crate::math::{Hit, Ray};
use rayon::prelude::*;

/// Rays per parallel task; each task processes its chunk in the chosen mode.
pub const CHUNK: usize = 1024;

/// How [`EmbreeScene::intersect`] and [`EmbreeScene::occluded`] hand rays to
/// Embree, within each chunk of [`CHUNK`] rays.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum EmbreeMode {
    /// `rtcIntersect1` / `rtcOccluded1`, one ray at a time.
    #[default]
    Single,
    /// `rtcIntersect8` / `rtcOccluded8` on SoA packets of 8 consecutive rays.
    Packet8,
    /// `rtcIntersect16` / `rtcOccluded16` on SoA packets of 16 consecutive rays.
    Packet16,
    /// `rtcIntersect1M` / `rtcOccluded1M` over the whole chunk.
    Stream,
}

crate::named_enum!(EmbreeMode, "embree mode", [
    Single => "single",
    Packet8 => "packet8",
    Packet16 => "packet16",
    Stream => "stream",
]);

impl EmbreeMode {}

impl EmbreeScene {
    /// The closest hit of every ray, written to `out[i]` for `rays[i]`.
    ///
    /// Chunks of [`CHUNK`] rays run in parallel on rayon's pool, each in
    /// `mode`. `coherent` sets the context flag (`COHERENT`/`INCOHERENT`) of
    /// every call; Embree uses it to choose its stream algorithm.
    ///
    /// # Panics
    /// If `out.len() != rays.len()`.
    pub fn intersect(&self, rays: &[Ray], mode: EmbreeMode, coherent: bool, out: &mut [Hit]) {
        assert_eq!(rays.len(), out.len(), "embree: one hit per ray");
        self.run::<Closest>(rays, mode, coherent, out);
    }

    /// Whether each ray hits anything in its interval, written to `out[i]`.
    /// Parallel and per mode as [`EmbreeScene::intersect`].
    ///
    /// # Panics
    /// If `out.len() != rays.len()`.
    pub fn occluded(&self, rays: &[Ray], mode: EmbreeMode, coherent: bool, out: &mut [bool]) {
        assert_eq!(rays.len(), out.len(), "embree: one answer per ray");
        self.run::<Occluded>(rays, mode, coherent, out);
    }

    /// Query `Q` for every ray: chunks of [`CHUNK`] rays in parallel, each
    /// handed to Embree in `mode` (with per-task packet or stream buffers).
    fn run<Q: Query>(&self, rays: &[Ray], mode: EmbreeMode, coherent: bool, out: &mut [Q::Out]) {
        let chunks = rays.par_chunks(CHUNK).zip(out.par_chunks_mut(CHUNK));
        match mode {
            EmbreeMode::Single => chunks.for_each(|(r, o)| self.single::<Q>(r, coherent, o)),
            EmbreeMode::Packet8 => chunks.for_each_init(Box::<Q::P8>::default, |p, (r, o)| {
                self.packets(&mut **p, r, coherent, o)
            }),
            EmbreeMode::Packet16 => chunks.for_each_init(Box::<Q::P16>::default, |p, (r, o)| {
                self.packets(&mut **p, r, coherent, o)
            }),
            EmbreeMode::Stream => chunks.for_each_init(
                || Vec::with_capacity(CHUNK),
                |s, (r, o)| self.stream::<Q>(s, r, coherent, o),
            ),
        }
    }

    /// [`EmbreeMode::Single`]: `rtcIntersect1` / `rtcOccluded1` per ray.
    fn single<Q: Query>(&self, rays: &[Ray], coherent: bool, out: &mut [Q::Out]) {
        let mut ctx = context(coherent);
        for (r, o) in rays.iter().zip(out) {
            *o = if traceable(r) {
                let mut one = Q::one(rtc_ray(r));
                // SAFETY: the scene is committed; `ctx` and `one` are live,
                // and `one` is 16-byte aligned (`RTCRay`/`RTCHit` are align(16)).
                unsafe { (Q::TRACE1)(self.scene, &mut ctx, &mut one) };
                Q::answer(&one)
            } else {
                Q::Out::MISS
            };
        }
    }

    /// [`EmbreeMode::Packet8`] and [`EmbreeMode::Packet16`]: SoA packets of
    /// `P::N` consecutive rays, untraceable lanes masked out.
    fn packets<P: Packet>(&self, p: &mut P, rays: &[Ray], coherent: bool, out: &mut [P::Out]) {
        let mut ctx = context(coherent);
        for (rays, out) in rays.chunks(P::N).zip(out.chunks_mut(P::N)) {
            // Tail lanes (past `rays.len()`) and invalid rays stay 0: masked.
            let mut valid = ValidMask([0; 16]);
            for (i, r) in rays.iter().enumerate() {
                if traceable(r) {
                    p.set(i, &rtc_ray(r));
                    valid.0[i] = -1;
                }
            }
            if valid.0.iter().any(|&v| v != 0) {
                // SAFETY: the scene is committed; `valid` has 16 >= N lanes,
                // 64-byte aligned, and `p` has the packet type's alignment
                // (32 for 8 lanes, 64 for 16: it lives in a Box of its type).
                unsafe { (P::TRACE)(valid.0.as_ptr(), self.scene, &mut ctx, p) };
            }
            for (i, o) in out.iter_mut().enumerate() {
                *o = if valid.0[i] != 0 {
                    p.answer(i)
                } else {
                    P::Out::MISS
                };
            }
        }
    }

    /// [`EmbreeMode::Stream`]: `rtcIntersect1M` / `rtcOccluded1M` over the
    /// chunk, untraceable rays made inactive.
    fn stream<Q: Query>(
        &self,
        buf: &mut Vec<Q::One>,
        rays: &[Ray],
        coherent: bool,
        out: &mut [Q::Out],
    ) {
        let mut ctx = context(coherent);
        buf.clear();
        buf.extend(
            rays.iter()
                .map(|r| Q::one(if traceable(r) { rtc_ray(r) } else { INACTIVE })),
        );
        let (ptr, m, stride) = (buf.as_mut_ptr(), buf.len() as u32, size_of::<Q::One>());
        // SAFETY: the scene is committed; `buf` holds `m` (<= CHUNK)
        // contiguous, 16-byte aligned structures at `stride`.
        unsafe { (Q::TRACE1M)(self.scene, &mut ctx, ptr, m, stride) };
        for ((one, r), o) in buf.iter().zip(rays).zip(out) {
            *o = if traceable(r) {
                Q::answer(one)
            } else {
                Q::Out::MISS
            };
        }
    }
}

/// The intersection context of every call: `rtcInitIntersectContext`'s, with
/// the coherence flag set from `coherent`.
fn context(coherent: bool) -> RTCIntersectContext {
    let flags = if coherent {
        RTC_INTERSECT_CONTEXT_FLAG_COHERENT
    } else {
        RTC_INTERSECT_CONTEXT_FLAG_INCOHERENT
    };
    RTCIntersectContext {
        flags,
        ..RTCIntersectContext::default()
    }
}

/// A query's answer for one ray, with the answer for a ray not traced.
trait Miss: Copy + Send {
    /// The answer for a ray that is not handed to Embree.
    const MISS: Self;
}

impl Miss for Hit {
    const MISS: Hit = Hit::MISS;
}

impl Miss for bool {
    const MISS: bool = false;
}

/// One kind of query: what Embree is handed and called with, per mode.
trait Query {
    /// The answer for one ray.
    type Out: Miss;
    /// The one-ray structure of `rtc*1` and of the stream calls.
    type One: Copy + Send;
    /// The packet of 8 lanes.
    type P8: Packet<Out = Self::Out> + Default;
    /// The packet of 16 lanes.
    type P16: Packet<Out = Self::Out> + Default;
    /// `rtcIntersect1` / `rtcOccluded1`.
    const TRACE1: Trace1<Self::One>;
    /// `rtcIntersect1M` / `rtcOccluded1M`.
    const TRACE1M: Trace1M<Self::One>;
    /// The structure for `ray`, its hit (if any) reset.
    fn one(ray: RTCRay) -> Self::One;
    /// The answer Embree left in `one`.
    fn answer(one: &Self::One) -> Self::Out;
}

/// The signature of `rtcIntersect1` and `rtcOccluded1` for structure `T`.
type Trace1<T> = unsafe extern "C" fn(RTCScene, *mut RTCIntersectContext, *mut T);
/// The signature of `rtcIntersect1M` and `rtcOccluded1M` for structure `T`.
type Trace1M<T> = unsafe extern "C" fn(RTCScene, *mut RTCIntersectContext, *mut T, u32, usize);
/// The signature of `rtcIntersectN` and `rtcOccludedN` for packet `T`.
type TraceN<T> = unsafe extern "C" fn(*const i32, RTCScene, *mut RTCIntersectContext, *mut T);

/// The closest hit: `rtcIntersect*` on ray-and-hit structures.
enum Closest {}

impl Query for Closest {
    type Out = Hit;
    type One = RTCRayHit;
    type P8 = RTCRayHit8;
    type P16 = RTCRayHit16;
    const TRACE1: Trace1<RTCRayHit> = rtcIntersect1;
    const TRACE1M: Trace1M<RTCRayHit> = rtcIntersect1M;
    #[inline]
    fn one(ray: RTCRay) -> RTCRayHit {
        RTCRayHit {
            ray,
            hit: fresh_hit(),
        }
    }
    #[inline]
    fn answer(rh: &RTCRayHit) -> Hit {
        let h = &rh.hit;
        to_hit(h.geomID, rh.ray.tfar, h.primID, h.u, h.v)
    }
}

/// Any hit: `rtcOccluded*` on ray structures; Embree marks an occluded ray
/// by `tfar = -inf`.
enum Occluded {}

impl Query for Occluded {
    type Out = bool;
    type One = RTCRay;
    type P8 = RTCRay8;
    type P16 = RTCRay16;
    const TRACE1: Trace1<RTCRay> = rtcOccluded1;
    const TRACE1M: Trace1M<RTCRay> = rtcOccluded1M;
    #[inline]
    fn one(ray: RTCRay) -> RTCRay {
        ray
    }
    #[inline]
    fn answer(ray: &RTCRay) -> bool {
        ray.tfar == f32::NEG_INFINITY
    }
}

/// A packet's valid mask: -1 active, 0 inactive; aligned for 16-wide loads.
#[repr(C, align(64))]
struct ValidMask([i32; 16]);

/// A ray Embree skips in a stream (`tnear > tfar`).
const INACTIVE: RTCRay = RTCRay {
    org_x: 0.0,
    org_y: 0.0,
    org_z: 0.0,
    tnear: 1.0,
    dir_x: 1.0,
    dir_y: 0.0,
    dir_z: 0.0,
    time: 0.0,
    tfar: 0.0,
    mask: u32::MAX,
    id: 0,
    flags: 0,
};

/// Whether a ray is handed to Embree at all: a valid ray whose interval,
/// clamped to `t >= 0`, is not empty. (An interval ending at `-inf` would
/// otherwise read as "occluded", since that is how Embree marks a hit.)
#[inline]
fn traceable(r: &Ray) -> bool {
    r.is_valid() && r.tmax >= 0.0
}

/// The Embree ray for a traceable strahl ray. Embree's kernels accept hits with
/// `tnear < t <= tfar`, so `tmin` becomes exclusive (the protocol's is
/// inclusive); Embree requires `tnear >= 0`, so a negative `tmin` becomes 0.
#[inline]
fn rtc_ray(r: &Ray) -> RTCRay {
    RTCRay {
        org_x: r.org.x,
        org_y: r.org.y,
        org_z: r.org.z,
        tnear: r.tmin.max(0.0),
        dir_x: r.dir.x,
        dir_y: r.dir.y,
        dir_z: r.dir.z,
        time: 0.0,
        tfar: r.tmax,
        mask: u32::MAX,
        id: 0,
        flags: 0,
    }
}

/// A hit record Embree has not written yet (every ID invalid).
#[inline]
fn fresh_hit() -> RTCHit {
    RTCHit {
        geomID: RTC_INVALID_GEOMETRY_ID,
        primID: RTC_INVALID_GEOMETRY_ID,
        instID: [RTC_INVALID_GEOMETRY_ID; RTC_MAX_INSTANCE_LEVEL_COUNT],
        ..RTCHit::default()
    }
}

/// The protocol's hit for what Embree wrote (a miss for an invalid geometry).
#[inline]
fn to_hit(geom_id: u32, t: f32, prim: u32, u: f32, v: f32) -> Hit {
    if geom_id == RTC_INVALID_GEOMETRY_ID {
        Hit::MISS
    } else {
        Hit { t, prim, u, v }
    }
}

/// An SoA packet of `N` lanes for one query (`RTCRay8`/`RTCRay16` for
/// occlusion, `RTCRayHit8`/`RTCRayHit16` for the closest hit).
trait Packet: Send {
    /// The lanes.
    const N: usize;
    /// The answer for one lane.
    type Out: Miss;
    /// `rtcIntersectN` / `rtcOccludedN`.
    const TRACE: TraceN<Self>;
    /// Loads lane `i` with `ray` and resets its hit (if any).
    fn set(&mut self, i: usize, ray: &RTCRay);
    /// The answer Embree left in lane `i`.
    fn answer(&self, i: usize) -> Self::Out;
}

macro_rules! packets {
    ($rayhit:ty, $ray:ty, $n:literal, $isect:ident, $occl:ident) => {
        impl Packet for $ray {
            const N: usize = $n;
            type Out = bool;
            const TRACE: TraceN<Self> = $occl;
            #[inline]
            fn set(&mut self, i: usize, r: &RTCRay) {
                self.org_x[i] = r.org_x;
                self.org_y[i] = r.org_y;
                self.org_z[i] = r.org_z;
                self.tnear[i] = r.tnear;
                self.dir_x[i] = r.dir_x;
                self.dir_y[i] = r.dir_y;
                self.dir_z[i] = r.dir_z;
                self.time[i] = r.time;
                self.tfar[i] = r.tfar;
                self.mask[i] = r.mask;
                self.id[i] = r.id;
                self.flags[i] = r.flags;
            }
            #[inline]
            fn answer(&self, i: usize) -> bool {
                self.tfar[i] == f32::NEG_INFINITY
            }
        }

        impl Packet for $rayhit {
            const N: usize = $n;
            type Out = Hit;
            const TRACE: TraceN<Self> = $isect;
            #[inline]
            fn set(&mut self, i: usize, ray: &RTCRay) {
                self.ray.set(i, ray);
                self.hit.geomID[i] = RTC_INVALID_GEOMETRY_ID;
                self.hit.primID[i] = RTC_INVALID_GEOMETRY_ID;
                self.hit.instID[0][i] = RTC_INVALID_GEOMETRY_ID;
            }
            #[inline]
            fn answer(&self, i: usize) -> Hit {
                let h = &self.hit;
                to_hit(h.geomID[i], self.ray.tfar[i], h.primID[i], h.u[i], h.v[i])
            }
        }
    };
}
packets!(RTCRayHit8, RTCRay8, 8, rtcIntersect8, rtcOccluded8);
packets!(RTCRayHit16, RTCRay16, 16, rtcIntersect16, rtcOccluded16);
