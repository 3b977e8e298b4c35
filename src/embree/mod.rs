//! Embree 3 as the reference tracer (feature `embree`).
//!
//! [`EmbreeScene`] builds an Embree 3 scene of one triangle geometry from a
//! [`TriangleMesh`] and answers closest-hit ([`EmbreeScene::intersect`]) and
//! any-hit ([`EmbreeScene::occluded`]) queries in one of four [`EmbreeMode`]s:
//! one ray at a time, SoA packets of 8 or 16, or a stream of single rays.
//! Embree's primitive IDs are the protocol's triangle numbers and its `u`, `v`
//! are the protocol's barycentrics (`(1-u-v) p0 + u p1 + v p2`), so a [`Hit`]
//! from here compares one to one with the crate's own kernels.
//!
//! # Why hand-written bindings
//!
//! [`sys`] declares the ~30 calls and the structures this module needs by hand,
//! checked against Debian's `libembree-dev` 3.13.5 headers (`rtcore_*.h`), with
//! compile-time size and alignment checks. The crates on crates.io do not fit:
//! `embree` 0.3.8 (and its predecessors `embree-rs`, `sol`) wrap Embree 3 but
//! were last released in 2022, are Rust 2015, bring their own math types and
//! hide the packet/stream calls and the intersection context behind their own
//! abstractions; `embree4-sys`/`embree4-rs` target Embree 4, whose ABI differs
//! (`RTCRayQueryContext`, argument structs); `embree3-sys` runs bindgen (and
//! so needs libclang) at build time. The crate's manifest takes no new
//! dependency for this feature; `build.rs` only links `libembree3.so`.
//!
//! # Layout decisions
//!
//! - The vertex buffer is a padded copy of the positions, at the 3-float
//!   (12-byte) stride of `glam::Vec3`, followed by **one extra `f32`** of
//!   padding. Embree reads vertices with 16-byte SSE loads, so the last vertex
//!   must be readable as 16 bytes; this is exactly the over-allocation that
//!   `rtcSetNewGeometryBuffer` performs for a 12-byte-stride vertex buffer
//!   (`(16 - stride % 16) % 16` bytes). The index buffer is a copy of the
//!   mesh's `[u32; 3]` triangles (12-byte stride, `RTC_FORMAT_UINT3`). Both are
//!   shared with Embree (`rtcSetSharedGeometryBuffer`) and owned by the
//!   [`EmbreeScene`], so the mesh need not outlive it.
//! - [`EmbreeScene::memory_bytes`] counts what Embree itself allocates (the
//!   BVH and its primitive blocks) through the device memory-monitor callback;
//!   the shared buffers above are ours and not counted.
//!
//! # Semantics that differ from the protocol
//!
//! - Embree's triangle kernels accept a hit for `tnear < t <= tfar`: `tmin` is
//!   **exclusive**, whereas the protocol's interval `tmin <= t <= tmax` is
//!   inclusive. The two differ only for hits exactly at `tmin`.
//! - Embree requires `tnear >= 0`; a negative `tmin` is passed as `0`, and a
//!   ray with `tmax < 0` is answered "miss" (the protocol would allow hits
//!   behind the origin there; the standard ray sets have none).
//! - Rays that fail [`Ray::is_valid`] are answered "miss" without being handed
//!   to Embree (masked out of packets, made inactive in streams), as every
//!   kernel of the crate does.
//! - Triangles with non-finite vertices are skipped by Embree's builder.

use crate::geometry::TriangleMesh;
use crate::math::{Aabb, Hit, Ray};
use crate::{Error, Result};
use glam::Vec3;
use rayon::prelude::*;
use std::ffi::{CStr, CString, c_char, c_void};
use std::fmt;
use std::ptr;
use std::str::FromStr;
use std::sync::Mutex;
use std::sync::atomic::{AtomicIsize, Ordering};

/// Hand-written FFI to Embree 3.13 (`embree3/rtcore.h`), only what strahl uses.
///
/// Compiled against a library built with `RTC_MAX_INSTANCE_LEVEL_COUNT == 1`
/// and `RTC_MIN_WIDTH == 0` (Debian's build, see `rtcore_config.h`); both
/// change the layout of [`RTCHit`] and [`RTCIntersectContext`].
/// C enums are `int`-sized and passed as `u32` constants.
#[allow(non_camel_case_types, non_snake_case, clippy::upper_case_acronyms)]
pub mod sys {
    use std::ffi::{c_char, c_void};
    use std::marker::{PhantomData, PhantomPinned};

    /// `RTC_MAX_INSTANCE_LEVEL_COUNT` of the installed library.
    pub const RTC_MAX_INSTANCE_LEVEL_COUNT: usize = 1;
    /// `RTC_INVALID_GEOMETRY_ID`, `(unsigned int)-1`.
    pub const RTC_INVALID_GEOMETRY_ID: u32 = u32::MAX;

    macro_rules! opaque {
        ($($name:ident),*) => {$(
            #[repr(C)]
            pub struct $name {
                _data: [u8; 0],
                _marker: PhantomData<(*mut u8, PhantomPinned)>,
            }
        )*};
    }
    opaque!(RTCDeviceTy, RTCSceneTy, RTCGeometryTy, RTCRayN, RTCHitN);

    pub type RTCDevice = *mut RTCDeviceTy;
    pub type RTCScene = *mut RTCSceneTy;
    pub type RTCGeometry = *mut RTCGeometryTy;

    /// `enum RTCError`.
    pub type RTCError = u32;
    pub const RTC_ERROR_NONE: RTCError = 0;
    pub const RTC_ERROR_UNKNOWN: RTCError = 1;
    pub const RTC_ERROR_INVALID_ARGUMENT: RTCError = 2;
    pub const RTC_ERROR_INVALID_OPERATION: RTCError = 3;
    pub const RTC_ERROR_OUT_OF_MEMORY: RTCError = 4;
    pub const RTC_ERROR_UNSUPPORTED_CPU: RTCError = 5;
    pub const RTC_ERROR_CANCELLED: RTCError = 6;

    /// `enum RTCFormat` (the two strahl uses).
    pub type RTCFormat = u32;
    pub const RTC_FORMAT_UINT3: RTCFormat = 0x5003;
    pub const RTC_FORMAT_FLOAT3: RTCFormat = 0x9003;

    /// `enum RTCBuildQuality`.
    pub type RTCBuildQuality = u32;
    pub const RTC_BUILD_QUALITY_LOW: RTCBuildQuality = 0;
    pub const RTC_BUILD_QUALITY_MEDIUM: RTCBuildQuality = 1;
    pub const RTC_BUILD_QUALITY_HIGH: RTCBuildQuality = 2;
    pub const RTC_BUILD_QUALITY_REFIT: RTCBuildQuality = 3;

    /// `enum RTCSceneFlags` (a bit set).
    pub type RTCSceneFlags = u32;
    pub const RTC_SCENE_FLAG_NONE: RTCSceneFlags = 0;
    pub const RTC_SCENE_FLAG_DYNAMIC: RTCSceneFlags = 1 << 0;
    pub const RTC_SCENE_FLAG_COMPACT: RTCSceneFlags = 1 << 1;
    pub const RTC_SCENE_FLAG_ROBUST: RTCSceneFlags = 1 << 2;
    pub const RTC_SCENE_FLAG_CONTEXT_FILTER_FUNCTION: RTCSceneFlags = 1 << 3;

    /// `enum RTCIntersectContextFlags`.
    pub type RTCIntersectContextFlags = u32;
    pub const RTC_INTERSECT_CONTEXT_FLAG_NONE: RTCIntersectContextFlags = 0;
    pub const RTC_INTERSECT_CONTEXT_FLAG_INCOHERENT: RTCIntersectContextFlags = 0;
    pub const RTC_INTERSECT_CONTEXT_FLAG_COHERENT: RTCIntersectContextFlags = 1 << 0;

    /// `enum RTCBufferType` (the two strahl uses).
    pub type RTCBufferType = u32;
    pub const RTC_BUFFER_TYPE_INDEX: RTCBufferType = 0;
    pub const RTC_BUFFER_TYPE_VERTEX: RTCBufferType = 1;

    /// `enum RTCGeometryType` (the one strahl uses).
    pub type RTCGeometryType = u32;
    pub const RTC_GEOMETRY_TYPE_TRIANGLE: RTCGeometryType = 0;

    /// `RTCMemoryMonitorFunction`: `bool (*)(void* ptr, ssize_t bytes, bool post)`.
    pub type RTCMemoryMonitorFunction =
        Option<unsafe extern "C" fn(ptr: *mut c_void, bytes: isize, post: bool) -> bool>;
    /// `RTCErrorFunction`: `void (*)(void* userPtr, enum RTCError code, const char* str)`.
    pub type RTCErrorFunction =
        Option<unsafe extern "C" fn(user_ptr: *mut c_void, code: RTCError, str: *const c_char)>;

    /// `struct RTCFilterFunctionNArguments`.
    #[repr(C)]
    pub struct RTCFilterFunctionNArguments {
        pub valid: *mut i32,
        pub geometryUserPtr: *mut c_void,
        pub context: *mut RTCIntersectContext,
        pub ray: *mut RTCRayN,
        pub hit: *mut RTCHitN,
        pub N: u32,
    }
    /// `RTCFilterFunctionN`.
    pub type RTCFilterFunctionN =
        Option<unsafe extern "C" fn(args: *const RTCFilterFunctionNArguments)>;

    /// `struct RTCIntersectContext` (no `instStackSize` since the instance
    /// level count is 1, no `minWidthDistanceFactor` since min width is off).
    #[repr(C)]
    #[derive(Clone, Copy, Debug)]
    pub struct RTCIntersectContext {
        pub flags: RTCIntersectContextFlags,
        pub filter: RTCFilterFunctionN,
        pub instID: [u32; RTC_MAX_INSTANCE_LEVEL_COUNT],
    }

    /// `rtcInitIntersectContext`, an inline function in `rtcore_common.h`,
    /// reimplemented: incoherent, no filter, an empty instance stack.
    #[inline]
    pub fn rtcInitIntersectContext(context: &mut RTCIntersectContext) {
        context.flags = RTC_INTERSECT_CONTEXT_FLAG_INCOHERENT;
        context.filter = None;
        context.instID = [RTC_INVALID_GEOMETRY_ID; RTC_MAX_INSTANCE_LEVEL_COUNT];
    }

    impl Default for RTCIntersectContext {
        /// The context `rtcInitIntersectContext` makes.
        fn default() -> Self {
            let mut c = RTCIntersectContext {
                flags: RTC_INTERSECT_CONTEXT_FLAG_INCOHERENT,
                filter: None,
                instID: [0; RTC_MAX_INSTANCE_LEVEL_COUNT],
            };
            rtcInitIntersectContext(&mut c);
            c
        }
    }

    /// `struct RTCBounds`, 16-byte aligned.
    #[repr(C, align(16))]
    #[derive(Clone, Copy, Debug, Default)]
    pub struct RTCBounds {
        pub lower_x: f32,
        pub lower_y: f32,
        pub lower_z: f32,
        pub align0: f32,
        pub upper_x: f32,
        pub upper_y: f32,
        pub upper_z: f32,
        pub align1: f32,
    }

    /// `struct RTCRay`, 16-byte aligned.
    #[repr(C, align(16))]
    #[derive(Clone, Copy, Debug, Default)]
    pub struct RTCRay {
        pub org_x: f32,
        pub org_y: f32,
        pub org_z: f32,
        pub tnear: f32,
        pub dir_x: f32,
        pub dir_y: f32,
        pub dir_z: f32,
        pub time: f32,
        pub tfar: f32,
        pub mask: u32,
        pub id: u32,
        pub flags: u32,
    }

    /// `struct RTCHit`, 16-byte aligned.
    #[repr(C, align(16))]
    #[derive(Clone, Copy, Debug, Default)]
    pub struct RTCHit {
        pub Ng_x: f32,
        pub Ng_y: f32,
        pub Ng_z: f32,
        pub u: f32,
        pub v: f32,
        pub primID: u32,
        pub geomID: u32,
        pub instID: [u32; RTC_MAX_INSTANCE_LEVEL_COUNT],
    }

    /// `struct RTCRayHit`.
    #[repr(C)]
    #[derive(Clone, Copy, Debug, Default)]
    pub struct RTCRayHit {
        pub ray: RTCRay,
        pub hit: RTCHit,
    }

    macro_rules! soa {
        ($ray:ident, $hit:ident, $rayhit:ident, $n:literal, $align:literal) => {
            #[doc = concat!("`struct ", stringify!($ray), "`, SoA, ", stringify!($align), "-byte aligned.")]
            #[repr(C, align($align))]
            #[derive(Clone, Copy, Debug)]
            pub struct $ray {
                pub org_x: [f32; $n],
                pub org_y: [f32; $n],
                pub org_z: [f32; $n],
                pub tnear: [f32; $n],
                pub dir_x: [f32; $n],
                pub dir_y: [f32; $n],
                pub dir_z: [f32; $n],
                pub time: [f32; $n],
                pub tfar: [f32; $n],
                pub mask: [u32; $n],
                pub id: [u32; $n],
                pub flags: [u32; $n],
            }

            #[doc = concat!("`struct ", stringify!($hit), "`, SoA, ", stringify!($align), "-byte aligned.")]
            #[repr(C, align($align))]
            #[derive(Clone, Copy, Debug)]
            pub struct $hit {
                pub Ng_x: [f32; $n],
                pub Ng_y: [f32; $n],
                pub Ng_z: [f32; $n],
                pub u: [f32; $n],
                pub v: [f32; $n],
                pub primID: [u32; $n],
                pub geomID: [u32; $n],
                pub instID: [[u32; $n]; RTC_MAX_INSTANCE_LEVEL_COUNT],
            }

            #[doc = concat!("`struct ", stringify!($rayhit), "`.")]
            #[repr(C)]
            #[derive(Clone, Copy, Debug)]
            pub struct $rayhit {
                pub ray: $ray,
                pub hit: $hit,
            }

            impl Default for $ray {
                fn default() -> Self {
                    $ray {
                        org_x: [0.0; $n],
                        org_y: [0.0; $n],
                        org_z: [0.0; $n],
                        tnear: [0.0; $n],
                        dir_x: [0.0; $n],
                        dir_y: [0.0; $n],
                        dir_z: [0.0; $n],
                        time: [0.0; $n],
                        tfar: [0.0; $n],
                        mask: [0; $n],
                        id: [0; $n],
                        flags: [0; $n],
                    }
                }
            }

            impl Default for $hit {
                fn default() -> Self {
                    $hit {
                        Ng_x: [0.0; $n],
                        Ng_y: [0.0; $n],
                        Ng_z: [0.0; $n],
                        u: [0.0; $n],
                        v: [0.0; $n],
                        primID: [RTC_INVALID_GEOMETRY_ID; $n],
                        geomID: [RTC_INVALID_GEOMETRY_ID; $n],
                        instID: [[RTC_INVALID_GEOMETRY_ID; $n]; RTC_MAX_INSTANCE_LEVEL_COUNT],
                    }
                }
            }

            impl Default for $rayhit {
                fn default() -> Self {
                    $rayhit {
                        ray: Default::default(),
                        hit: Default::default(),
                    }
                }
            }
        };
    }
    soa!(RTCRay4, RTCHit4, RTCRayHit4, 4, 16);
    soa!(RTCRay8, RTCHit8, RTCRayHit8, 8, 32);
    soa!(RTCRay16, RTCHit16, RTCRayHit16, 16, 64);

    // The layouts of rtcore_ray.h / rtcore_common.h on x86-64.
    const _: () = {
        use std::mem::{align_of, offset_of, size_of};
        assert!(size_of::<RTCRay>() == 48 && align_of::<RTCRay>() == 16);
        assert!(size_of::<RTCHit>() == 32 && align_of::<RTCHit>() == 16);
        assert!(size_of::<RTCRayHit>() == 80 && offset_of!(RTCRayHit, hit) == 48);
        assert!(offset_of!(RTCRay, tfar) == 32 && offset_of!(RTCHit, geomID) == 24);
        assert!(size_of::<RTCRay4>() == 192 && align_of::<RTCRay4>() == 16);
        assert!(size_of::<RTCHit4>() == 128 && size_of::<RTCRayHit4>() == 320);
        assert!(size_of::<RTCRay8>() == 384 && align_of::<RTCRay8>() == 32);
        assert!(size_of::<RTCHit8>() == 256 && align_of::<RTCHit8>() == 32);
        assert!(size_of::<RTCRayHit8>() == 640 && offset_of!(RTCRayHit8, hit) == 384);
        assert!(size_of::<RTCRay16>() == 768 && align_of::<RTCRay16>() == 64);
        assert!(size_of::<RTCHit16>() == 512 && align_of::<RTCHit16>() == 64);
        assert!(size_of::<RTCRayHit16>() == 1280 && offset_of!(RTCRayHit16, hit) == 768);
        assert!(size_of::<RTCIntersectContext>() == 24);
        assert!(offset_of!(RTCIntersectContext, filter) == 8);
        assert!(offset_of!(RTCIntersectContext, instID) == 16);
        assert!(size_of::<RTCBounds>() == 32 && align_of::<RTCBounds>() == 16);
    };

    unsafe extern "C" {
        // rtcore_device.h
        pub fn rtcNewDevice(config: *const c_char) -> RTCDevice;
        pub fn rtcReleaseDevice(device: RTCDevice);
        pub fn rtcGetDeviceError(device: RTCDevice) -> RTCError;
        pub fn rtcSetDeviceErrorFunction(
            device: RTCDevice,
            error: RTCErrorFunction,
            userPtr: *mut c_void,
        );
        pub fn rtcSetDeviceMemoryMonitorFunction(
            device: RTCDevice,
            memoryMonitor: RTCMemoryMonitorFunction,
            userPtr: *mut c_void,
        );

        // rtcore_geometry.h
        pub fn rtcNewGeometry(device: RTCDevice, type_: RTCGeometryType) -> RTCGeometry;
        pub fn rtcReleaseGeometry(geometry: RTCGeometry);
        pub fn rtcCommitGeometry(geometry: RTCGeometry);
        pub fn rtcSetSharedGeometryBuffer(
            geometry: RTCGeometry,
            type_: RTCBufferType,
            slot: u32,
            format: RTCFormat,
            ptr: *const c_void,
            byteOffset: usize,
            byteStride: usize,
            itemCount: usize,
        );

        // rtcore_scene.h
        pub fn rtcNewScene(device: RTCDevice) -> RTCScene;
        pub fn rtcReleaseScene(scene: RTCScene);
        pub fn rtcAttachGeometry(scene: RTCScene, geometry: RTCGeometry) -> u32;
        pub fn rtcCommitScene(scene: RTCScene);
        pub fn rtcSetSceneBuildQuality(scene: RTCScene, quality: RTCBuildQuality);
        pub fn rtcSetSceneFlags(scene: RTCScene, flags: RTCSceneFlags);
        pub fn rtcGetSceneBounds(scene: RTCScene, bounds_o: *mut RTCBounds);

        pub fn rtcIntersect1(
            scene: RTCScene,
            context: *mut RTCIntersectContext,
            rayhit: *mut RTCRayHit,
        );
        pub fn rtcIntersect4(
            valid: *const i32,
            scene: RTCScene,
            context: *mut RTCIntersectContext,
            rayhit: *mut RTCRayHit4,
        );
        pub fn rtcIntersect8(
            valid: *const i32,
            scene: RTCScene,
            context: *mut RTCIntersectContext,
            rayhit: *mut RTCRayHit8,
        );
        pub fn rtcIntersect16(
            valid: *const i32,
            scene: RTCScene,
            context: *mut RTCIntersectContext,
            rayhit: *mut RTCRayHit16,
        );
        pub fn rtcIntersect1M(
            scene: RTCScene,
            context: *mut RTCIntersectContext,
            rayhit: *mut RTCRayHit,
            M: u32,
            byteStride: usize,
        );

        pub fn rtcOccluded1(scene: RTCScene, context: *mut RTCIntersectContext, ray: *mut RTCRay);
        pub fn rtcOccluded4(
            valid: *const i32,
            scene: RTCScene,
            context: *mut RTCIntersectContext,
            ray: *mut RTCRay4,
        );
        pub fn rtcOccluded8(
            valid: *const i32,
            scene: RTCScene,
            context: *mut RTCIntersectContext,
            ray: *mut RTCRay8,
        );
        pub fn rtcOccluded16(
            valid: *const i32,
            scene: RTCScene,
            context: *mut RTCIntersectContext,
            ray: *mut RTCRay16,
        );
        pub fn rtcOccluded1M(
            scene: RTCScene,
            context: *mut RTCIntersectContext,
            ray: *mut RTCRay,
            M: u32,
            byteStride: usize,
        );
    }
}

use sys::*;

/// Rays per parallel task; each task processes its chunk in the chosen mode.
pub const CHUNK: usize = 1024;

/// Embree's BVH build quality (`RTCBuildQuality`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum Quality {
    /// `RTC_BUILD_QUALITY_MEDIUM`, Embree's default for static scenes.
    #[default]
    Medium,
    /// `RTC_BUILD_QUALITY_HIGH`: spatial splits, slower build.
    High,
}

impl Quality {
    pub fn as_str(self) -> &'static str {
        match self {
            Quality::Medium => "medium",
            Quality::High => "high",
        }
    }

    fn raw(self) -> RTCBuildQuality {
        match self {
            Quality::Medium => RTC_BUILD_QUALITY_MEDIUM,
            Quality::High => RTC_BUILD_QUALITY_HIGH,
        }
    }
}

impl fmt::Display for Quality {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl FromStr for Quality {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "medium" => Ok(Quality::Medium),
            "high" => Ok(Quality::High),
            _ => Err(Error::invalid(format!(
                "embree: unknown build quality `{s}` (expected medium or high)"
            ))),
        }
    }
}

/// How a scene is built.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct EmbreeOptions {
    pub quality: Quality,
    /// `RTC_SCENE_FLAG_ROBUST`: watertight-leaning traversal and triangle
    /// tests, somewhat slower.
    pub robust: bool,
    /// Embree's build threads (device config `threads=N`; `0` means all
    /// hardware threads, as does `None`). Queries run on rayon's pool.
    pub threads: Option<usize>,
}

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

impl EmbreeMode {
    pub const ALL: [EmbreeMode; 4] = [
        EmbreeMode::Single,
        EmbreeMode::Packet8,
        EmbreeMode::Packet16,
        EmbreeMode::Stream,
    ];

    pub fn as_str(self) -> &'static str {
        match self {
            EmbreeMode::Single => "single",
            EmbreeMode::Packet8 => "packet8",
            EmbreeMode::Packet16 => "packet16",
            EmbreeMode::Stream => "stream",
        }
    }
}

impl fmt::Display for EmbreeMode {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl FromStr for EmbreeMode {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "single" => Ok(EmbreeMode::Single),
            "packet8" => Ok(EmbreeMode::Packet8),
            "packet16" => Ok(EmbreeMode::Packet16),
            "stream" => Ok(EmbreeMode::Stream),
            _ => Err(Error::invalid(format!(
                "embree: unknown mode `{s}` (expected single, packet8, packet16 or stream)"
            ))),
        }
    }
}

/// What the device callbacks write: memory counters and the last error text.
struct DeviceState {
    current: AtomicIsize,
    peak: AtomicIsize,
    last_error: Mutex<Option<String>>,
}

/// The memory monitor: accumulates every (de)allocation Embree reports. Since
/// it never cancels (always returns true), every reported allocation happens,
/// so both `post == false` and `post == true` calls are counted.
unsafe extern "C" fn memory_monitor(ptr: *mut c_void, bytes: isize, _post: bool) -> bool {
    // SAFETY: `ptr` is the `DeviceState` registered in `EmbreeScene::new`,
    // freed only after `rtcReleaseDevice`, after which Embree calls nothing.
    let state = unsafe { &*(ptr as *const DeviceState) };
    let now = state.current.fetch_add(bytes, Ordering::Relaxed) + bytes;
    state.peak.fetch_max(now, Ordering::Relaxed);
    true
}

/// The error callback: keeps the last message for the `Error` we return.
unsafe extern "C" fn error_function(ptr: *mut c_void, code: RTCError, msg: *const c_char) {
    // SAFETY: as in `memory_monitor`, `ptr` is the live `DeviceState`.
    let state = unsafe { &*(ptr as *const DeviceState) };
    let text = if msg.is_null() {
        error_name(code).to_string()
    } else {
        // SAFETY: Embree passes a NUL-terminated string valid for this call.
        unsafe { CStr::from_ptr(msg) }
            .to_string_lossy()
            .into_owned()
    };
    if let Ok(mut last) = state.last_error.lock() {
        *last = Some(text);
    }
}

fn error_name(code: RTCError) -> &'static str {
    match code {
        RTC_ERROR_NONE => "no error",
        RTC_ERROR_UNKNOWN => "unknown error",
        RTC_ERROR_INVALID_ARGUMENT => "invalid argument",
        RTC_ERROR_INVALID_OPERATION => "invalid operation",
        RTC_ERROR_OUT_OF_MEMORY => "out of memory",
        RTC_ERROR_UNSUPPORTED_CPU => "unsupported CPU",
        RTC_ERROR_CANCELLED => "cancelled",
        _ => "unrecognised error code",
    }
}

/// An Embree device holding one committed scene of one triangle geometry.
/// Queries take `&self` and may run from any number of threads.
pub struct EmbreeScene {
    device: RTCDevice,
    scene: RTCScene,
    /// From `Box::into_raw`; freed in `Drop` after the device is released.
    state: *mut DeviceState,
    /// `3 * positions + 1` floats: 12-byte stride plus one float of padding.
    vertices: Vec<f32>,
    indices: Vec<[u32; 3]>,
    options: EmbreeOptions,
}

// SAFETY: the handles are plain pointers to Embree objects that are not tied
// to the creating thread; releasing them from another thread is allowed.
// The buffers and the `DeviceState` are owned and only read by Embree.
unsafe impl Send for EmbreeScene {}
// SAFETY: after `rtcCommitScene` the scene is only queried, and Embree's
// rtcIntersect*/rtcOccluded* are thread-safe on a committed scene; the
// `DeviceState` is only touched through atomics and a mutex.
unsafe impl Sync for EmbreeScene {}

impl Drop for EmbreeScene {
    fn drop(&mut self) {
        // SAFETY: `scene` and `device` are null or handles we own a reference
        // to; releasing the scene releases the geometry (and with it its views
        // of our buffers, which are freed only after this function). The state
        // is freed last, after the device (the only caller of the callbacks)
        // is gone; it came from `Box::into_raw` and is freed once.
        unsafe {
            if !self.scene.is_null() {
                rtcReleaseScene(self.scene);
            }
            if !self.device.is_null() {
                rtcReleaseDevice(self.device);
            }
            if !self.state.is_null() {
                drop(Box::from_raw(self.state));
            }
        }
    }
}

impl fmt::Debug for EmbreeScene {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("EmbreeScene")
            .field("triangles", &self.indices.len())
            .field("vertices", &(self.vertices.len() / 3))
            .field("options", &self.options)
            .field("memory_bytes", &self.memory_bytes())
            .finish()
    }
}

impl EmbreeScene {
    /// Builds (commits) an Embree scene of the mesh. The build time is the
    /// caller's to measure around this call; it includes device creation.
    pub fn new(mesh: &TriangleMesh, options: EmbreeOptions) -> Result<EmbreeScene> {
        let nv = mesh.positions.len();
        let nt = mesh.indices.len();
        if nt >= u32::MAX as usize || nv > u32::MAX as usize {
            return Err(Error::invalid(format!(
                "embree: {nt} triangles over {nv} vertices is more than Embree's 32-bit ids allow"
            )));
        }
        if let Some((i, t)) = mesh
            .indices
            .iter()
            .enumerate()
            .find(|(_, t)| t.iter().any(|&k| k as usize >= nv))
        {
            return Err(Error::invalid(format!(
                "embree: triangle {i} has vertex index {t:?} but the mesh has {nv} vertices"
            )));
        }

        let mut vertices = Vec::with_capacity(3 * nv + 1);
        vertices.extend(mesh.positions.iter().flat_map(|p| p.to_array()));
        vertices.push(0.0); // the padding for the last vertex's 16-byte load

        let config = match options.threads {
            Some(n) => format!("threads={n}"),
            None => String::new(),
        };
        let config =
            CString::new(config).map_err(|_| Error::invalid("embree: bad device config"))?;

        let state = Box::into_raw(Box::new(DeviceState {
            current: AtomicIsize::new(0),
            peak: AtomicIsize::new(0),
            last_error: Mutex::new(None),
        }));
        let mut me = EmbreeScene {
            device: ptr::null_mut(),
            scene: ptr::null_mut(),
            state,
            vertices,
            indices: mesh.indices.clone(),
            options,
        };

        // SAFETY: `config` is a NUL-terminated string alive for the call.
        me.device = unsafe { rtcNewDevice(config.as_ptr()) };
        if me.device.is_null() {
            // SAFETY: a null device asks for the calling thread's error.
            let code = unsafe { rtcGetDeviceError(ptr::null_mut()) };
            return Err(Error::invalid(format!(
                "embree: rtcNewDevice(\"{}\") failed: {}",
                config.to_string_lossy(),
                error_name(code)
            )));
        }
        // SAFETY: `device` is live; `state` outlives it (freed in Drop after
        // rtcReleaseDevice) and the callbacks only read it through shared
        // references to atomics and a mutex.
        unsafe {
            rtcSetDeviceMemoryMonitorFunction(me.device, Some(memory_monitor), state.cast());
            rtcSetDeviceErrorFunction(me.device, Some(error_function), state.cast());
        }
        me.check("setting the device callbacks")?;

        // SAFETY: `device` is live; the scene handle is stored in `me` at once
        // so that Drop releases it on every path.
        me.scene = unsafe { rtcNewScene(me.device) };
        me.check("rtcNewScene")?;
        if me.scene.is_null() {
            return Err(Error::invalid("embree: rtcNewScene returned null"));
        }
        let flags = if options.robust {
            RTC_SCENE_FLAG_ROBUST
        } else {
            RTC_SCENE_FLAG_NONE
        };
        // SAFETY: `scene` is live and not yet committed.
        unsafe {
            rtcSetSceneFlags(me.scene, flags);
            rtcSetSceneBuildQuality(me.scene, options.quality.raw());
        }
        me.check("setting scene flags and build quality")?;

        // An empty mesh is an empty scene: Embree rejects zero-sized buffers.
        if nt > 0 {
            me.attach_triangles(nv, nt)?;
        }

        // SAFETY: `scene` is live; the geometry's shared buffers are owned by
        // `me` and are not moved or changed from here on (Vec heap storage
        // does not move when `me` does).
        unsafe { rtcCommitScene(me.scene) };
        me.check("rtcCommitScene")?;
        Ok(me)
    }

    fn attach_triangles(&mut self, nv: usize, nt: usize) -> Result<()> {
        // SAFETY: `device` is live.
        let geom = unsafe { rtcNewGeometry(self.device, RTC_GEOMETRY_TYPE_TRIANGLE) };
        if geom.is_null() {
            return Err(self.error("rtcNewGeometry(TRIANGLE)"));
        }
        // SAFETY: `geom` is live. The vertex view covers `nv` items of 12
        // bytes in `vertices` (3 nv + 1 floats, so the last item can be read
        // with a 16-byte load); the index view covers `nt` items of 12 bytes
        // in `indices`. Both buffers live as long as the scene (see Drop) and
        // indices were checked to be < nv. The geometry's reference moves to
        // the scene on attach and ours is released on every path.
        unsafe {
            rtcSetSharedGeometryBuffer(
                geom,
                RTC_BUFFER_TYPE_VERTEX,
                0,
                RTC_FORMAT_FLOAT3,
                self.vertices.as_ptr().cast(),
                0,
                3 * size_of::<f32>(),
                nv,
            );
            rtcSetSharedGeometryBuffer(
                geom,
                RTC_BUFFER_TYPE_INDEX,
                0,
                RTC_FORMAT_UINT3,
                self.indices.as_ptr().cast(),
                0,
                size_of::<[u32; 3]>(),
                nt,
            );
            let r = self.check("rtcSetSharedGeometryBuffer").and_then(|()| {
                rtcCommitGeometry(geom);
                self.check("rtcCommitGeometry")
            });
            let r = r.and_then(|()| {
                rtcAttachGeometry(self.scene, geom);
                self.check("rtcAttachGeometry")
            });
            rtcReleaseGeometry(geom);
            r
        }
    }

    /// The error Embree reports for the calling thread (clearing it), if any.
    fn check(&self, what: &str) -> Result<()> {
        // SAFETY: `device` is live (checked non-null before any `check`).
        let code = unsafe { rtcGetDeviceError(self.device) };
        if code == RTC_ERROR_NONE {
            Ok(())
        } else {
            Err(self.describe(what, code))
        }
    }

    /// An error for a call that failed without necessarily setting a code.
    fn error(&self, what: &str) -> Error {
        // SAFETY: `device` is live.
        let code = unsafe { rtcGetDeviceError(self.device) };
        self.describe(what, code)
    }

    fn describe(&self, what: &str, code: RTCError) -> Error {
        // SAFETY: `state` is live until Drop.
        let state = unsafe { &*self.state };
        let detail = state.last_error.lock().ok().and_then(|mut m| m.take());
        match detail {
            Some(d) => Error::invalid(format!("embree: {what}: {} ({d})", error_name(code))),
            None => Error::invalid(format!("embree: {what}: {}", error_name(code))),
        }
    }

    /// Bytes Embree holds now for this device (the built BVH and primitive
    /// blocks), as reported to the memory-monitor callback.
    pub fn memory_bytes(&self) -> usize {
        // SAFETY: `state` is live until Drop.
        let state = unsafe { &*self.state };
        state.current.load(Ordering::Relaxed).max(0) as usize
    }

    /// The most bytes Embree held at once for this device, build included.
    pub fn peak_memory_bytes(&self) -> usize {
        // SAFETY: `state` is live until Drop.
        let state = unsafe { &*self.state };
        state.peak.load(Ordering::Relaxed).max(0) as usize
    }

    /// The number of triangles in the scene.
    pub fn len(&self) -> usize {
        self.indices.len()
    }

    pub fn is_empty(&self) -> bool {
        self.indices.is_empty()
    }

    pub fn options(&self) -> EmbreeOptions {
        self.options
    }

    /// The scene's bounds as Embree computed them (`Aabb::EMPTY` when empty).
    pub fn bounds(&self) -> Aabb {
        if self.is_empty() {
            return Aabb::EMPTY;
        }
        let mut b = RTCBounds::default();
        // SAFETY: the scene is committed; `b` is 16-byte aligned and writable.
        unsafe { rtcGetSceneBounds(self.scene, &mut b) };
        Aabb::new(
            Vec3::new(b.lower_x, b.lower_y, b.lower_z),
            Vec3::new(b.upper_x, b.upper_y, b.upper_z),
        )
    }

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
        let chunks = rays.par_chunks(CHUNK).zip(out.par_chunks_mut(CHUNK));
        match mode {
            EmbreeMode::Single => chunks.for_each(|(r, o)| self.intersect_single(r, coherent, o)),
            EmbreeMode::Packet8 => chunks.for_each_init(Box::<RTCRayHit8>::default, |p, (r, o)| {
                self.intersect_packets(&mut **p, r, coherent, o)
            }),
            EmbreeMode::Packet16 => chunks
                .for_each_init(Box::<RTCRayHit16>::default, |p, (r, o)| {
                    self.intersect_packets(&mut **p, r, coherent, o)
                }),
            EmbreeMode::Stream => chunks.for_each_init(
                || Vec::with_capacity(CHUNK),
                |s, (r, o)| self.intersect_stream(s, r, coherent, o),
            ),
        }
    }

    /// Whether each ray hits anything in its interval, written to `out[i]`.
    /// Parallel and per mode as [`EmbreeScene::intersect`].
    ///
    /// # Panics
    /// If `out.len() != rays.len()`.
    pub fn occluded(&self, rays: &[Ray], mode: EmbreeMode, coherent: bool, out: &mut [bool]) {
        assert_eq!(rays.len(), out.len(), "embree: one answer per ray");
        let chunks = rays.par_chunks(CHUNK).zip(out.par_chunks_mut(CHUNK));
        match mode {
            EmbreeMode::Single => chunks.for_each(|(r, o)| self.occluded_single(r, coherent, o)),
            EmbreeMode::Packet8 => chunks.for_each_init(Box::<RTCRay8>::default, |p, (r, o)| {
                self.occluded_packets(&mut **p, r, coherent, o)
            }),
            EmbreeMode::Packet16 => chunks.for_each_init(Box::<RTCRay16>::default, |p, (r, o)| {
                self.occluded_packets(&mut **p, r, coherent, o)
            }),
            EmbreeMode::Stream => chunks.for_each_init(
                || Vec::with_capacity(CHUNK),
                |s, (r, o)| self.occluded_stream(s, r, coherent, o),
            ),
        }
    }

    fn intersect_single(&self, rays: &[Ray], coherent: bool, out: &mut [Hit]) {
        let mut ctx = Self::context(coherent);
        let mut rh = RTCRayHit::default();
        for (r, o) in rays.iter().zip(out) {
            if !traceable(r) {
                *o = Hit::MISS;
                continue;
            }
            rh.ray = rtc_ray(r);
            rh.hit = fresh_hit();
            // SAFETY: the scene is committed; `ctx` and `rh` are live, and
            // `rh` is 16-byte aligned (`RTCRay`/`RTCHit` are align(16)).
            unsafe { rtcIntersect1(self.scene, &mut ctx, &mut rh) };
            *o = to_hit(
                rh.hit.geomID,
                rh.ray.tfar,
                rh.hit.primID,
                rh.hit.u,
                rh.hit.v,
            );
        }
    }

    fn occluded_single(&self, rays: &[Ray], coherent: bool, out: &mut [bool]) {
        let mut ctx = Self::context(coherent);
        for (r, o) in rays.iter().zip(out) {
            if !traceable(r) {
                *o = false;
                continue;
            }
            let mut ray = rtc_ray(r);
            // SAFETY: the scene is committed; `ctx` and `ray` are live and
            // `ray` is 16-byte aligned.
            unsafe { rtcOccluded1(self.scene, &mut ctx, &mut ray) };
            *o = ray.tfar == f32::NEG_INFINITY;
        }
    }

    fn intersect_packets<P: HitPacket>(
        &self,
        p: &mut P,
        rays: &[Ray],
        coherent: bool,
        out: &mut [Hit],
    ) {
        let mut ctx = Self::context(coherent);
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
                // SAFETY: see `HitPacket::trace`; `valid` has 16 >= N lanes,
                // 64-byte aligned, and `p` lives in an aligned Box.
                unsafe { p.trace(valid.0.as_ptr(), self.scene, &mut ctx) };
            }
            for (i, o) in out.iter_mut().enumerate() {
                *o = if valid.0[i] != 0 { p.hit(i) } else { Hit::MISS };
            }
        }
    }

    fn occluded_packets<P: RayPacket>(
        &self,
        p: &mut P,
        rays: &[Ray],
        coherent: bool,
        out: &mut [bool],
    ) {
        let mut ctx = Self::context(coherent);
        for (rays, out) in rays.chunks(P::N).zip(out.chunks_mut(P::N)) {
            let mut valid = ValidMask([0; 16]);
            for (i, r) in rays.iter().enumerate() {
                if traceable(r) {
                    p.set(i, &rtc_ray(r));
                    valid.0[i] = -1;
                }
            }
            if valid.0.iter().any(|&v| v != 0) {
                // SAFETY: see `RayPacket::trace`; as in `intersect_packets`.
                unsafe { p.trace(valid.0.as_ptr(), self.scene, &mut ctx) };
            }
            for (i, o) in out.iter_mut().enumerate() {
                *o = valid.0[i] != 0 && p.tfar(i) == f32::NEG_INFINITY;
            }
        }
    }

    fn intersect_stream(
        &self,
        buf: &mut Vec<RTCRayHit>,
        rays: &[Ray],
        coherent: bool,
        out: &mut [Hit],
    ) {
        let mut ctx = Self::context(coherent);
        buf.clear();
        buf.extend(rays.iter().map(|r| RTCRayHit {
            ray: if traceable(r) { rtc_ray(r) } else { INACTIVE },
            hit: fresh_hit(),
        }));
        // SAFETY: the scene is committed; `buf` holds `buf.len()` (<= CHUNK,
        // fits u32) contiguous, 16-byte aligned RTCRayHit at the given stride.
        unsafe {
            rtcIntersect1M(
                self.scene,
                &mut ctx,
                buf.as_mut_ptr(),
                buf.len() as u32,
                size_of::<RTCRayHit>(),
            )
        };
        for ((rh, r), o) in buf.iter().zip(rays).zip(out) {
            *o = if traceable(r) {
                to_hit(
                    rh.hit.geomID,
                    rh.ray.tfar,
                    rh.hit.primID,
                    rh.hit.u,
                    rh.hit.v,
                )
            } else {
                Hit::MISS
            };
        }
    }

    fn occluded_stream(
        &self,
        buf: &mut Vec<RTCRay>,
        rays: &[Ray],
        coherent: bool,
        out: &mut [bool],
    ) {
        let mut ctx = Self::context(coherent);
        buf.clear();
        buf.extend(
            rays.iter()
                .map(|r| if traceable(r) { rtc_ray(r) } else { INACTIVE }),
        );
        // SAFETY: as in `intersect_stream`, for RTCRay.
        unsafe {
            rtcOccluded1M(
                self.scene,
                &mut ctx,
                buf.as_mut_ptr(),
                buf.len() as u32,
                size_of::<RTCRay>(),
            )
        };
        for ((ray, r), o) in buf.iter().zip(rays).zip(out) {
            *o = traceable(r) && ray.tfar == f32::NEG_INFINITY;
        }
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

#[inline]
fn fresh_hit() -> RTCHit {
    RTCHit {
        geomID: RTC_INVALID_GEOMETRY_ID,
        primID: RTC_INVALID_GEOMETRY_ID,
        instID: [RTC_INVALID_GEOMETRY_ID; RTC_MAX_INSTANCE_LEVEL_COUNT],
        ..RTCHit::default()
    }
}

#[inline]
fn to_hit(geom_id: u32, t: f32, prim: u32, u: f32, v: f32) -> Hit {
    if geom_id == RTC_INVALID_GEOMETRY_ID {
        Hit::MISS
    } else {
        Hit { t, prim, u, v }
    }
}

/// An SoA ray/hit packet of `N` lanes (`RTCRayHit8`, `RTCRayHit16`).
trait HitPacket: Send {
    const N: usize;
    /// Loads lane `i` with `ray` and resets its hit.
    fn set(&mut self, i: usize, ray: &RTCRay);
    fn hit(&self, i: usize) -> Hit;
    /// # Safety
    /// `valid` points to at least `N` i32, aligned for the packet width, and
    /// `scene` is a committed scene.
    unsafe fn trace(&mut self, valid: *const i32, scene: RTCScene, ctx: &mut RTCIntersectContext);
}

/// An SoA ray packet of `N` lanes (`RTCRay8`, `RTCRay16`).
trait RayPacket: Send {
    const N: usize;
    fn set(&mut self, i: usize, ray: &RTCRay);
    fn tfar(&self, i: usize) -> f32;
    /// # Safety
    /// As for [`HitPacket::trace`].
    unsafe fn trace(&mut self, valid: *const i32, scene: RTCScene, ctx: &mut RTCIntersectContext);
}

macro_rules! scatter {
    ($p:expr, $i:expr, $r:expr) => {{
        let (p, i, r) = ($p, $i, $r);
        p.org_x[i] = r.org_x;
        p.org_y[i] = r.org_y;
        p.org_z[i] = r.org_z;
        p.tnear[i] = r.tnear;
        p.dir_x[i] = r.dir_x;
        p.dir_y[i] = r.dir_y;
        p.dir_z[i] = r.dir_z;
        p.time[i] = r.time;
        p.tfar[i] = r.tfar;
        p.mask[i] = r.mask;
        p.id[i] = r.id;
        p.flags[i] = r.flags;
    }};
}

macro_rules! packets {
    ($rayhit:ty, $ray:ty, $n:literal, $isect:ident, $occl:ident) => {
        impl HitPacket for $rayhit {
            const N: usize = $n;
            #[inline]
            fn set(&mut self, i: usize, ray: &RTCRay) {
                scatter!(&mut self.ray, i, ray);
                self.hit.geomID[i] = RTC_INVALID_GEOMETRY_ID;
                self.hit.primID[i] = RTC_INVALID_GEOMETRY_ID;
                self.hit.instID[0][i] = RTC_INVALID_GEOMETRY_ID;
            }
            #[inline]
            fn hit(&self, i: usize) -> Hit {
                let h = &self.hit;
                to_hit(h.geomID[i], self.ray.tfar[i], h.primID[i], h.u[i], h.v[i])
            }
            #[inline]
            unsafe fn trace(
                &mut self,
                valid: *const i32,
                scene: RTCScene,
                ctx: &mut RTCIntersectContext,
            ) {
                // SAFETY: the caller's contract; `self` has the packet type's
                // alignment (32 for 8 lanes, 64 for 16) by construction.
                unsafe { $isect(valid, scene, ctx, self) }
            }
        }

        impl RayPacket for $ray {
            const N: usize = $n;
            #[inline]
            fn set(&mut self, i: usize, ray: &RTCRay) {
                scatter!(self, i, ray);
            }
            #[inline]
            fn tfar(&self, i: usize) -> f32 {
                self.tfar[i]
            }
            #[inline]
            unsafe fn trace(
                &mut self,
                valid: *const i32,
                scene: RTCScene,
                ctx: &mut RTCIntersectContext,
            ) {
                // SAFETY: as for the hit packet above.
                unsafe { $occl(valid, scene, ctx, self) }
            }
        }
    };
}
packets!(RTCRayHit8, RTCRay8, 8, rtcIntersect8, rtcOccluded8);
packets!(RTCRayHit16, RTCRay16, 16, rtcIntersect16, rtcOccluded16);
