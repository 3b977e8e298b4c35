//! `strahl bench`: build figures and Mrays/s on the four standard ray sets.
//!
//! Throughput follows the protocol: wall clock over the whole set, after one
//! untimed warm-up pass, as the median of several passes, thread count
//! stated. Build time is reported separately.

use crate::accel::BuildOptions;
use crate::engine::{AccelKind, Engine, TriKind};
use crate::geometry::TriangleMesh;
use crate::io::rays::{Answer, RaySet};
use crate::io::raysets::{StandardSets, View, primary_rays, sets_from_primary_hits};
use crate::math::Hit;
use crate::report::{Stats, time};
use std::path::Path;

/// A mesh by name: a path to an OBJ (`.obj`, `.obj.gz`, with its `.view`
/// file if present), or `builtin:NAME` for a procedural mesh.
pub struct MeshSpec {
    pub name: String,
    pub mesh: TriangleMesh,
    pub view: View,
    pub load_secs: f64,
}

/// The built-in mesh of `strahl bench` with no mesh given.
pub const DEFAULT_MESH: &str = "builtin:terrain";

pub fn load_mesh(spec: &str) -> crate::Result<MeshSpec> {
    if let Some(name) = spec.strip_prefix("builtin:") {
        let (mesh, secs) = time(|| crate::geometry::procedural::by_name(name));
        let mesh = mesh.ok_or_else(|| {
            crate::Error::invalid(format!(
                "unknown built-in mesh '{name}' (known: {})",
                crate::geometry::procedural::NAMES.join(", ")
            ))
        })?;
        return Ok(MeshSpec {
            name: name.to_string(),
            mesh,
            view: View::default(),
            load_secs: secs,
        });
    }
    let path = Path::new(spec);
    let (res, secs) = time(|| crate::io::obj::load_obj_with_view(path));
    let (mesh, view) = res?;
    let file = path.file_name().map(|f| f.to_string_lossy().into_owned()).unwrap_or_default();
    let name = file.trim_end_matches(".gz").trim_end_matches(".obj").to_string();
    Ok(MeshSpec {
        name,
        mesh,
        view,
        load_secs: secs,
    })
}

/// The standard sets of a mesh at `res` x `res`, made with `engine`'s hits.
pub fn make_sets(engine: &Engine, view: &View, res: usize) -> StandardSets {
    let primary = primary_rays(engine.mesh, view, res, res);
    let mut hits = vec![Hit::MISS; primary.len()];
    engine.first_hits(&primary.rays, &mut hits);
    sets_from_primary_hits(engine.mesh, view, primary, &hits, res * res)
}

/// Trace `set` `passes` times after one warm-up; the seconds of each pass.
pub fn time_passes(engine: &Engine, set: &RaySet, passes: usize) -> (Answer, Vec<f64>) {
    let mut ans = Answer::empty_for(set);
    engine.trace_into(set, &mut ans);
    let secs = (0..passes.max(1)).map(|_| time(|| engine.trace_into(set, &mut ans)).1).collect();
    (ans, secs)
}

/// One timed trace of one set.
#[derive(Clone, Debug, serde::Serialize)]
pub struct TraceLine {
    pub mesh: String,
    pub set: String,
    pub engine: String,
    pub accel: String,
    pub triangle: String,
    pub mode: String,
    pub threads: usize,
    pub rays: usize,
    pub mrays_per_s: f64,
    pub seconds: Stats,
    pub isa: String,
}

/// One build.
#[derive(Clone, Debug, serde::Serialize)]
pub struct BuildLine {
    pub mesh: String,
    pub accel: String,
    pub triangle: String,
    pub builder: String,
    pub threads: usize,
    pub triangles: usize,
    pub build_ms: f64,
    pub bvh2_ms: f64,
    pub convert_ms: f64,
    pub nodes: usize,
    pub node_bytes: usize,
    pub leaf_bytes: usize,
    pub bytes_per_tri: f64,
    pub sah_cost: f32,
}

pub fn build_line(mesh: &str, e: &Engine, opts: &BuildOptions, threads: usize) -> BuildLine {
    BuildLine {
        mesh: mesh.to_string(),
        accel: e.accel.name().into(),
        triangle: e.tri.name().into(),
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

pub fn trace_line(mesh: &str, set: &str, e: &Engine, mode: &str, threads: usize, rays: usize, secs: &[f64]) -> TraceLine {
    let s = Stats::of(secs);
    TraceLine {
        mesh: mesh.to_string(),
        set: set.to_string(),
        engine: "strahl".into(),
        accel: e.accel.name().into(),
        triangle: e.tri.name().into(),
        mode: mode.into(),
        threads,
        rays,
        mrays_per_s: rays as f64 / s.median / 1e6,
        seconds: s,
        isa: crate::report::isa(),
    }
}

/// `(accel, triangle)` pairs in a stable order.
pub fn configs(accels: &[AccelKind], tris: &[TriKind]) -> Vec<(AccelKind, TriKind)> {
    accels.iter().flat_map(|&a| tris.iter().map(move |&t| (a, t))).collect()
}
