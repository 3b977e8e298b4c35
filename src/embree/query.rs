//! Closest-hit and any-hit queries, one body per [`EmbreeMode`].
//!
//! The two queries differ only in the structures handed to Embree, the call
//! and how an answer is read back; a [`Query`] (implemented by [`Closest`] and
//! [`Occluded`]) names those, and a [`Packet`] does the same for one SoA
//! packet type. A ray set is first converted into Embree's own layout for
//! its mode ([`EmbreeScene::prepare`], an [`EmbreeBatch`]: one `RTCRayHit`
//! or `RTCRay` per ray for single rays and streams, `RTCRayHit8/16` or
//! `RTCRay8/16` packets with their valid masks), then traced
//! ([`EmbreeBatch::trace`]: Embree's calls and nothing else), then read
//! back. A benchmark times only the trace, as it times strahl's kernels on
//! rays already in strahl's layout; [`EmbreeBatch::reset`] restores the
//! rays Embree overwrote between passes, untimed.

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
    /// The closest hit of every ray, written to `out[i]` for `rays[i]`:
    /// [`EmbreeScene::prepare`], one [`EmbreeBatch::trace`] and the answers
    /// read back.
    ///
    /// Chunks of [`CHUNK`] rays run in parallel on rayon's pool, each in
    /// `mode`. `coherent` sets the context flag (`COHERENT`/`INCOHERENT`) of
    /// every call; Embree uses it to choose its stream algorithm.
    ///
    /// # Panics
    /// If `out.len() != rays.len()`.
    pub fn intersect(&self, rays: &[Ray], mode: EmbreeMode, coherent: bool, out: &mut [Hit]) {
        assert_eq!(rays.len(), out.len(), "embree: one hit per ray");
        let mut b = Prepared::<Closest>::new(rays, mode, coherent);
        b.trace(self);
        b.answers(out);
    }

    /// Whether each ray hits anything in its interval, written to `out[i]`.
    /// Parallel and per mode as [`EmbreeScene::intersect`].
    ///
    /// # Panics
    /// If `out.len() != rays.len()`.
    pub fn occluded(&self, rays: &[Ray], mode: EmbreeMode, coherent: bool, out: &mut [bool]) {
        assert_eq!(rays.len(), out.len(), "embree: one answer per ray");
        let mut b = Prepared::<Occluded>::new(rays, mode, coherent);
        b.trace(self);
        b.answers(out);
    }

    /// `rays` in Embree's own layout for `mode` (`RTCRayHit` or `RTCRay` for
    /// single rays and streams, `RTCRayHit8/16` or `RTCRay8/16` packets with
    /// their valid masks), for the closest hit or (`occlusion`) any hit:
    /// the conversion a benchmark keeps out of its timed region, as
    /// strahl's own rays are already in its layout. Trace it with
    /// [`EmbreeBatch::trace`] after each [`EmbreeBatch::reset`].
    pub fn prepare(
        &self,
        rays: &[Ray],
        mode: EmbreeMode,
        coherent: bool,
        occlusion: bool,
    ) -> EmbreeBatch {
        EmbreeBatch(if occlusion {
            Batch::Occl(Prepared::new(rays, mode, coherent))
        } else {
            Batch::Hits(Prepared::new(rays, mode, coherent))
        })
    }
}

/// A ray set converted into Embree's layout for one mode and one query
/// ([`EmbreeScene::prepare`]): a pristine copy and the working copy Embree
/// writes its answers into.
pub struct EmbreeBatch(Batch);

enum Batch {
    Hits(Prepared<Closest>),
    Occl(Prepared<Occluded>),
}

impl EmbreeBatch {
    /// Restore the rays Embree overwrote (`tfar`, the hit records) from the
    /// pristine copy: a parallel memory copy, outside the timed region.
    pub fn reset(&mut self) {
        match &mut self.0 {
            Batch::Hits(b) => b.reset(),
            Batch::Occl(b) => b.reset(),
        }
    }

    /// Trace every ray once in `scene` (the timed part: Embree's calls and
    /// nothing else).
    pub fn trace(&mut self, scene: &EmbreeScene) {
        match &mut self.0 {
            Batch::Hits(b) => b.trace(scene),
            Batch::Occl(b) => b.trace(scene),
        }
    }

    /// The closest hits of the last trace, or `None` for an occlusion batch.
    pub fn hits(&self, out: &mut [Hit]) -> Option<()> {
        match &self.0 {
            Batch::Hits(b) => {
                b.answers(out);
                Some(())
            }
            Batch::Occl(_) => None,
        }
    }

    /// The occlusion answers of the last trace, or `None` for a closest-hit batch.
    pub fn occluded(&self, out: &mut [bool]) -> Option<()> {
        match &self.0 {
            Batch::Occl(b) => {
                b.answers(out);
                Some(())
            }
            Batch::Hits(_) => None,
        }
    }
}

/// One query's rays in the layout of one mode.
struct Prepared<Q: Query> {
    mode: EmbreeMode,
    coherent: bool,
    layout: Layout<Q>,
}

/// The three layouts: one structure per ray (single and stream modes, with
/// which rays are handed to Embree at all), or SoA packets with valid masks.
enum Layout<Q: Query> {
    Ones {
        pristine: Vec<Q::One>,
        work: Vec<Q::One>,
        live: Vec<bool>,
    },
    P8 {
        pristine: Vec<Q::P8>,
        work: Vec<Q::P8>,
        valid: Vec<ValidMask>,
    },
    P16 {
        pristine: Vec<Q::P16>,
        work: Vec<Q::P16>,
        valid: Vec<ValidMask>,
    },
}

/// Packets of `P::N` consecutive rays, untraceable and tail lanes masked out.
fn pack<P: Packet + Default + Copy>(rays: &[Ray]) -> (Vec<P>, Vec<ValidMask>) {
    let mut ps = Vec::with_capacity(rays.len().div_ceil(P::N));
    let mut vs = Vec::with_capacity(ps.capacity());
    for chunk in rays.chunks(P::N) {
        let mut p = P::default();
        let mut valid = ValidMask([0; 16]);
        for (i, r) in chunk.iter().enumerate() {
            if traceable(r) {
                p.set(i, &rtc_ray(r));
                valid.0[i] = -1;
            }
        }
        ps.push(p);
        vs.push(valid);
    }
    (ps, vs)
}

/// Copy `from` into `to` in parallel.
fn restore<T: Copy + Send + Sync>(from: &[T], to: &mut [T]) {
    to.par_chunks_mut(CHUNK)
        .zip(from.par_chunks(CHUNK))
        .for_each(|(t, f)| t.copy_from_slice(f));
}

impl<Q: Query> Prepared<Q> {
    fn new(rays: &[Ray], mode: EmbreeMode, coherent: bool) -> Self {
        let layout = match mode {
            EmbreeMode::Single | EmbreeMode::Stream => {
                let live: Vec<bool> = rays.iter().map(traceable).collect();
                let pristine: Vec<Q::One> = rays
                    .iter()
                    .zip(&live)
                    .map(|(r, &l)| Q::one(if l { rtc_ray(r) } else { INACTIVE }))
                    .collect();
                Layout::Ones {
                    work: pristine.clone(),
                    pristine,
                    live,
                }
            }
            EmbreeMode::Packet8 => {
                let (pristine, valid) = pack::<Q::P8>(rays);
                Layout::P8 {
                    work: pristine.clone(),
                    pristine,
                    valid,
                }
            }
            EmbreeMode::Packet16 => {
                let (pristine, valid) = pack::<Q::P16>(rays);
                Layout::P16 {
                    work: pristine.clone(),
                    pristine,
                    valid,
                }
            }
        };
        Prepared {
            mode,
            coherent,
            layout,
        }
    }

    fn reset(&mut self) {
        match &mut self.layout {
            Layout::Ones { pristine, work, .. } => restore(pristine, work),
            Layout::P8 { pristine, work, .. } => restore(pristine, work),
            Layout::P16 { pristine, work, .. } => restore(pristine, work),
        }
    }

    /// Chunks of [`CHUNK`] rays in parallel, each in the batch's mode.
    fn trace(&mut self, scene: &EmbreeScene) {
        let (mode, coherent, s) = (self.mode, self.coherent, scene.scene);
        let s = SceneRef(s);
        match &mut self.layout {
            Layout::Ones { work, live, .. } => {
                work.par_chunks_mut(CHUNK)
                    .zip(live.par_chunks(CHUNK))
                    .for_each(|(w, l)| {
                        let s = &s;
                        let mut ctx = context(coherent);
                        if mode == EmbreeMode::Stream {
                            let (ptr, m, stride) =
                                (w.as_mut_ptr(), w.len() as u32, size_of::<Q::One>());
                            // SAFETY: the scene is committed; `w` holds `m`
                            // (<= CHUNK) contiguous, 16-byte aligned structures
                            // at `stride`; untraceable rays are `INACTIVE`.
                            unsafe { (Q::TRACE1M)(s.0, &mut ctx, ptr, m, stride) };
                        } else {
                            for (one, &live) in w.iter_mut().zip(l) {
                                if live {
                                    // SAFETY: the scene is committed; `ctx` and
                                    // `one` are live, `one` is 16-byte aligned.
                                    unsafe { (Q::TRACE1)(s.0, &mut ctx, one) };
                                }
                            }
                        }
                    })
            }
            Layout::P8 { work, valid, .. } => trace_packets(&s, work, valid, coherent),
            Layout::P16 { work, valid, .. } => trace_packets(&s, work, valid, coherent),
        }
    }

    fn answers(&self, out: &mut [Q::Out]) {
        match &self.layout {
            Layout::Ones { work, live, .. } => {
                assert_eq!(work.len(), out.len(), "embree: one answer per ray");
                for ((o, one), &l) in out.iter_mut().zip(work).zip(live) {
                    *o = if l { Q::answer(one) } else { Q::Out::MISS };
                }
            }
            Layout::P8 { work, valid, .. } => packet_answers(work, valid, out),
            Layout::P16 { work, valid, .. } => packet_answers(work, valid, out),
        }
    }
}

/// The scene handle, shared by the parallel tasks (Embree's queries on a
/// committed scene are thread-safe).
struct SceneRef(RTCScene);
// SAFETY: a committed Embree scene may be queried from any thread.
unsafe impl Sync for SceneRef {}

/// `rtcIntersectN` / `rtcOccludedN` on every packet with a valid lane.
fn trace_packets<P: Packet>(s: &SceneRef, work: &mut [P], valid: &[ValidMask], coherent: bool) {
    let per = (CHUNK / P::N).max(1);
    work.par_chunks_mut(per)
        .zip(valid.par_chunks(per))
        .for_each(|(ps, vs)| {
            let mut ctx = context(coherent);
            for (p, v) in ps.iter_mut().zip(vs) {
                if v.0.iter().any(|&x| x != 0) {
                    // SAFETY: the scene is committed; `v` has 16 >= N lanes,
                    // 64-byte aligned, and `p` has its type's alignment (it
                    // lives in a Vec of its type).
                    unsafe { (P::TRACE)(v.0.as_ptr(), s.0, &mut ctx, p) };
                }
            }
        });
}

/// The answers of packets, lane by lane, for `out.len()` rays.
fn packet_answers<P: Packet>(work: &[P], valid: &[ValidMask], out: &mut [P::Out]) {
    assert_eq!(
        work.len(),
        out.len().div_ceil(P::N),
        "embree: one answer per ray"
    );
    for ((o, p), v) in out.chunks_mut(P::N).zip(work).zip(valid) {
        for (i, o) in o.iter_mut().enumerate() {
            *o = if v.0[i] != 0 {
                p.answer(i)
            } else {
                P::Out::MISS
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
    type One: Copy + Send + Sync;
    /// The packet of 8 lanes.
    type P8: Packet<Out = Self::Out> + Default + Copy;
    /// The packet of 16 lanes.
    type P16: Packet<Out = Self::Out> + Default + Copy;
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
trait Packet: Send + Sync {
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
