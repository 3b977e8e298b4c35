//! The kd-tree, the uniform grid and the two-level grid: build time (in
//! triangles per second) and single-ray trace throughput (in rays per
//! second) on the four standard ray sets of `builtin:terrain` and, where
//! `../shared/meshes` has it, the Stanford bunny, at 256 x 256.
//!
//! - `accels/build`: each structure built with its default options, with
//!   the watertight test. Names: `accels/build/<accel>/<mesh>`.
//! - One group per ray set, `accels/<set>`: each structure's single-ray
//!   kernel on one thread, looping over the rays (`first_hit` on the
//!   closest-hit sets, `any_hit` on the shadow set), and the 4-wide BVH as
//!   the reference. Names: `accels/<set>/<accel>-watertight-single/<mesh>`.
//!
//! A new structure is one more entry in [`ACCELS`].

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use std::hint::black_box;
use std::path::PathBuf;
use std::time::Duration;
use strahl::accel::grid::{Grid, Grid2, GridOptions};
use strahl::accel::kdtree::{KdOptions, KdTree};
use strahl::accel::registry::{AccelKind, Engine, TriKind};
use strahl::accel::{BuildOptions, Bvh4};
use strahl::geometry::{TriangleMesh, Watertight};
use strahl::io::rays::{Answer, RaySet};
use strahl::io::raysets::{SET_NAMES, StandardSets};
use strahl::measure::bench::{MeshSpec, load_mesh, make_sets};
use strahl::trace::Intersector;

/// Pixels per side of the primary set (the other sets follow from it).
const RES: usize = 256;

/// Traces a whole ray set into an answer buffer of its kind.
type RunSet<'a> = Box<dyn Fn(&RaySet, &mut Answer) + 'a>;

/// A mesh, its standard sets, and each structure's kernel over it.
type Scene<'a> = (&'a MeshSpec, StandardSets, Vec<(&'static str, RunSet<'a>)>);

/// A structure under test: its name in the benchmark ids, how to build it
/// (timed in `accels/build`, `None` for the reference) and how to make its
/// single-ray kernel over a mesh.
struct Accel {
    name: &'static str,
    build: Option<fn(&TriangleMesh)>,
    make: for<'a> fn(&'a TriangleMesh) -> strahl::Result<RunSet<'a>>,
}

/// Every structure, in report order.
const ACCELS: &[Accel] = &[
    Accel {
        name: "kdtree",
        build: Some(|m| {
            drop(black_box(KdTree::<Watertight>::build(
                m,
                &KdOptions::default(),
            )))
        }),
        make: |m| {
            Ok(single(KdTree::<Watertight>::build(
                m,
                &KdOptions::default(),
            )?))
        },
    },
    Accel {
        name: "grid",
        build: Some(|m| {
            drop(black_box(Grid::<Watertight>::build(
                m,
                &GridOptions::default(),
            )))
        }),
        make: |m| {
            Ok(single(Grid::<Watertight>::build(
                m,
                &GridOptions::default(),
            )?))
        },
    },
    Accel {
        name: "grid2",
        build: Some(|m| {
            drop(black_box(Grid2::<Watertight>::build(
                m,
                &GridOptions::default(),
            )))
        }),
        make: |m| {
            Ok(single(Grid2::<Watertight>::build(
                m,
                &GridOptions::default(),
            )?))
        },
    },
    Accel {
        name: "bvh4",
        build: None,
        make: |m| {
            Ok(single(Bvh4::<Watertight>::build(
                m,
                &BuildOptions::default(),
            )?))
        },
    },
];

/// The single-ray kernel of `accel`: one ray after the other, on the
/// calling thread.
fn single<'a, A: Intersector + 'a>(accel: A) -> RunSet<'a> {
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
fn bunny_path() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/meshes/stanford-bunny.obj")
}

/// The meshes: the bunny when it can be loaded (a printed reason otherwise,
/// never a panic), and the built-in terrain.
fn meshes() -> Vec<MeshSpec> {
    let mut specs = Vec::new();
    let bunny = bunny_path();
    if !bunny.exists() {
        eprintln!(
            "accels bench: skipping the bunny: {} not found",
            bunny.display()
        );
    } else {
        match load_mesh(&bunny.to_string_lossy()) {
            Ok(spec) => specs.push(spec),
            Err(e) => eprintln!("accels bench: skipping the bunny: {}: {e}", bunny.display()),
        }
    }
    match load_mesh(strahl::measure::bench::DEFAULT_MESH) {
        Ok(spec) => specs.push(spec),
        Err(e) => eprintln!(
            "accels bench: skipping {}: {e}",
            strahl::measure::bench::DEFAULT_MESH
        ),
    }
    specs
}

/// The standard sets of a mesh, made with the 4-wide BVH's hits.
fn sets_of(spec: &MeshSpec) -> strahl::Result<StandardSets> {
    let e = Engine::build(
        &spec.mesh,
        AccelKind::Bvh4,
        TriKind::Watertight,
        &BuildOptions::default(),
    )?;
    Ok(make_sets(&e, &spec.view, RES))
}

fn accels(c: &mut Criterion) {
    let specs = meshes();

    // -- builds
    let mut g = c.benchmark_group("accels/build");
    for spec in &specs {
        g.throughput(Throughput::Elements(spec.mesh.len() as u64));
        for a in ACCELS {
            if let Some(build) = a.build {
                g.bench_function(BenchmarkId::new(a.name, &spec.name), |b| {
                    b.iter(|| build(black_box(&spec.mesh)))
                });
            }
        }
    }
    g.finish();

    // -- single-ray kernels, one group per ray set
    let scenes: Vec<Scene> = specs
        .iter()
        .filter_map(|spec| {
            let sets = sets_of(spec)
                .map_err(|e| eprintln!("accels bench: skipping {}: {e}", spec.name))
                .ok()?;
            let runs = ACCELS
                .iter()
                .filter_map(|a| match (a.make)(&spec.mesh) {
                    Ok(run) => Some((a.name, run)),
                    Err(e) => {
                        eprintln!("accels bench: skipping {} on {}: {e}", a.name, spec.name);
                        None
                    }
                })
                .collect();
            Some((spec, sets, runs))
        })
        .collect();
    for set_name in SET_NAMES {
        let mut g = c.benchmark_group(format!("accels/{set_name}"));
        for (spec, sets, runs) in &scenes {
            let Some(set) = sets.get(set_name).filter(|s| !s.rays.is_empty()) else {
                continue;
            };
            g.throughput(Throughput::Elements(set.len() as u64));
            for (name, run) in runs {
                let mut ans = Answer::empty_for(set);
                let id = format!("{name}-watertight-single");
                g.bench_function(BenchmarkId::new(id, &spec.name), |b| {
                    b.iter(|| {
                        run(black_box(set), &mut ans);
                        black_box(&mut ans);
                    })
                });
            }
        }
        g.finish();
    }
}

fn config() -> Criterion {
    Criterion::default()
        .sample_size(10)
        .measurement_time(Duration::from_secs(2))
        .warm_up_time(Duration::from_millis(500))
}

criterion_group! {
    name = benches;
    config = config();
    targets = accels
}
criterion_main!(benches);
