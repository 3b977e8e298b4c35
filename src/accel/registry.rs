//! Choosing and building an accelerator, and tracing ray sets through it.
//!
//! The command-line choices (`--accel`, `--triangle`) are resolved once
//! here, into a concrete, monomorphised kernel: [`dispatch!`] matches the
//! built structure and binds it as a concrete [`Intersector`] type, so the
//! per-ray code has no `dyn` and no branch on either choice.

use crate::accel::grid::{Grid, Grid2, GridOptions};
use crate::accel::kdtree::{KdOptions, KdTree};
use crate::accel::{BuildOptions, Bvh2, Bvh4, Bvh8};
use crate::geometry::{Fast, TriangleMesh, Watertight};
use crate::io::rays::{Answer, RayKind, RaySet};
use crate::math::Hit;
use crate::trace::stream::{self, StreamPolicy};
use crate::trace::{Intersector, driver};
use std::time::Instant;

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
    /// Sorted wavefronts cut into packets of one octant; packets or single
    /// rays per batch by the measured coherence.
    Stream,
}

crate::named_enum!(AccelKind, "accelerator", [
    Bvh4 => "bvh4", Bvh8 => "bvh8", KdTree => "kdtree", Grid => "grid", Grid2 => "grid2",
    Bvh2 => "bvh2", Brute => "brute",
]);
crate::named_enum!(TriKind, "triangle test", [Fast => "fast", Watertight => "watertight"]);
crate::named_enum!(Mode, "mode", [Single => "single", Packet => "packet", Stream => "stream"]);

/// A structure built for one of the two triangle tests.
pub enum ByTri<F, W> {
    Fast(F),
    Watertight(W),
}

/// A built structure.
pub enum Built {
    Bvh4(ByTri<Bvh4<Fast>, Bvh4<Watertight>>),
    Bvh8(ByTri<Bvh8<Fast>, Bvh8<Watertight>>),
    KdTree(ByTri<KdTree<Fast>, KdTree<Watertight>>),
    Grid(ByTri<Grid<Fast>, Grid<Watertight>>),
    Grid2(ByTri<Grid2<Fast>, Grid2<Watertight>>),
    Bvh2(Bvh2),
    Brute,
}

/// What a build cost and made.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct BuildInfo {
    /// Seconds for the binary SAH build.
    pub bvh2_secs: f64,
    /// Seconds for the conversion to the final layout (0 for bvh2).
    pub convert_secs: f64,
    pub nodes: usize,
    pub node_bytes: usize,
    pub leaf_bytes: usize,
    /// SAH cost of the final tree (C_t = C_i = 1).
    pub sah_cost: f32,
}

impl BuildInfo {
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
    pub mesh: &'m TriangleMesh,
    pub accel: AccelKind,
    pub tri: TriKind,
    pub built: Built,
    pub info: BuildInfo,
    /// How the stream mode picks packets or single rays per batch.
    pub stream_policy: StreamPolicy,
}

/// Run `$body` with `$a` bound to the engine's concrete intersector (one
/// monomorphised copy of `$body` per structure and triangle test).
#[macro_export]
macro_rules! dispatch {
    ($engine:expr, |$a:ident| $body:expr) => {{
        use $crate::accel::registry::{Built, ByTri, TriKind};
        use $crate::geometry::{Fast, Watertight};
        let e = &$engine;
        match (&e.built, e.tri) {
            (Built::Bvh4(ByTri::Fast(b)), _) => {
                let $a = b;
                $body
            }
            (Built::Bvh4(ByTri::Watertight(b)), _) => {
                let $a = b;
                $body
            }
            (Built::Bvh8(ByTri::Fast(b)), _) => {
                let $a = b;
                $body
            }
            (Built::Bvh8(ByTri::Watertight(b)), _) => {
                let $a = b;
                $body
            }
            (Built::KdTree(ByTri::Fast(b)), _) => {
                let $a = b;
                $body
            }
            (Built::KdTree(ByTri::Watertight(b)), _) => {
                let $a = b;
                $body
            }
            (Built::Grid(ByTri::Fast(b)), _) => {
                let $a = b;
                $body
            }
            (Built::Grid(ByTri::Watertight(b)), _) => {
                let $a = b;
                $body
            }
            (Built::Grid2(ByTri::Fast(b)), _) => {
                let $a = b;
                $body
            }
            (Built::Grid2(ByTri::Watertight(b)), _) => {
                let $a = b;
                $body
            }
            (Built::Bvh2(b), TriKind::Fast) => {
                let $a = &b.tracer::<Fast>(e.mesh);
                $body
            }
            (Built::Bvh2(b), TriKind::Watertight) => {
                let $a = &b.tracer::<Watertight>(e.mesh);
                $body
            }
            (Built::Brute, TriKind::Fast) => {
                let $a = &$crate::trace::brute::Brute::<Fast>::new(e.mesh);
                $body
            }
            (Built::Brute, TriKind::Watertight) => {
                let $a = &$crate::trace::brute::Brute::<Watertight>::new(e.mesh);
                $body
            }
        }
    }};
}

/// Build the BVH-family structure `$ty` for the engine's triangle test.
macro_rules! by_tri {
    ($tri:expr, |$t:ident| $make:expr) => {
        match $tri {
            TriKind::Fast => {
                type $t = Fast;
                ByTri::Fast($make)
            }
            TriKind::Watertight => {
                type $t = Watertight;
                ByTri::Watertight($make)
            }
        }
    };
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
        let t = Instant::now();
        let built = match accel {
            AccelKind::Brute => Built::Brute,
            AccelKind::KdTree => Built::KdTree(by_tri!(tri, |T| KdTree::<T>::build(
                mesh,
                &KdOptions::default()
            )?)),
            AccelKind::Grid => Built::Grid(by_tri!(tri, |T| Grid::<T>::build(
                mesh,
                &GridOptions::default()
            )?)),
            AccelKind::Grid2 => Built::Grid2(by_tri!(tri, |T| Grid2::<T>::build(
                mesh,
                &GridOptions::default()
            )?)),
            AccelKind::Bvh2 | AccelKind::Bvh4 | AccelKind::Bvh8 => {
                let mut opts = *opts;
                if accel != AccelKind::Bvh2 {
                    // Leaves are 4-triangle blocks: cost them as such.
                    opts.block_size = 4;
                }
                let b2 = crate::accel::build::build_mesh(mesh, &opts)?;
                info.bvh2_secs = t.elapsed().as_secs_f64();
                let t = Instant::now();
                let built = match accel {
                    AccelKind::Bvh4 => {
                        Built::Bvh4(by_tri!(tri, |T| Bvh4::<T>::from_bvh2(&b2, mesh)))
                    }
                    AccelKind::Bvh8 => {
                        Built::Bvh8(by_tri!(tri, |T| Bvh8::<T>::from_bvh2(&b2, mesh)))
                    }
                    _ => Built::Bvh2(b2),
                };
                info.convert_secs = t.elapsed().as_secs_f64();
                built
            }
        };
        if !matches!(accel, AccelKind::Bvh2 | AccelKind::Bvh4 | AccelKind::Bvh8) {
            info.bvh2_secs = t.elapsed().as_secs_f64();
        }
        let (nodes, node_bytes, leaf_bytes, sah) = match &built {
            Built::Bvh4(ByTri::Fast(b)) => (
                b.nodes.len(),
                b.node_bytes(),
                b.leaf_bytes(),
                b.sah_cost(1.0, 1.0),
            ),
            Built::Bvh4(ByTri::Watertight(b)) => (
                b.nodes.len(),
                b.node_bytes(),
                b.leaf_bytes(),
                b.sah_cost(1.0, 1.0),
            ),
            Built::Bvh8(ByTri::Fast(b)) => (
                b.nodes.len(),
                b.node_bytes(),
                b.leaf_bytes(),
                b.sah_cost(1.0, 1.0),
            ),
            Built::Bvh8(ByTri::Watertight(b)) => (
                b.nodes.len(),
                b.node_bytes(),
                b.leaf_bytes(),
                b.sah_cost(1.0, 1.0),
            ),
            Built::KdTree(ByTri::Fast(b)) => (b.node_count(), b.bytes(), 0, b.sah_cost()),
            Built::KdTree(ByTri::Watertight(b)) => (b.node_count(), b.bytes(), 0, b.sah_cost()),
            Built::Grid(ByTri::Fast(b)) => (b.cell_count(), b.bytes(), 0, f32::NAN),
            Built::Grid(ByTri::Watertight(b)) => (b.cell_count(), b.bytes(), 0, f32::NAN),
            Built::Grid2(ByTri::Fast(b)) => (b.cell_count(), b.bytes(), 0, f32::NAN),
            Built::Grid2(ByTri::Watertight(b)) => (b.cell_count(), b.bytes(), 0, f32::NAN),
            Built::Bvh2(b) => (
                b.nodes.len(),
                b.nodes.len() * std::mem::size_of::<crate::accel::bvh2::Bvh2Node>(),
                b.prim_ids.len() * 4,
                b.sah_cost(1.0, 1.0),
            ),
            Built::Brute => (0, 0, 0, f32::NAN),
        };
        info.nodes = nodes;
        info.node_bytes = node_bytes;
        info.leaf_bytes = leaf_bytes;
        info.sah_cost = sah;
        Ok(Engine {
            mesh,
            accel,
            tri,
            built,
            info,
            stream_policy: StreamPolicy::Auto,
        })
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

    /// Closest hits, one ray at a time.
    pub fn first_hits(&self, rays: &[crate::math::Ray], out: &mut [Hit]) {
        self.first_hits_mode(rays, out, Mode::Single)
    }

    pub fn first_hits_mode(&self, rays: &[crate::math::Ray], out: &mut [Hit], mode: Mode) {
        dispatch!(self, |a| match mode {
            Mode::Single => driver::first_hits(a, rays, out),
            Mode::Packet => stream::trace_packets::<_, false, _>(a, rays, out, |h| *h),
            Mode::Stream => stream::trace::<_, false, _>(a, rays, out, self.stream_policy, |h| *h),
        })
    }

    pub fn any_hits_mode(&self, rays: &[crate::math::Ray], out: &mut [bool], mode: Mode) {
        dispatch!(self, |a| match mode {
            Mode::Single => driver::any_hits(a, rays, out),
            Mode::Packet => stream::trace_packets::<_, true, _>(a, rays, out, |h| h.is_hit()),
            Mode::Stream =>
                stream::trace::<_, true, _>(a, rays, out, self.stream_policy, |h| h.is_hit()),
        })
    }

    /// Set the packet kernel's switch to single rays (wide BVHs only).
    pub fn set_single_below(&mut self, n: u32) {
        match &mut self.built {
            Built::Bvh4(ByTri::Fast(b)) => b.single_below = n,
            Built::Bvh4(ByTri::Watertight(b)) => b.single_below = n,
            Built::Bvh8(ByTri::Fast(b)) => b.single_below = n,
            Built::Bvh8(ByTri::Watertight(b)) => b.single_below = n,
            _ => {}
        }
    }

    /// Turn the packet kernel's whole-packet interval early-out on or off (wide BVHs only).
    pub fn set_packet_interval(&mut self, on: bool) {
        match &mut self.built {
            Built::Bvh4(ByTri::Fast(b)) => b.packet_interval = on,
            Built::Bvh4(ByTri::Watertight(b)) => b.packet_interval = on,
            Built::Bvh8(ByTri::Fast(b)) => b.packet_interval = on,
            Built::Bvh8(ByTri::Watertight(b)) => b.packet_interval = on,
            _ => {}
        }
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
