//! Device and scene creation: [`EmbreeScene::new`] makes a device (with the
//! memory-monitor and error callbacks), a scene with the build [`Quality`] and
//! flags of its [`EmbreeOptions`], and one triangle geometry over buffers the
//! scene owns, and commits it. The queries are in [`super::query`].

use super::sys::*;
use crate::geometry::TriangleMesh;
use crate::math::Aabb;
use crate::{Error, Result};
use glam::Vec3;
use std::ffi::{CStr, CString, c_char, c_void};
use std::fmt;
use std::ptr;
use std::sync::Mutex;
use std::sync::atomic::{AtomicIsize, Ordering};

/// Embree's BVH build quality (`RTCBuildQuality`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum Quality {
    /// `RTC_BUILD_QUALITY_MEDIUM`, Embree's default for static scenes.
    #[default]
    Medium,
    /// `RTC_BUILD_QUALITY_HIGH`: spatial splits, slower build.
    High,
}

crate::named_enum!(Quality, "embree build quality", [Medium => "medium", High => "high"]);

impl Quality {
    /// The `RTCBuildQuality` constant.
    fn raw(self) -> RTCBuildQuality {
        match self {
            Quality::Medium => RTC_BUILD_QUALITY_MEDIUM,
            Quality::High => RTC_BUILD_QUALITY_HIGH,
        }
    }
}

/// How a scene is built.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct EmbreeOptions {
    /// The BVH build quality.
    pub quality: Quality,
    /// `RTC_SCENE_FLAG_ROBUST`: watertight-leaning traversal and triangle
    /// tests, somewhat slower.
    pub robust: bool,
    /// Embree's build threads (device config `threads=N`; `0` means all
    /// hardware threads, as does `None`). Queries run on rayon's pool.
    pub threads: Option<usize>,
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

/// A short name for an `RTCError` code.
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
    /// The committed scene the queries of [`super::query`] trace.
    pub(super) scene: RTCScene,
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

    /// Creates the triangle geometry over the owned buffers, commits it and
    /// attaches it to the scene.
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

    /// The error for `code`, with the error callback's last message if any.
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

    /// Whether the scene has no triangles.
    pub fn is_empty(&self) -> bool {
        self.indices.is_empty()
    }

    /// The options the scene was built with.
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
}
