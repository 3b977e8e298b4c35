//! What the criterion benches share (included by each with
//! `#[path = "support/mod.rs"] mod support;`): the meshes they run on, the
//! single-ray kernel as a ray-set runner, and the criterion settings.

#![allow(dead_code)] // each bench uses its own part

use criterion::Criterion;
use std::path::PathBuf;
use std::time::Duration;
use strahl::io::rays::{Answer, RaySet};
use strahl::measure::mesh::{DEFAULT_MESH, MeshSpec, load_mesh};
use strahl::trace::Intersector;

/// A kernel over a ray set, answering into a buffer of the set's kind.
pub type RunSet<'a> = Box<dyn Fn(&RaySet, &mut Answer) + 'a>;

/// The single-ray kernel of `accel`: one ray after the other, on the
/// calling thread.
pub fn single<'a, A: Intersector + 'a>(accel: A) -> RunSet<'a> {
    Box::new(move |set, ans| match ans {
        Answer::Hits(out) => {
            for (h, ray) in out.iter_mut().zip(&set.rays) {
                *h = accel.first_hit(ray);
            }
        }
        Answer::Occl(out) => {
            for (o, ray) in out.iter_mut().zip(&set.rays) {
                *o = accel.any_hit(ray);
            }
        }
    })
}

/// The bunny, relative to the package root, where the shared meshes are.
pub fn bunny_path() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/meshes/stanford-bunny.obj")
}

/// The bunny when it can be loaded; `None` with a printed reason (naming
/// `bench`) otherwise, never a panic.
pub fn bunny(bench: &str) -> Option<MeshSpec> {
    let path = bunny_path();
    if !path.exists() {
        eprintln!(
            "{bench} bench: skipping the bunny: {} not found",
            path.display()
        );
        return None;
    }
    load_mesh(&path.to_string_lossy())
        .map_err(|e| eprintln!("{bench} bench: skipping the bunny: {}: {e}", path.display()))
        .ok()
}

/// The meshes of the tracing benches: the bunny where it can be loaded, and
/// the built-in default mesh.
pub fn meshes(bench: &str) -> Vec<MeshSpec> {
    let mut specs: Vec<MeshSpec> = bunny(bench).into_iter().collect();
    match load_mesh(DEFAULT_MESH) {
        Ok(spec) => specs.push(spec),
        Err(e) => eprintln!("{bench} bench: skipping {DEFAULT_MESH}: {e}"),
    }
    specs
}

/// The criterion settings of every bench: 10 samples of about 2 s.
pub fn config() -> Criterion {
    Criterion::default()
        .sample_size(10)
        .measurement_time(Duration::from_secs(2))
        .warm_up_time(Duration::from_millis(500))
}
