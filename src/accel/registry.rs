//! The registry of accelerators: choosing and building one, and tracing ray
//! sets through it. The one thin place where every structure is
//! instantiated with every triangle test (as Embree's
//! `bvh_intersector1_bvh4.cpp` instantiates its kernels).
//!
//! The choices (`--accel`, `--triangle`) are resolved once here into a
//! concrete, monomorphised kernel: a [`Built<T>`] is one structure for
//! triangle test `T`, [`AnyBuilt`] one of the two tests, and
//! [`dispatch!`](crate::dispatch) binds the built structure as a concrete
//! [`Intersector`] type, so the per-ray code has no `dyn` and no branch on
//! either choice. Every structure reports its figures and takes its knobs
//! through the [`Structure`] trait. A new accelerator is one variant of
//! [`AccelKind`] and of [`Built`], one arm in [`Built::build`] and one in
//! [`dispatch_built!`](crate::dispatch_built).

use crate::accel::bvh::Bvh;
use crate::accel::bvh2::{Bvh2Node, Bvh2Tracer};
use crate::accel::grid::{Grid, Grid2, GridOptions};
use crate::accel::kdtree::{KdOptions, KdTree};
use crate::accel::{BuildOptions, Bvh2, Bvh4, Bvh8};
use crate::geometry::{Fast, TriangleMesh, TriangleTest, Watertight};
use crate::io::rays::{Answer, RayKind, RaySet};
use crate::math::Hit;
use crate::math::simd::{W, Width};
use crate::trace::brute::Brute;
use crate::trace::stream::{self, StreamPolicy};
use crate::trace::{Intersector, driver};
use std::time::Instant;
use wide::{f32x8, f32x16};

/// The acceleration structure.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum AccelKind {
    /// The compact 4-wide BVH (collapsed from the SAH binary BVH).
    Bvh4,
    /// The 8-wide BVH (collapsed the same way; 8 child boxes per node test).
    Bvh8,
    /// The SAH kd-tree (Wald and Havran 2006).
    KdTree,
    /// The uniform grid (3D-DDA, mailboxes).
    Grid,
    /// The two-level grid.
    Grid2,
    /// The SAH binary BVH (the baseline).
    Bvh2,
    /// No structure: every ray against every triangle (the oracle).
    Brute,
}

/// The triangle test.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TriKind {
    /// Möller–Trumbore.
    Fast,
    /// Woop, Benthin, Wald 2013.
    Watertight,
}

/// How a ray set is traced.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Mode {
    /// One ray at a time.
    Single,
    /// Packets of 8 consecutive rays.
    Packet,
    /// Packets of 16 consecutive rays (the wide BVHs' 16-wide kernel; other
    /// structures trace them lane by lane).
    Packet16,
    /// Sorted wavefronts cut into packets of one octant; packets or single
    /// rays per batch by the measured coherence.
    Stream,
}

crate::named_enum!(AccelKind, "accelerator", [
    Bvh4 => "bvh4", Bvh8 => "bvh8", KdTree => "kdtree", Grid => "grid", Grid2 => "grid2",
    Bvh2 => "bvh2", Brute => "brute",
]);
crate::named_enum!(TriKind, "triangle test", [Fast => "fast", Watertight => "watertight"]);
crate::named_enum!(Mode, "mode", [
    Single => "single", Packet => "packet", Packet16 => "packet16", Stream => "stream",
]);

/// What a structure reports and which knobs it takes: one impl per
/// structure instead of one match arm per structure and test.
pub trait Structure {
    /// `(nodes, node bytes, leaf bytes, SAH cost)`: nodes or cells, the
    /// bytes of the structure (the mesh's own buffers excluded), and the SAH
    /// cost with `C_t = C_i = 1` (NaN where there is none).
    fn figures(&self) -> (usize, usize, usize, f32);
    /// The packet kernel's switch to single rays below `n` active lanes
    /// (wide BVHs only; the others ignore it).
    fn set_single_below(&mut self, _n: u32) {}
    /// The packet kernel's whole-packet interval early-out (wide BVHs only).
    fn set_packet_interval(&mut self, _on: bool) {}
    /// The single-ray kernel's variant (wide BVHs only): whether it was set.
    fn set_kernel1(&mut self, _k: crate::accel::bvh::Kernel1) -> bool {
        false
    }
    /// The packet kernel's variant (wide BVHs only): whether it was set.
    fn set_kernelp(&mut self, _k: crate::accel::bvh::KernelP) -> bool {
        false
    }
}

impl<T: TriangleTest, const N: usize> Structure for Bvh<T, N>
where
    W<N>: Width,
{
    fn figures(&self) -> (usize, usize, usize, f32) {
        let sah = self.sah_cost(1.0, 1.0);
        (self.nodes.len(), self.node_bytes(), self.leaf_bytes(), sah)
    }
    fn set_single_below(&mut self, n: u32) {
        self.single_below = n;
    }
    fn set_packet_interval(&mut self, on: bool) {
        self.packet_interval = on;
    }
    fn set_kernel1(&mut self, k: crate::accel::bvh::Kernel1) -> bool {
        self.kernel1 = k;
        true
    }
    fn set_kernelp(&mut self, k: crate::accel::bvh::KernelP) -> bool {
        self.kernelp = k;
        true
    }
}

impl<T: TriangleTest> Structure for KdTree<T> {
    fn figures(&self) -> (usize, usize, usize, f32) {
        (self.node_count(), self.bytes(), 0, self.sah_cost())
    }
}

impl<T: TriangleTest> Structure for Grid<T> {
    fn figures(&self) -> (usize, usize, usize, f32) {
        (self.cell_count(), self.bytes(), 0, f32::NAN)
    }
}

impl<T: TriangleTest> Structure for Grid2<T> {
    fn figures(&self) -> (usize, usize, usize, f32) {
        (self.cell_count(), self.bytes(), 0, f32::NAN)
    }
}

impl<T: TriangleTest> Structure for Bvh2Tracer<'_, T> {
    fn figures(&self) -> (usize, usize, usize, f32) {
        let b = self.bvh;
        let node_bytes = b.nodes.len() * std::mem::size_of::<Bvh2Node>();
        (
            b.nodes.len(),
            node_bytes,
            b.prim_ids.len() * 4,
            b.sah_cost(1.0, 1.0),
        )
    }
}

impl<T: TriangleTest> Structure for Brute<'_, T> {
    fn figures(&self) -> (usize, usize, usize, f32) {
        (0, 0, 0, f32::NAN)
    }
}

/// A structure built for triangle test `T`. The binary BVH and brute force
/// are bound to the mesh and the test when traced.
pub enum Built<T: TriangleTest> {
    /// The 4-wide BVH.
    Bvh4(Bvh4<T>),
    /// The 8-wide BVH.
    Bvh8(Bvh8<T>),
    /// The SAH kd-tree.
    KdTree(KdTree<T>),
    /// The uniform grid.
    Grid(Grid<T>),
    /// The two-level grid.
    Grid2(Grid2<T>),
    /// The binary BVH (test-independent; bound per trace).
    Bvh2(Bvh2),
    /// No structure.
    Brute,
}

/// A built structure for one of the two triangle tests.
pub enum AnyBuilt {
    /// Built for Möller–Trumbore.
    Fast(Built<Fast>),
    /// Built for the watertight test.
    Watertight(Built<Watertight>),
}

impl<T: TriangleTest> Built<T> {
    /// Build `accel` over `mesh`; the binary SAH build's and the
    /// conversion's seconds go into `info` (BVHs), or the whole build's into
    /// `info.bvh2_secs` (the others). The BVHs use `opts`; the kd-tree and
    /// the grids their own default options.
    pub fn build(
        mesh: &TriangleMesh,
        accel: AccelKind,
        opts: &BuildOptions,
        info: &mut BuildInfo,
    ) -> crate::Result<Self> {
        let t = Instant::now();
        let built = match accel {
            AccelKind::Brute => Built::Brute,
            AccelKind::KdTree => Built::KdTree(KdTree::build(mesh, &KdOptions::default())?),
            AccelKind::Grid => Built::Grid(Grid::build(mesh, &GridOptions::default())?),
            AccelKind::Grid2 => Built::Grid2(Grid2::build(mesh, &GridOptions::default())?),
            AccelKind::Bvh2 | AccelKind::Bvh4 | AccelKind::Bvh8 => {
                let mut opts = *opts;
                if accel != AccelKind::Bvh2 {
                    // Leaves are 4-triangle blocks: cost them as such.
                    opts.block_size = 4;
                }
                let b2 = crate::accel::build::build_mesh(mesh, &opts)?;
                info.bvh2_secs = t.elapsed().as_secs_f64();
                let t = Instant::now();
                let par = opts.steps >= crate::accel::build::Steps::Full;
                let mut built = match accel {
                    AccelKind::Bvh4 if par => Built::Bvh4(Bvh4::from_bvh2(&b2, mesh)),
                    AccelKind::Bvh4 => Built::Bvh4(Bvh4::from_bvh2_sequential(&b2, mesh)),
                    AccelKind::Bvh8 if par => Built::Bvh8(Bvh8::from_bvh2(&b2, mesh)),
                    AccelKind::Bvh8 => Built::Bvh8(Bvh8::from_bvh2_sequential(&b2, mesh)),
                    _ => Built::Bvh2(b2),
                };
                if opts.area_slots {
                    match &mut built {
                        Built::Bvh4(b) => b.order_slots_by_area(),
                        Built::Bvh8(b) => b.order_slots_by_area(),
                        _ => {}
                    }
                }
                info.convert_secs = t.elapsed().as_secs_f64();
                return Ok(built);
            }
        };
        info.bvh2_secs = t.elapsed().as_secs_f64();
        Ok(built)
    }

    /// The structure's knobs, where it has any to set.
    fn knobs(&mut self) -> Option<&mut dyn Structure> {
        match self {
            Built::Bvh4(b) => Some(b),
            Built::Bvh8(b) => Some(b),
            Built::KdTree(b) => Some(b),
            Built::Grid(b) => Some(b),
            Built::Grid2(b) => Some(b),
            Built::Bvh2(_) | Built::Brute => None,
        }
    }
}

/// What a build cost and made.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct BuildInfo {
    /// Seconds for the binary SAH build.
    pub bvh2_secs: f64,
    /// Seconds for the conversion to the final layout (0 for bvh2).
    pub convert_secs: f64,
    /// Nodes (cells for the grids).
    pub nodes: usize,
    /// Bytes of the nodes (of the whole structure for the kd-tree and grids).
    pub node_bytes: usize,
    /// Bytes of the leaves' triangle data or primitive order.
    pub leaf_bytes: usize,
    /// SAH cost of the final tree (C_t = C_i = 1).
    pub sah_cost: f32,
}

impl BuildInfo {
    /// Seconds of the whole build.
    pub fn build_secs(&self) -> f64 {
        self.bvh2_secs + self.convert_secs
    }
    /// Bytes of the structure per triangle (the mesh's own buffers excluded).
    pub fn bytes_per_tri(&self, tris: usize) -> f64 {
        (self.node_bytes + self.leaf_bytes) as f64 / tris.max(1) as f64
    }
}

/// A mesh with a built accelerator and a triangle test.
pub struct Engine<'m> {
    /// The mesh the structure was built over.
    pub mesh: &'m TriangleMesh,
    /// Which structure.
    pub accel: AccelKind,
    /// The structure, for its triangle test.
    pub built: AnyBuilt,
    /// What the build cost and made.
    pub info: BuildInfo,
    /// How the stream mode picks packets or single rays per batch.
    pub stream_policy: StreamPolicy,
    /// Whether a benchmark's packet mode reads its rays in SoA form, made
    /// before the timed region (`true`), or transposes them from the ray
    /// array in it (`false`, to measure the transpose).
    pub packet_soa: bool,
}

/// Run `$body` with `$a` bound to the engine's concrete intersector (one
/// monomorphised copy of `$body` per structure and triangle test).
#[macro_export]
macro_rules! dispatch {
    ($engine:expr, |$a:ident| $body:expr) => {{
        let e = &$engine;
        match &e.built {
            $crate::accel::registry::AnyBuilt::Fast(b) => {
                $crate::dispatch_built!(b, e.mesh, $crate::geometry::Fast, |$a| $body)
            }
            $crate::accel::registry::AnyBuilt::Watertight(b) => {
                $crate::dispatch_built!(b, e.mesh, $crate::geometry::Watertight, |$a| $body)
            }
        }
    }};
}

/// Run `$body` with `$a` bound to the concrete intersector of a
/// [`Built<T>`] over `$mesh` for test `$t` (the binary BVH and brute force
/// are bound to the mesh here).
#[macro_export]
macro_rules! dispatch_built {
    ($built:expr, $mesh:expr, $t:ty, |$a:ident| $body:expr) => {
        $crate::dispatch_built!(@arms $built, $mesh, $t, $a, $body, [Bvh4, Bvh8, KdTree, Grid, Grid2])
    };
    (@arms $built:expr, $mesh:expr, $t:ty, $a:ident, $body:expr, [$($v:ident),+]) => {{
        use $crate::accel::registry::Built;
        match $built {
            $(Built::$v(x) => {
                let $a = x;
                $body
            })+
            Built::Bvh2(x) => {
                let $a = &x.tracer::<$t>($mesh);
                $body
            }
            Built::Brute => {
                let $a = &$crate::trace::brute::Brute::<$t>::new($mesh);
                $body
            }
        }
    }};
}

impl<'m> Engine<'m> {
    /// Build `accel` over `mesh` for triangle test `tri`. The BVHs use
    /// `opts`; the kd-tree and the grids their own default options.
    pub fn build(
        mesh: &'m TriangleMesh,
        accel: AccelKind,
        tri: TriKind,
        opts: &BuildOptions,
    ) -> crate::Result<Self> {
        let mut info = BuildInfo::default();
        let built = match tri {
            TriKind::Fast => AnyBuilt::Fast(Built::build(mesh, accel, opts, &mut info)?),
            TriKind::Watertight => {
                AnyBuilt::Watertight(Built::build(mesh, accel, opts, &mut info)?)
            }
        };
        let mut e = Engine {
            mesh,
            accel,
            built,
            info,
            stream_policy: StreamPolicy::Auto,
            packet_soa: true,
        };
        let (nodes, node_bytes, leaf_bytes, sah) = crate::dispatch!(e, |a| a.figures());
        e.info.nodes = nodes;
        e.info.node_bytes = node_bytes;
        e.info.leaf_bytes = leaf_bytes;
        e.info.sah_cost = sah;
        Ok(e)
    }

    /// The triangle test the structure was built for.
    pub fn tri(&self) -> TriKind {
        match self.built {
            AnyBuilt::Fast(_) => TriKind::Fast,
            AnyBuilt::Watertight(_) => TriKind::Watertight,
        }
    }

    /// Trace a ray set: closest hits or occlusion, as its kind says.
    pub fn trace(&self, set: &RaySet, mode: Mode) -> Answer {
        let mut ans = Answer::empty_for(set);
        self.trace_into(set, &mut ans, mode);
        ans
    }

    /// Trace into an answer buffer of the right kind and size.
    pub fn trace_into(&self, set: &RaySet, ans: &mut Answer, mode: Mode) {
        match ans {
            Answer::Hits(h) => self.first_hits_mode(&set.rays, h, mode),
            Answer::Occl(o) => self.any_hits_mode(&set.rays, o, mode),
        }
    }

    /// [`Engine::trace_into`] in a packet mode (`V`: 8 or 16 lanes), from
    /// the set's rays in SoA form (`soa`, made from `set` by
    /// [`SoaRays::new`]).
    ///
    /// [`SoaRays::new`]: crate::math::packet::SoaRays::new
    pub fn trace_packets_soa<V: crate::trace::PacketWidth>(
        &self,
        soa: &crate::math::packet::SoaRays<V>,
        ans: &mut Answer,
    ) {
        match ans {
            Answer::Hits(h) => {
                dispatch!(self, |a| stream::trace_packets_soa::<_, V, false, _>(
                    a,
                    soa,
                    h,
                    |h| *h
                ))
            }
            Answer::Occl(o) => dispatch!(self, |a| stream::trace_packets_soa::<_, V, true, _>(
                a,
                soa,
                o,
                |h| h.is_hit()
            )),
        }
    }

    /// Whether the structure has a 16-wide packet kernel (the wide BVHs);
    /// the `packet16` mode of any other traces lane by lane.
    pub fn has_packet16(&self) -> bool {
        dispatch!(self, |a| a.has_packet16())
    }

    /// Closest hits, one ray at a time.
    pub fn first_hits(&self, rays: &[crate::math::Ray], out: &mut [Hit]) {
        self.first_hits_mode(rays, out, Mode::Single)
    }

    /// Closest hits in `mode`.
    pub fn first_hits_mode(&self, rays: &[crate::math::Ray], out: &mut [Hit], mode: Mode) {
        dispatch!(self, |a| match mode {
            Mode::Single => driver::first_hits(a, rays, out),
            Mode::Packet => stream::trace_packets::<_, f32x8, false, _>(a, rays, out, |h| *h),
            Mode::Packet16 => stream::trace_packets::<_, f32x16, false, _>(a, rays, out, |h| *h),
            Mode::Stream => stream::trace::<_, false, _>(a, rays, out, self.stream_policy, |h| *h),
        })
    }

    /// Occlusion in `mode`.
    pub fn any_hits_mode(&self, rays: &[crate::math::Ray], out: &mut [bool], mode: Mode) {
        dispatch!(self, |a| match mode {
            Mode::Single => driver::any_hits(a, rays, out),
            Mode::Packet =>
                stream::trace_packets::<_, f32x8, true, _>(a, rays, out, |h| h.is_hit()),
            Mode::Packet16 =>
                stream::trace_packets::<_, f32x16, true, _>(a, rays, out, |h| h.is_hit()),
            Mode::Stream =>
                stream::trace::<_, true, _>(a, rays, out, self.stream_policy, |h| h.is_hit()),
        })
    }

    /// Set the packet kernel's switch to single rays (wide BVHs only).
    pub fn set_single_below(&mut self, n: u32) {
        match &mut self.built {
            AnyBuilt::Fast(b) => b.knobs().map(|k| k.set_single_below(n)),
            AnyBuilt::Watertight(b) => b.knobs().map(|k| k.set_single_below(n)),
        };
    }

    /// Turn the packet kernel's whole-packet interval early-out on or off
    /// (wide BVHs only).
    pub fn set_packet_interval(&mut self, on: bool) {
        match &mut self.built {
            AnyBuilt::Fast(b) => b.knobs().map(|k| k.set_packet_interval(on)),
            AnyBuilt::Watertight(b) => b.knobs().map(|k| k.set_packet_interval(on)),
        };
    }

    /// Set the wide BVH's single-ray kernel variant (also the packet
    /// kernel's single-ray fallback); `false` for another structure.
    pub fn set_kernel1(&mut self, k: crate::accel::bvh::Kernel1) -> bool {
        match &mut self.built {
            AnyBuilt::Fast(b) => b.knobs().map(|s| s.set_kernel1(k)),
            AnyBuilt::Watertight(b) => b.knobs().map(|s| s.set_kernel1(k)),
        }
        .unwrap_or(false)
    }

    /// Set the wide BVH's packet kernel variant; `false` for another
    /// structure.
    pub fn set_kernelp(&mut self, k: crate::accel::bvh::KernelP) -> bool {
        match &mut self.built {
            AnyBuilt::Fast(b) => b.knobs().map(|s| s.set_kernelp(k)),
            AnyBuilt::Watertight(b) => b.knobs().map(|s| s.set_kernelp(k)),
        }
        .unwrap_or(false)
    }

    /// The engine as a plain closest-hit function (to make ray sets).
    pub fn first_hit(&self, ray: &crate::math::Ray) -> Hit {
        dispatch!(self, |a| a.first_hit(ray))
    }
}

impl Answer {
    /// An answer buffer for a ray set.
    pub fn empty_for(set: &RaySet) -> Answer {
        match set.kind {
            RayKind::Closest => Answer::Hits(vec![Hit::MISS; set.len()]),
            RayKind::Occlusion => Answer::Occl(vec![false; set.len()]),
        }
    }
}
