//! Hand-written FFI to Embree 3.13 (`embree3/rtcore.h`), only what strahl uses.
//!
//! Compiled against a library built with `RTC_MAX_INSTANCE_LEVEL_COUNT == 1`
//! and `RTC_MIN_WIDTH == 0` (Debian's build, see `rtcore_config.h`); both
//! change the layout of [`RTCHit`] and [`RTCIntersectContext`].
//! C enums are `int`-sized and passed as `u32` constants. The `const _`
//! block at the end checks every `#[repr(C)]` layout against the sizes,
//! alignments and offsets of the 3.13.5 headers at compile time.
#![allow(non_camel_case_types, non_snake_case, clippy::upper_case_acronyms)]

use std::ffi::{c_char, c_void};
use std::marker::{PhantomData, PhantomPinned};

/// `RTC_MAX_INSTANCE_LEVEL_COUNT` of the installed library.
pub const RTC_MAX_INSTANCE_LEVEL_COUNT: usize = 1;
/// `RTC_INVALID_GEOMETRY_ID`, `(unsigned int)-1`.
pub const RTC_INVALID_GEOMETRY_ID: u32 = u32::MAX;

macro_rules! opaque {
    ($($name:ident),*) => {$(
        #[doc = concat!("The opaque C type `", stringify!($name), "` (only used behind pointers).")]
        #[repr(C)]
        pub struct $name {
            _data: [u8; 0],
            _marker: PhantomData<(*mut u8, PhantomPinned)>,
        }
    )*};
}
opaque!(RTCDeviceTy, RTCSceneTy, RTCGeometryTy, RTCRayN, RTCHitN);

/// `RTCDevice`, a handle to a device (reference counted by Embree).
pub type RTCDevice = *mut RTCDeviceTy;
/// `RTCScene`, a handle to a scene (reference counted by Embree).
pub type RTCScene = *mut RTCSceneTy;
/// `RTCGeometry`, a handle to a geometry (reference counted by Embree).
pub type RTCGeometry = *mut RTCGeometryTy;

/// `enum RTCError`.
pub type RTCError = u32;
/// `RTC_ERROR_NONE`: no error occurred.
pub const RTC_ERROR_NONE: RTCError = 0;
/// `RTC_ERROR_UNKNOWN`: an unknown error occurred.
pub const RTC_ERROR_UNKNOWN: RTCError = 1;
/// `RTC_ERROR_INVALID_ARGUMENT`: an invalid argument was specified.
pub const RTC_ERROR_INVALID_ARGUMENT: RTCError = 2;
/// `RTC_ERROR_INVALID_OPERATION`: the operation is not allowed here.
pub const RTC_ERROR_INVALID_OPERATION: RTCError = 3;
/// `RTC_ERROR_OUT_OF_MEMORY`: there is not enough memory.
pub const RTC_ERROR_OUT_OF_MEMORY: RTCError = 4;
/// `RTC_ERROR_UNSUPPORTED_CPU`: the CPU lacks the ISA Embree needs.
pub const RTC_ERROR_UNSUPPORTED_CPU: RTCError = 5;
/// `RTC_ERROR_CANCELLED`: the operation was cancelled (e.g. by the memory
/// monitor returning false).
pub const RTC_ERROR_CANCELLED: RTCError = 6;

/// `enum RTCFormat` (the two strahl uses).
pub type RTCFormat = u32;
/// `RTC_FORMAT_UINT3`: three `unsigned int` (a triangle's vertex indices).
pub const RTC_FORMAT_UINT3: RTCFormat = 0x5003;
/// `RTC_FORMAT_FLOAT3`: three `float` (a vertex position).
pub const RTC_FORMAT_FLOAT3: RTCFormat = 0x9003;

/// `enum RTCBuildQuality`.
pub type RTCBuildQuality = u32;
/// `RTC_BUILD_QUALITY_LOW`: the fastest build (Morton codes).
pub const RTC_BUILD_QUALITY_LOW: RTCBuildQuality = 0;
/// `RTC_BUILD_QUALITY_MEDIUM`: binned SAH, the default for static scenes.
pub const RTC_BUILD_QUALITY_MEDIUM: RTCBuildQuality = 1;
/// `RTC_BUILD_QUALITY_HIGH`: SAH with spatial splits.
pub const RTC_BUILD_QUALITY_HIGH: RTCBuildQuality = 2;
/// `RTC_BUILD_QUALITY_REFIT`: refit the existing BVH (geometries only).
pub const RTC_BUILD_QUALITY_REFIT: RTCBuildQuality = 3;

/// `enum RTCSceneFlags` (a bit set).
pub type RTCSceneFlags = u32;
/// `RTC_SCENE_FLAG_NONE`: no flags.
pub const RTC_SCENE_FLAG_NONE: RTCSceneFlags = 0;
/// `RTC_SCENE_FLAG_DYNAMIC`: the scene is rebuilt often.
pub const RTC_SCENE_FLAG_DYNAMIC: RTCSceneFlags = 1 << 0;
/// `RTC_SCENE_FLAG_COMPACT`: a compact BVH, less memory, slower traversal.
pub const RTC_SCENE_FLAG_COMPACT: RTCSceneFlags = 1 << 1;
/// `RTC_SCENE_FLAG_ROBUST`: robust (watertight-leaning) traversal and tests.
pub const RTC_SCENE_FLAG_ROBUST: RTCSceneFlags = 1 << 2;
/// `RTC_SCENE_FLAG_CONTEXT_FILTER_FUNCTION`: call the context's filter.
pub const RTC_SCENE_FLAG_CONTEXT_FILTER_FUNCTION: RTCSceneFlags = 1 << 3;

/// `enum RTCIntersectContextFlags`.
pub type RTCIntersectContextFlags = u32;
/// `RTC_INTERSECT_CONTEXT_FLAG_NONE`: no flags.
pub const RTC_INTERSECT_CONTEXT_FLAG_NONE: RTCIntersectContextFlags = 0;
/// `RTC_INTERSECT_CONTEXT_FLAG_INCOHERENT`: the rays are incoherent (default).
pub const RTC_INTERSECT_CONTEXT_FLAG_INCOHERENT: RTCIntersectContextFlags = 0;
/// `RTC_INTERSECT_CONTEXT_FLAG_COHERENT`: the rays are coherent (primary rays).
pub const RTC_INTERSECT_CONTEXT_FLAG_COHERENT: RTCIntersectContextFlags = 1 << 0;

/// `enum RTCBufferType` (the two strahl uses).
pub type RTCBufferType = u32;
/// `RTC_BUFFER_TYPE_INDEX`: the index buffer.
pub const RTC_BUFFER_TYPE_INDEX: RTCBufferType = 0;
/// `RTC_BUFFER_TYPE_VERTEX`: the vertex buffer.
pub const RTC_BUFFER_TYPE_VERTEX: RTCBufferType = 1;

/// `enum RTCGeometryType` (the one strahl uses).
pub type RTCGeometryType = u32;
/// `RTC_GEOMETRY_TYPE_TRIANGLE`: a triangle mesh.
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
    /// The lanes' valid mask (-1 valid, 0 invalid); the filter may clear it.
    pub valid: *mut i32,
    /// The geometry's user pointer.
    pub geometryUserPtr: *mut c_void,
    /// The intersection context of the query.
    pub context: *mut RTCIntersectContext,
    /// The `N`-wide ray packet.
    pub ray: *mut RTCRayN,
    /// The `N`-wide hit packet.
    pub hit: *mut RTCHitN,
    /// The packet width.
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
    /// The `RTC_INTERSECT_CONTEXT_FLAG_*` bits.
    pub flags: RTCIntersectContextFlags,
    /// The context's filter function (called with
    /// `RTC_SCENE_FLAG_CONTEXT_FILTER_FUNCTION` only).
    pub filter: RTCFilterFunctionN,
    /// The instance ID stack.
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
    /// The lower corner's x.
    pub lower_x: f32,
    /// The lower corner's y.
    pub lower_y: f32,
    /// The lower corner's z.
    pub lower_z: f32,
    /// Padding.
    pub align0: f32,
    /// The upper corner's x.
    pub upper_x: f32,
    /// The upper corner's y.
    pub upper_y: f32,
    /// The upper corner's z.
    pub upper_z: f32,
    /// Padding.
    pub align1: f32,
}

/// `struct RTCRay`, 16-byte aligned.
#[repr(C, align(16))]
#[derive(Clone, Copy, Debug, Default)]
pub struct RTCRay {
    /// The origin's x.
    pub org_x: f32,
    /// The origin's y.
    pub org_y: f32,
    /// The origin's z.
    pub org_z: f32,
    /// The start of the interval (exclusive in the triangle kernels, >= 0).
    pub tnear: f32,
    /// The direction's x.
    pub dir_x: f32,
    /// The direction's y.
    pub dir_y: f32,
    /// The direction's z.
    pub dir_z: f32,
    /// The time for motion blur.
    pub time: f32,
    /// The end of the interval; the hit distance after `rtcIntersect*`,
    /// `-inf` after `rtcOccluded*` when occluded.
    pub tfar: f32,
    /// The ray mask.
    pub mask: u32,
    /// The ray ID.
    pub id: u32,
    /// The ray flags.
    pub flags: u32,
}

/// `struct RTCHit`, 16-byte aligned.
#[repr(C, align(16))]
#[derive(Clone, Copy, Debug, Default)]
pub struct RTCHit {
    /// The unnormalised geometric normal's x.
    pub Ng_x: f32,
    /// The unnormalised geometric normal's y.
    pub Ng_y: f32,
    /// The unnormalised geometric normal's z.
    pub Ng_z: f32,
    /// The barycentric `u` (weight of the second vertex).
    pub u: f32,
    /// The barycentric `v` (weight of the third vertex).
    pub v: f32,
    /// The primitive (triangle) ID.
    pub primID: u32,
    /// The geometry ID; `RTC_INVALID_GEOMETRY_ID` for a miss.
    pub geomID: u32,
    /// The instance ID stack.
    pub instID: [u32; RTC_MAX_INSTANCE_LEVEL_COUNT],
}

/// `struct RTCRayHit`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default)]
pub struct RTCRayHit {
    /// The ray.
    pub ray: RTCRay,
    /// The hit.
    pub hit: RTCHit,
}

macro_rules! soa {
    ($ray:ident, $hit:ident, $rayhit:ident, $n:literal, $align:literal) => {
        #[doc = concat!("`struct ", stringify!($ray), "`, SoA, ", stringify!($align), "-byte aligned; fields as in [`RTCRay`], one per lane.")]
        #[repr(C, align($align))]
        #[derive(Clone, Copy, Debug, Default)]
        pub struct $ray {
            /// The origins' x.
            pub org_x: [f32; $n],
            /// The origins' y.
            pub org_y: [f32; $n],
            /// The origins' z.
            pub org_z: [f32; $n],
            /// The starts of the intervals.
            pub tnear: [f32; $n],
            /// The directions' x.
            pub dir_x: [f32; $n],
            /// The directions' y.
            pub dir_y: [f32; $n],
            /// The directions' z.
            pub dir_z: [f32; $n],
            /// The times for motion blur.
            pub time: [f32; $n],
            /// The ends of the intervals (hit distance, or `-inf` if occluded).
            pub tfar: [f32; $n],
            /// The ray masks.
            pub mask: [u32; $n],
            /// The ray IDs.
            pub id: [u32; $n],
            /// The ray flags.
            pub flags: [u32; $n],
        }

        #[doc = concat!("`struct ", stringify!($hit), "`, SoA, ", stringify!($align), "-byte aligned; fields as in [`RTCHit`], one per lane.")]
        #[repr(C, align($align))]
        #[derive(Clone, Copy, Debug)]
        pub struct $hit {
            /// The geometric normals' x.
            pub Ng_x: [f32; $n],
            /// The geometric normals' y.
            pub Ng_y: [f32; $n],
            /// The geometric normals' z.
            pub Ng_z: [f32; $n],
            /// The barycentric `u`s.
            pub u: [f32; $n],
            /// The barycentric `v`s.
            pub v: [f32; $n],
            /// The primitive IDs.
            pub primID: [u32; $n],
            /// The geometry IDs (`RTC_INVALID_GEOMETRY_ID` for a miss).
            pub geomID: [u32; $n],
            /// The instance ID stacks.
            pub instID: [[u32; $n]; RTC_MAX_INSTANCE_LEVEL_COUNT],
        }

        #[doc = concat!("`struct ", stringify!($rayhit), "`.")]
        #[repr(C)]
        #[derive(Clone, Copy, Debug, Default)]
        pub struct $rayhit {
            /// The rays.
            pub ray: $ray,
            /// The hits.
            pub hit: $hit,
        }

        impl Default for $hit {
            /// No hit: every ID `RTC_INVALID_GEOMETRY_ID`, the rest 0.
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
    /// Creates a device from a config string (`"threads=N"`, or empty).
    pub fn rtcNewDevice(config: *const c_char) -> RTCDevice;
    /// Releases a reference to a device.
    pub fn rtcReleaseDevice(device: RTCDevice);
    /// Returns and clears the calling thread's error for the device (for a
    /// null device, the error of the last `rtcNewDevice`).
    pub fn rtcGetDeviceError(device: RTCDevice) -> RTCError;
    /// Sets the device's error callback.
    pub fn rtcSetDeviceErrorFunction(
        device: RTCDevice,
        error: RTCErrorFunction,
        userPtr: *mut c_void,
    );
    /// Sets the device's memory-monitor callback.
    pub fn rtcSetDeviceMemoryMonitorFunction(
        device: RTCDevice,
        memoryMonitor: RTCMemoryMonitorFunction,
        userPtr: *mut c_void,
    );

    // rtcore_geometry.h
    /// Creates a geometry of the given type.
    pub fn rtcNewGeometry(device: RTCDevice, type_: RTCGeometryType) -> RTCGeometry;
    /// Releases a reference to a geometry.
    pub fn rtcReleaseGeometry(geometry: RTCGeometry);
    /// Commits a geometry's changes.
    pub fn rtcCommitGeometry(geometry: RTCGeometry);
    /// Shares a buffer owned by the caller with a geometry (no copy).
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
    /// Creates a scene.
    pub fn rtcNewScene(device: RTCDevice) -> RTCScene;
    /// Releases a reference to a scene (and with it its geometries').
    pub fn rtcReleaseScene(scene: RTCScene);
    /// Attaches a geometry to a scene and returns its geometry ID.
    pub fn rtcAttachGeometry(scene: RTCScene, geometry: RTCGeometry) -> u32;
    /// Commits (builds) a scene.
    pub fn rtcCommitScene(scene: RTCScene);
    /// Sets a scene's BVH build quality.
    pub fn rtcSetSceneBuildQuality(scene: RTCScene, quality: RTCBuildQuality);
    /// Sets a scene's flags.
    pub fn rtcSetSceneFlags(scene: RTCScene, flags: RTCSceneFlags);
    /// Writes a committed scene's bounds.
    pub fn rtcGetSceneBounds(scene: RTCScene, bounds_o: *mut RTCBounds);

    /// The closest hit of one ray.
    pub fn rtcIntersect1(
        scene: RTCScene,
        context: *mut RTCIntersectContext,
        rayhit: *mut RTCRayHit,
    );
    /// The closest hits of a packet of 4 rays (16-byte aligned `valid`).
    pub fn rtcIntersect4(
        valid: *const i32,
        scene: RTCScene,
        context: *mut RTCIntersectContext,
        rayhit: *mut RTCRayHit4,
    );
    /// The closest hits of a packet of 8 rays (32-byte aligned `valid`).
    pub fn rtcIntersect8(
        valid: *const i32,
        scene: RTCScene,
        context: *mut RTCIntersectContext,
        rayhit: *mut RTCRayHit8,
    );
    /// The closest hits of a packet of 16 rays (64-byte aligned `valid`).
    pub fn rtcIntersect16(
        valid: *const i32,
        scene: RTCScene,
        context: *mut RTCIntersectContext,
        rayhit: *mut RTCRayHit16,
    );
    /// The closest hits of a stream of `M` single rays at `byteStride`.
    pub fn rtcIntersect1M(
        scene: RTCScene,
        context: *mut RTCIntersectContext,
        rayhit: *mut RTCRayHit,
        M: u32,
        byteStride: usize,
    );

    /// Whether one ray is occluded (`tfar` set to `-inf` if so).
    pub fn rtcOccluded1(scene: RTCScene, context: *mut RTCIntersectContext, ray: *mut RTCRay);
    /// Occlusion of a packet of 4 rays (16-byte aligned `valid`).
    pub fn rtcOccluded4(
        valid: *const i32,
        scene: RTCScene,
        context: *mut RTCIntersectContext,
        ray: *mut RTCRay4,
    );
    /// Occlusion of a packet of 8 rays (32-byte aligned `valid`).
    pub fn rtcOccluded8(
        valid: *const i32,
        scene: RTCScene,
        context: *mut RTCIntersectContext,
        ray: *mut RTCRay8,
    );
    /// Occlusion of a packet of 16 rays (64-byte aligned `valid`).
    pub fn rtcOccluded16(
        valid: *const i32,
        scene: RTCScene,
        context: *mut RTCIntersectContext,
        ray: *mut RTCRay16,
    );
    /// Occlusion of a stream of `M` single rays at `byteStride`.
    pub fn rtcOccluded1M(
        scene: RTCScene,
        context: *mut RTCIntersectContext,
        ray: *mut RTCRay,
        M: u32,
        byteStride: usize,
    );
}
