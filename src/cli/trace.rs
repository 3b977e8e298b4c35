//! `strahl trace`: trace a ray file and write the answer file.

use super::{AccelArgs, named};
use crate::accel::registry::{Engine, Mode};
use crate::io::rays::{self, RayKind, RaySet};
use crate::measure::mesh::load_mesh;
use crate::measure::time;
use crate::trace::driver::with_threads;
use crate::{Error, Result};
use clap::Args;
use std::path::PathBuf;

/// `strahl trace`.
#[derive(Args, Debug)]
pub struct TraceArgs {
    /// Mesh: an OBJ file, builtin:NAME or builtin:FAMILY:SIZE.
    pub mesh: String,
    /// Ray file (.rays).
    pub rays: PathBuf,
    /// Answer file to write (.hits for closest-hit rays, .occl for occlusion rays).
    #[arg(short, long)]
    pub out: PathBuf,
    /// The structure and its build.
    #[command(flatten)]
    pub accel: AccelArgs,
    /// Query mode: single rays, packets of 8 consecutive rays, or streams.
    #[arg(long, value_parser = named::<Mode>(), default_value = "single")]
    pub mode: Mode,
    /// Tracer: strahl, or embree (the reference; needs the embree feature).
    #[arg(long, default_value = "strahl")]
    pub engine: String,
    /// Embree's query mode: single, packet8, packet16 or stream (coherent flag for files named *primary* or *shadow*).
    #[arg(long, default_value = "single")]
    pub embree_mode: String,
    /// Embree: the robust scene flag.
    #[arg(long)]
    pub embree_robust: bool,
    /// Embree: build quality high instead of medium.
    #[arg(long)]
    pub embree_high: bool,
}

/// Run `strahl trace`.
pub fn run(a: TraceArgs) -> Result<i32> {
    let opts = a.accel.build_options()?;
    let spec = load_mesh(&a.mesh)?;
    let set = rays::read_rays(&a.rays)?;
    let want = match set.kind {
        RayKind::Closest => "hits",
        RayKind::Occlusion => "occl",
    };
    if let Some(ext) = a.out.extension().and_then(|e| e.to_str())
        && (ext == "hits" || ext == "occl")
        && ext != want
    {
        return Err(Error::invalid(format!(
            "{} holds {} rays, so the answer is a .{want} file, not .{ext}",
            a.rays.display(),
            set.kind.name()
        )));
    }
    let threads = a.accel.threads();
    if a.engine == "embree" {
        return trace_embree(&a, &spec.mesh, &set, threads);
    }
    if a.engine != "strahl" {
        return Err(Error::invalid(format!(
            "--engine {}: strahl or embree",
            a.engine
        )));
    }
    with_threads(threads, || -> Result<i32> {
        let engine = Engine::build(&spec.mesh, a.accel.accel, a.accel.triangle, &opts)?;
        let (ans, secs) = time(|| engine.trace(&set, a.mode));
        let how = format!(
            "{} {} {}",
            engine.accel.name(),
            engine.tri().name(),
            a.mode.name()
        );
        answer(&a, &set, &ans, &how, threads, secs)
    })?
}

/// Write the answer file and say on stderr how it was traced and how fast.
fn answer(
    a: &TraceArgs,
    set: &RaySet,
    ans: &rays::Answer,
    how: &str,
    threads: usize,
    secs: f64,
) -> Result<i32> {
    rays::write_answer(&a.out, ans)?;
    eprintln!(
        "{}: {} {} rays, {how}, {threads} threads: {:.3} s, {:.2} Mrays/s",
        a.out.display(),
        set.len(),
        set.kind.name(),
        secs,
        set.len() as f64 / secs / 1e6
    );
    Ok(0)
}

#[cfg(not(embree))]
fn trace_embree(
    _: &TraceArgs,
    _: &crate::geometry::TriangleMesh,
    _: &RaySet,
    _: usize,
) -> Result<i32> {
    Err(super::needs_embree("--engine embree"))
}

#[cfg(embree)]
fn trace_embree(
    a: &TraceArgs,
    mesh: &crate::geometry::TriangleMesh,
    set: &RaySet,
    threads: usize,
) -> Result<i32> {
    use crate::embree::{EmbreeMode, EmbreeScene};
    let mode: EmbreeMode = a.embree_mode.parse().map_err(|_| {
        Error::invalid(format!(
            "--embree-mode {}: single, packet8, packet16 or stream",
            a.embree_mode
        ))
    })?;
    let opts = super::embree_options(a.embree_high, a.embree_robust, threads);
    with_threads(threads, || -> Result<i32> {
        let scene = EmbreeScene::new(mesh, opts)?;
        let coherent = a.rays.to_string_lossy().contains("primary")
            || a.rays.to_string_lossy().contains("shadow");
        let (ans, secs) = time(|| match set.kind {
            RayKind::Closest => {
                let mut h = vec![crate::math::Hit::MISS; set.len()];
                scene.intersect(&set.rays, mode, coherent, &mut h);
                rays::Answer::Hits(h)
            }
            RayKind::Occlusion => {
                let mut o = vec![false; set.len()];
                scene.occluded(&set.rays, mode, coherent, &mut o);
                rays::Answer::Occl(o)
            }
        });
        answer(
            a,
            set,
            &ans,
            &format!("embree {}", mode.name()),
            threads,
            secs,
        )
    })?
}
