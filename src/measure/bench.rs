//! `strahl bench`: build figures and Mrays/s on the four standard ray sets.
//!
//! Throughput follows the protocol: wall clock over the whole set, after one
//! untimed warm-up pass, as the median of several passes, thread count
//! stated. Build time is reported separately.

use crate::accel::BuildOptions;
use crate::accel::registry::{AccelKind, Engine, Mode, TriKind};
use crate::io::rays::{Answer, RaySet};
use crate::io::raysets::{StandardSets, View, primary_rays, sets_from_primary_hits};
use crate::math::Hit;
use crate::measure::{Stats, isa, time};

/// The standard sets of a mesh at `res` x `res`, made with `engine`'s hits.
pub fn make_sets(engine: &Engine, view: &View, res: usize) -> StandardSets {
    let primary = primary_rays(engine.mesh, view, res, res);
    let mut hits = vec![Hit::MISS; primary.len()];
    engine.first_hits(&primary.rays, &mut hits);
    sets_from_primary_hits(engine.mesh, view, primary, &hits, res * res)
}

/// One timed trace of one set.
#[derive(Clone, Debug, serde::Serialize)]
pub struct TraceLine {
    /// The mesh's name.
    pub mesh: String,
    /// The ray set's name (primary, shadow, diffuse, random).
    pub set: String,
    /// `strahl` or `embree`.
    pub engine: String,
    /// The structure (`bvh4`, ...; Embree's is `bvh`).
    pub accel: String,
    /// The triangle test (Embree: `robust` or `default`).
    pub triangle: String,
    /// The query mode (with a variant's label in brackets).
    pub mode: String,
    /// Worker threads.
    pub threads: usize,
    /// Rays in the set.
    pub rays: usize,
    /// Rays over the median pass time, in millions per second.
    pub mrays_per_s: f64,
    /// The pass times in seconds.
    pub seconds: Stats,
    /// The SIMD instruction sets of the build ([`isa`]).
    pub isa: String,
}

/// One build.
#[derive(Clone, Debug, serde::Serialize)]
pub struct BuildLine {
    /// The mesh's name.
    pub mesh: String,
    /// The structure (Embree: `embree`).
    pub accel: String,
    /// The triangle test (Embree: `robust` or `default`).
    pub triangle: String,
    /// The builder (Embree: its build quality).
    pub builder: String,
    /// Worker threads.
    pub threads: usize,
    /// Triangles in the mesh.
    pub triangles: usize,
    /// The whole build, in milliseconds.
    pub build_ms: f64,
    /// Of which the binary BVH.
    pub bvh2_ms: f64,
    /// Of which the conversion to the wide structure.
    pub convert_ms: f64,
    /// Nodes of the structure.
    pub nodes: usize,
    /// Bytes of the nodes (Embree: of everything).
    pub node_bytes: usize,
    /// Bytes of the leaves.
    pub leaf_bytes: usize,
    /// The structure's bytes per triangle (mesh buffers excluded).
    pub bytes_per_tri: f64,
    /// The SAH cost of the structure (NaN where it has none).
    pub sah_cost: f32,
}

/// The build figures of a strahl engine.
pub fn build_line(mesh: &str, e: &Engine, opts: &BuildOptions, threads: usize) -> BuildLine {
    BuildLine {
        mesh: mesh.to_string(),
        accel: e.accel.name().into(),
        triangle: e.tri().name().into(),
        builder: opts.algorithm.name(),
        threads,
        triangles: e.mesh.len(),
        build_ms: e.info.build_secs() * 1e3,
        bvh2_ms: e.info.bvh2_secs * 1e3,
        convert_ms: e.info.convert_secs * 1e3,
        nodes: e.info.nodes,
        node_bytes: e.info.node_bytes,
        leaf_bytes: e.info.leaf_bytes,
        bytes_per_tri: e.info.bytes_per_tri(e.mesh.len()),
        sah_cost: e.info.sah_cost,
    }
}

/// `(accel, triangle)` pairs in a stable order.
pub fn configs(accels: &[AccelKind], tris: &[TriKind]) -> Vec<(AccelKind, TriKind)> {
    accels
        .iter()
        .flat_map(|&a| tris.iter().map(move |&t| (a, t)))
        .collect()
}

/// strahl's query modes.
pub const STRAHL_MODES: &[&str] = &["single", "packet", "stream"];

/// One way of tracing a set, timed against the others in the same run.
pub struct Contender<'a> {
    /// `strahl` or `embree`.
    pub engine: String,
    /// The structure.
    pub accel: String,
    /// The triangle test.
    pub triangle: String,
    /// The query mode (and a variant's label).
    pub mode: String,
    /// Trace a set into an answer buffer of its kind.
    #[allow(clippy::type_complexity)]
    pub run: Box<dyn Fn(&str, &RaySet, &mut Answer) + Sync + 'a>,
}

impl<'a> Contender<'a> {
    /// strahl's engine in a mode (one of [`STRAHL_MODES`]).
    pub fn strahl(e: &'a Engine<'a>, mode: &str) -> crate::Result<Self> {
        let m = Mode::parse(mode).ok_or_else(|| {
            crate::Error::invalid(format!(
                "unknown mode '{mode}' (known: {})",
                STRAHL_MODES.join(", ")
            ))
        })?;
        Ok(Contender {
            engine: "strahl".into(),
            accel: e.accel.name().into(),
            triangle: e.tri().name().into(),
            mode: mode.into(),
            run: Box::new(move |_, set, ans| e.trace_into(set, ans, m)),
        })
    }

    /// `engine accel mode`.
    pub fn label(&self) -> String {
        format!("{} {} {}", self.engine, self.accel, self.mode)
    }

    /// The line of one timed set: the pass times `secs` of `rays` rays.
    pub fn line(
        &self,
        mesh: &str,
        set: &str,
        threads: usize,
        rays: usize,
        secs: &[f64],
    ) -> TraceLine {
        let s = Stats::of(secs);
        TraceLine {
            mesh: mesh.to_string(),
            set: set.to_string(),
            engine: self.engine.clone(),
            accel: self.accel.clone(),
            triangle: self.triangle.clone(),
            mode: self.mode.clone(),
            threads,
            rays,
            mrays_per_s: rays as f64 / s.median / 1e6,
            seconds: s,
            isa: isa(),
        }
    }
}

/// Time every contender on `set`: one warm-up pass each, then `passes`
/// rounds in which each contender runs once, interleaved, so that drift on a
/// shared machine hits all of them alike. Returns each one's last answer and
/// pass times.
pub fn run_interleaved_refs(
    cs: &[&Contender],
    set_name: &str,
    set: &RaySet,
    passes: usize,
) -> Vec<(Answer, Vec<f64>)> {
    let mut out: Vec<(Answer, Vec<f64>)> = cs
        .iter()
        .map(|_| (Answer::empty_for(set), Vec::new()))
        .collect();
    for (c, (ans, _)) in cs.iter().zip(&mut out) {
        (c.run)(set_name, set, ans);
    }
    for _ in 0..passes.max(1) {
        for (c, (ans, secs)) in cs.iter().zip(&mut out) {
            secs.push(time(|| (c.run)(set_name, set, ans)).1);
        }
    }
    out
}

/// Whether a standard set is coherent (for Embree's stream flag).
pub fn coherent(set_name: &str) -> bool {
    matches!(set_name, "primary" | "shadow")
}

#[cfg(embree)]
pub mod vs_embree {
    //! Embree's side of `strahl bench --vs embree`.
    use super::Contender;
    use crate::embree::{EmbreeMode, EmbreeScene};
    use crate::io::rays::Answer;

    /// One contender per Embree mode.
    pub fn contenders(scene: &EmbreeScene) -> Vec<Contender<'_>> {
        EmbreeMode::ALL
            .iter()
            .map(|&m| Contender {
                engine: "embree".into(),
                accel: "bvh".into(),
                triangle: if scene.options().robust {
                    "robust".into()
                } else {
                    "default".into()
                },
                mode: m.name().into(),
                run: Box::new(move |name, set, ans| match ans {
                    Answer::Hits(h) => scene.intersect(&set.rays, m, super::coherent(name), h),
                    Answer::Occl(o) => scene.occluded(&set.rays, m, super::coherent(name), o),
                }),
            })
            .collect()
    }
}
