//! Embree's own SAH builder as a reference for strahl's: `rtcBuildBVH`
//! (Embree 3's user-BVH builder, `rtcore_builder.h`) at
//! `RTC_BUILD_QUALITY_MEDIUM` over strahl's primitive boxes
//! ([`BuildPrim`]), with strahl's cost constants, leaf size and block size,
//! its callbacks writing nodes and leaves into a strahl-side arena
//! ([`Arena`]). The tree comes back as a [`Bvh2`], so strahl evaluates its
//! SAH cost with its own cost function and collapses it with its own
//! collapse: the comparison is between the two builders' split choices
//! only.
//!
//! At medium quality `rtcBuildBVH` runs Embree's binned SAH builder
//! (`BVHBuilderBinnedSAH`, the builder behind its triangle BVHs at the same
//! quality) on the device's threads. Spatial splits (high quality) need a
//! split callback and duplicate references, which a [`Bvh2`] that lists
//! every primitive once cannot hold: not bound.
//!
//! The declarations below are this module's own; [`super::sys`] (the trace
//! bindings) is unchanged apart from what it already declares.

use super::sys::{
    RTCBounds, RTCDevice, RTCError, rtcGetDeviceError, rtcNewDevice, rtcReleaseDevice,
};
use crate::accel::BuildOptions;
use crate::accel::build::{BuildPrim, MEDIAN_DEPTH};
use crate::accel::bvh2::{Bvh2, Bvh2Node};
use crate::math::Aabb;
use crate::{Error, Result};
use glam::Vec3;
use std::cell::UnsafeCell;
use std::ffi::{CString, c_void};
use std::mem::MaybeUninit;
use std::ptr;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::time::Instant;

#[allow(non_camel_case_types, non_snake_case, clippy::upper_case_acronyms)]
mod ffi {
    //! `rtcore_builder.h` of Embree 3.13.5, as much as this module uses.
    use super::RTCBounds;
    use std::ffi::c_void;
    use std::marker::{PhantomData, PhantomPinned};

    /// The opaque `RTCBVHTy`.
    #[repr(C)]
    pub struct RTCBVHTy {
        _data: [u8; 0],
        _marker: PhantomData<(*mut u8, PhantomPinned)>,
    }
    /// `RTCBVH`.
    pub type RTCBVH = *mut RTCBVHTy;
    /// The opaque `RTCThreadLocalAllocatorTy`.
    #[repr(C)]
    pub struct RTCThreadLocalAllocatorTy {
        _data: [u8; 0],
        _marker: PhantomData<(*mut u8, PhantomPinned)>,
    }
    /// `RTCThreadLocalAllocator`.
    pub type RTCThreadLocalAllocator = *mut RTCThreadLocalAllocatorTy;

    /// `struct RTCBuildPrimitive`, 32-byte aligned.
    #[repr(C, align(32))]
    #[derive(Clone, Copy, Debug)]
    pub struct RTCBuildPrimitive {
        pub lower_x: f32,
        pub lower_y: f32,
        pub lower_z: f32,
        pub geomID: u32,
        pub upper_x: f32,
        pub upper_y: f32,
        pub upper_z: f32,
        pub primID: u32,
    }

    pub type RTCCreateNodeFunction = Option<
        unsafe extern "C" fn(
            allocator: RTCThreadLocalAllocator,
            childCount: u32,
            userPtr: *mut c_void,
        ) -> *mut c_void,
    >;
    pub type RTCSetNodeChildrenFunction = Option<
        unsafe extern "C" fn(
            nodePtr: *mut c_void,
            children: *mut *mut c_void,
            childCount: u32,
            userPtr: *mut c_void,
        ),
    >;
    pub type RTCSetNodeBoundsFunction = Option<
        unsafe extern "C" fn(
            nodePtr: *mut c_void,
            bounds: *mut *const RTCBounds,
            childCount: u32,
            userPtr: *mut c_void,
        ),
    >;
    pub type RTCCreateLeafFunction = Option<
        unsafe extern "C" fn(
            allocator: RTCThreadLocalAllocator,
            primitives: *const RTCBuildPrimitive,
            primitiveCount: usize,
            userPtr: *mut c_void,
        ) -> *mut c_void,
    >;
    pub type RTCSplitPrimitiveFunction = Option<
        unsafe extern "C" fn(
            primitive: *const RTCBuildPrimitive,
            dimension: u32,
            position: f32,
            leftBounds: *mut RTCBounds,
            rightBounds: *mut RTCBounds,
            userPtr: *mut c_void,
        ),
    >;
    pub type RTCProgressMonitorFunction =
        Option<unsafe extern "C" fn(ptr: *mut c_void, n: f64) -> bool>;

    /// `enum RTCBuildFlags`: `RTC_BUILD_FLAG_NONE`.
    pub const RTC_BUILD_FLAG_NONE: u32 = 0;

    /// `struct RTCBuildArguments`.
    #[repr(C)]
    pub struct RTCBuildArguments {
        pub byteSize: usize,
        pub buildQuality: u32,
        pub buildFlags: u32,
        pub maxBranchingFactor: u32,
        pub maxDepth: u32,
        pub sahBlockSize: u32,
        pub minLeafSize: u32,
        pub maxLeafSize: u32,
        pub traversalCost: f32,
        pub intersectionCost: f32,
        pub bvh: RTCBVH,
        pub primitives: *mut RTCBuildPrimitive,
        pub primitiveCount: usize,
        pub primitiveArrayCapacity: usize,
        pub createNode: RTCCreateNodeFunction,
        pub setNodeChildren: RTCSetNodeChildrenFunction,
        pub setNodeBounds: RTCSetNodeBoundsFunction,
        pub createLeaf: RTCCreateLeafFunction,
        pub splitPrimitive: RTCSplitPrimitiveFunction,
        pub buildProgress: RTCProgressMonitorFunction,
        pub userPtr: *mut c_void,
    }

    // The layouts of rtcore_builder.h on x86-64.
    const _: () = {
        use std::mem::{align_of, offset_of, size_of};
        assert!(size_of::<RTCBuildPrimitive>() == 32 && align_of::<RTCBuildPrimitive>() == 32);
        assert!(offset_of!(RTCBuildPrimitive, primID) == 28);
        assert!(offset_of!(RTCBuildArguments, traversalCost) == 36);
        assert!(offset_of!(RTCBuildArguments, bvh) == 48);
        assert!(offset_of!(RTCBuildArguments, createNode) == 80);
        assert!(offset_of!(RTCBuildArguments, userPtr) == 128);
        assert!(size_of::<RTCBuildArguments>() == 136);
    };

    unsafe extern "C" {
        /// `rtcNewBVH`: a BVH object owning the builder's allocations.
        pub fn rtcNewBVH(device: super::RTCDevice) -> RTCBVH;
        /// `rtcBuildBVH`: build; returns the root the callbacks made
        /// (null on error, with the device's error set).
        pub fn rtcBuildBVH(args: *const RTCBuildArguments) -> *mut c_void;
        /// `rtcReleaseBVH`.
        pub fn rtcReleaseBVH(bvh: RTCBVH);
    }
}

use ffi::*;

/// A node the callbacks made: an inner node's children's handles and
/// boxes (Embree hands them over in two calls), or a leaf's run of ids.
#[derive(Clone, Copy)]
struct Slot {
    /// Inner: the children's handles ([`Arena::handle`]).
    child: [usize; 2],
    /// Inner: the children's boxes.
    bounds: [Aabb; 2],
    /// Leaf: the run `ids[first..first + count]`.
    first: u32,
    count: u32,
}

const EMPTY_SLOT: Slot = Slot {
    child: [0; 2],
    bounds: [Aabb::EMPTY; 2],
    first: 0,
    count: 0,
};

/// The strahl-side arena the callbacks write into, from Embree's threads:
/// slots and ids taken by atomic counters, each written by the one call that
/// took it. A binary tree over `n` references has at most `n` leaves and
/// `n - 1` inner nodes, and its leaves hold `n` ids, so the arena never
/// fills; a callback that would overflow it (or gets a child count other
/// than 2) sets `broken` and returns a null handle, and the build is
/// reported as an error.
struct Arena {
    /// Uninitialised until taken (so untouched pages cost nothing): a
    /// slot is written by the callback that takes it before its handle is
    /// handed out.
    slots: Vec<UnsafeCell<MaybeUninit<Slot>>>,
    ids: Vec<UnsafeCell<u32>>,
    next_slot: AtomicUsize,
    next_id: AtomicUsize,
    broken: AtomicBool,
}

impl Arena {
    /// A handle for slot `i`: never null; bit 0 set for a leaf.
    fn handle(i: usize, leaf: bool) -> usize {
        ((i + 1) << 1) | leaf as usize
    }
    /// The slot and kind of a handle.
    fn slot(h: usize) -> Option<(usize, bool)> {
        (h >= 2).then(|| ((h >> 1) - 1, h & 1 == 1))
    }
    /// Take a slot (written empty), or `None` (and `broken`) when none is
    /// left.
    fn take(&self) -> Option<usize> {
        let i = self.next_slot.fetch_add(1, Ordering::Relaxed);
        if i < self.slots.len() {
            let s = self.slot_mut(i)?;
            // SAFETY: slot `i` was just taken by this call alone.
            unsafe { s.write(EMPTY_SLOT) };
            Some(i)
        } else {
            self.broken.store(true, Ordering::Relaxed);
            None
        }
    }
    /// The slot `i` for writing (`None`, and `broken`, past the arena's
    /// end). The caller writes it only if it took `i` (or holds the handle
    /// Embree passes to the one call per node that sets it), so no other
    /// thread touches it meanwhile.
    fn slot_mut(&self, i: usize) -> Option<*mut Slot> {
        let s = self.slots.get(i).map(|c| c.get().cast::<Slot>());
        if s.is_none() {
            self.broken.store(true, Ordering::Relaxed);
        }
        s
    }
    /// A taken slot, after the build.
    fn get(&self, i: usize) -> Option<&Slot> {
        // SAFETY: slots below `next_slot` (and the arena's length) were
        // written by `take`; the build is over, so nothing writes them now.
        (i < self.next_slot.load(Ordering::Relaxed).min(self.slots.len()))
            .then(|| unsafe { (*self.slots[i].get()).assume_init_ref() })
    }
}

unsafe extern "C" fn create_node(
    _alloc: RTCThreadLocalAllocator,
    child_count: u32,
    user: *mut c_void,
) -> *mut c_void {
    // SAFETY: `user` is the `Arena` passed in `EmbreeBuilder::build`, alive for the build.
    let arena = unsafe { &*(user as *const Arena) };
    if child_count != 2 {
        arena.broken.store(true, Ordering::Relaxed);
        return ptr::null_mut();
    }
    match arena.take() {
        Some(i) => Arena::handle(i, false) as *mut c_void,
        None => ptr::null_mut(),
    }
}

/// The arena and the slot of inner node `node` where Embree hands over a
/// binary node; the arena marked broken otherwise (a leaf handle, a bad
/// child count).
///
/// # Safety
/// `user` is the build's `Arena`, alive for the call.
unsafe fn binary_node<'a>(
    node: *mut c_void,
    child_count: u32,
    user: *mut c_void,
) -> Option<(&'a Arena, usize)> {
    // SAFETY: the caller's contract.
    let arena = unsafe { &*(user as *const Arena) };
    match Arena::slot(node as usize) {
        Some((i, false)) if child_count == 2 => Some((arena, i)),
        _ => {
            arena.broken.store(true, Ordering::Relaxed);
            None
        }
    }
}

unsafe extern "C" fn set_children(
    node: *mut c_void,
    children: *mut *mut c_void,
    child_count: u32,
    user: *mut c_void,
) {
    // SAFETY: as in `create_node`.
    let Some((arena, i)) = (unsafe { binary_node(node, child_count, user) }) else {
        return;
    };
    let Some(s) = arena.slot_mut(i) else { return };
    // SAFETY: Embree passes `child_count` child handles; slot `i` is this
    // node's, made by `create_node` and set by this one call.
    unsafe {
        (*s).child = [*children as usize, *children.add(1) as usize];
    }
}

unsafe extern "C" fn set_bounds(
    node: *mut c_void,
    bounds: *mut *const RTCBounds,
    child_count: u32,
    user: *mut c_void,
) {
    // SAFETY: as in `create_node`.
    let Some((arena, i)) = (unsafe { binary_node(node, child_count, user) }) else {
        return;
    };
    let aabb = |b: &RTCBounds| {
        Aabb::new(
            Vec3::new(b.lower_x, b.lower_y, b.lower_z),
            Vec3::new(b.upper_x, b.upper_y, b.upper_z),
        )
    };
    let Some(s) = arena.slot_mut(i) else { return };
    // SAFETY: Embree passes `child_count` pointers to live bounds; slot `i`
    // is this node's, set by this one call.
    unsafe {
        (*s).bounds = [aabb(&**bounds), aabb(&**bounds.add(1))];
    }
}

unsafe extern "C" fn create_leaf(
    _alloc: RTCThreadLocalAllocator,
    prims: *const RTCBuildPrimitive,
    count: usize,
    user: *mut c_void,
) -> *mut c_void {
    // SAFETY: as in `create_node`.
    let arena = unsafe { &*(user as *const Arena) };
    let first = arena.next_id.fetch_add(count, Ordering::Relaxed);
    if count == 0 || first + count > arena.ids.len() {
        arena.broken.store(true, Ordering::Relaxed);
        return ptr::null_mut();
    }
    let Some(s) = arena.take().and_then(|i| Some((i, arena.slot_mut(i)?))) else {
        return ptr::null_mut();
    };
    let (i, s) = s;
    // SAFETY: Embree passes `count` primitives; `first..first + count` was
    // taken by this call alone and is in range (checked above), as is slot `i`.
    unsafe {
        for k in 0..count {
            *arena.ids[first + k].get() = (*prims.add(k)).primID;
        }
        (*s).first = first as u32;
        (*s).count = count as u32;
    }
    Arena::handle(i, true) as *mut c_void
}

/// An Embree device for [`EmbreeBuilder::build`].
pub struct EmbreeBuilder {
    device: RTCDevice,
}

// SAFETY: the device handle is not tied to the creating thread.
unsafe impl Send for EmbreeBuilder {}

impl Drop for EmbreeBuilder {
    fn drop(&mut self) {
        // SAFETY: `device` is a live handle we own one reference to.
        unsafe { rtcReleaseDevice(self.device) }
    }
}

/// A tree `rtcBuildBVH` built, as strahl's binary BVH.
#[derive(Clone, Debug)]
pub struct EmbreeBvh {
    /// The tree: its leaves list strahl's primitive ids.
    pub bvh2: Bvh2,
    /// Seconds of the build: the primitive array filled and `rtcBuildBVH`.
    pub build_secs: f64,
    /// Seconds of reading the arena into [`EmbreeBvh::bvh2`].
    pub convert_secs: f64,
}

impl EmbreeBuilder {
    /// A device with `threads` build threads (`None`: all hardware threads).
    pub fn new(threads: Option<usize>) -> Result<Self> {
        let config = match threads {
            Some(n) => format!("threads={n}"),
            None => String::new(),
        };
        let config =
            CString::new(config).map_err(|_| Error::invalid("embree: bad device config"))?;
        // SAFETY: `config` is a NUL-terminated string alive for the call.
        let device = unsafe { rtcNewDevice(config.as_ptr()) };
        if device.is_null() {
            // SAFETY: a null device asks for the calling thread's error.
            let code = unsafe { rtcGetDeviceError(ptr::null_mut()) };
            return Err(Error::invalid(format!(
                "embree: rtcNewDevice failed (error {code})"
            )));
        }
        Ok(EmbreeBuilder { device })
    }

    /// The device's error code after a call, if any.
    fn error(&self) -> Option<RTCError> {
        // SAFETY: `device` is live.
        let code = unsafe { rtcGetDeviceError(self.device) };
        (code != 0).then_some(code)
    }

    /// Build Embree's medium-quality SAH tree over `prims` with `opts`'
    /// traversal and intersection costs, `max_leaf` and `block_size`
    /// (Embree's `sahBlockSize`), binary, into a [`Bvh2`] whose leaves list
    /// the primitives' ids. The depth is limited to [`MEDIAN_DEPTH`] (Embree
    /// makes large leaves near it).
    pub fn build(&self, prims: &[BuildPrim], opts: &BuildOptions) -> Result<EmbreeBvh> {
        opts.check()?;
        let n = prims.len();
        if n == 0 {
            return Ok(EmbreeBvh {
                bvh2: Bvh2 {
                    nodes: vec![Bvh2Node::leaf(Aabb::EMPTY, 0, 0)],
                    prim_ids: Vec::new(),
                },
                build_secs: 0.0,
                convert_secs: 0.0,
            });
        }
        if n >= u32::MAX as usize / 2 {
            return Err(Error::invalid(format!(
                "embree: {n} primitives are more than rtcBuildBVH's 32-bit ids allow"
            )));
        }
        let t = Instant::now();
        let mut refs: Vec<RTCBuildPrimitive> = prims
            .iter()
            .map(|p| RTCBuildPrimitive {
                lower_x: p.bounds.min.x,
                lower_y: p.bounds.min.y,
                lower_z: p.bounds.min.z,
                geomID: 0,
                upper_x: p.bounds.max.x,
                upper_y: p.bounds.max.y,
                upper_z: p.bounds.max.z,
                primID: p.id,
            })
            .collect();
        let mut slots = Vec::with_capacity(2 * n);
        // SAFETY: `MaybeUninit` needs no initialisation.
        unsafe { slots.set_len(2 * n) };
        let arena = Arena {
            slots,
            ids: (0..n).map(|_| UnsafeCell::new(0)).collect(),
            next_slot: AtomicUsize::new(0),
            next_id: AtomicUsize::new(0),
            broken: AtomicBool::new(false),
        };
        // SAFETY: `device` is live.
        let bvh = unsafe { rtcNewBVH(self.device) };
        if bvh.is_null() {
            return Err(Error::invalid("embree: rtcNewBVH failed"));
        }
        let args = RTCBuildArguments {
            byteSize: std::mem::size_of::<RTCBuildArguments>(),
            buildQuality: super::sys::RTC_BUILD_QUALITY_MEDIUM,
            buildFlags: RTC_BUILD_FLAG_NONE,
            maxBranchingFactor: 2,
            maxDepth: MEDIAN_DEPTH as u32,
            sahBlockSize: opts.block_size as u32,
            minLeafSize: 1,
            maxLeafSize: opts.max_leaf as u32,
            traversalCost: opts.traversal_cost,
            intersectionCost: opts.intersect_cost,
            bvh,
            primitives: refs.as_mut_ptr(),
            primitiveCount: n,
            primitiveArrayCapacity: n,
            createNode: Some(create_node),
            setNodeChildren: Some(set_children),
            setNodeBounds: Some(set_bounds),
            createLeaf: Some(create_leaf),
            splitPrimitive: None,
            buildProgress: None,
            userPtr: &arena as *const Arena as *mut c_void,
        };
        // SAFETY: `args` is a complete `RTCBuildArguments` of this library's
        // layout (checked above); `refs` holds `n` aligned primitives and is
        // not touched while Embree reorders it; the callbacks only write the
        // arena through its atomics and the slots they took; `bvh` is live.
        let root = unsafe { rtcBuildBVH(&args) } as usize;
        let build_secs = t.elapsed().as_secs_f64();
        let code = self.error();
        // SAFETY: the build is over; nothing refers to `bvh` any more (the
        // arena is ours, Embree's allocator was not used).
        unsafe { rtcReleaseBVH(bvh) };
        if let Some(code) = code {
            return Err(Error::invalid(format!(
                "embree: rtcBuildBVH failed (error {code})"
            )));
        }
        if root == 0 || arena.broken.load(Ordering::Relaxed) {
            return Err(Error::invalid(
                "embree: rtcBuildBVH made a node strahl's arena cannot hold",
            ));
        }
        let t = Instant::now();
        let bvh2 = read_tree(&arena, root, prims)?;
        Ok(EmbreeBvh {
            bvh2,
            build_secs,
            convert_secs: t.elapsed().as_secs_f64(),
        })
    }
}

/// The arena's tree from `root` as a [`Bvh2`]: depth first, children in
/// adjacent pairs, leaves' ids in tree order.
fn read_tree(arena: &Arena, root: usize, prims: &[BuildPrim]) -> Result<Bvh2> {
    let n = prims.len();
    let bad = || Error::invalid("embree: rtcBuildBVH's tree has a bad handle");
    let mut nodes = Vec::with_capacity(2 * n);
    let mut ids = Vec::with_capacity(n);
    // The root's box: the union of its children's (or its primitives').
    nodes.push(Bvh2Node::leaf(Aabb::EMPTY, 0, 0));
    // (handle, box, index of its node)
    let mut stack = vec![(root, None::<Aabb>, 0usize)];
    while let Some((h, b, at)) = stack.pop() {
        let (i, leaf) = Arena::slot(h).ok_or_else(bad)?;
        let s = arena.get(i).ok_or_else(bad)?;
        if leaf {
            let run = arena
                .ids
                .get(s.first as usize..(s.first + s.count) as usize)
                .ok_or_else(bad)?;
            let first = ids.len() as u32;
            // SAFETY: the build is over; nothing writes the cells now.
            ids.extend(run.iter().map(|c| unsafe { *c.get() }));
            // A root leaf has no parent to give its box.
            let b = b.unwrap_or_else(|| prims.iter().fold(Aabb::EMPTY, |a, p| a.union(p.bounds)));
            nodes[at] = Bvh2Node::leaf(b, first, s.count);
        } else {
            let left = nodes.len();
            nodes.push(Bvh2Node::leaf(Aabb::EMPTY, 0, 0));
            nodes.push(Bvh2Node::leaf(Aabb::EMPTY, 0, 0));
            let b = b.unwrap_or(s.bounds[0].union(s.bounds[1]));
            nodes[at] = Bvh2Node::inner(b, left as u32);
            // Right pushed first: the left subtree's leaves come first.
            stack.push((s.child[1], Some(s.bounds[1]), left + 1));
            stack.push((s.child[0], Some(s.bounds[0]), left));
        }
        if nodes.len() > 2 * n {
            return Err(bad());
        }
    }
    if ids.len() != n {
        return Err(Error::invalid(format!(
            "embree: rtcBuildBVH's leaves hold {} of {n} primitives",
            ids.len()
        )));
    }
    Ok(Bvh2 {
        nodes,
        prim_ids: ids,
    })
}
