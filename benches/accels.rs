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

#[path = "support/mod.rs"]
mod support;

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use std::hint::black_box;
use strahl::accel::grid::{Grid, Grid2, GridOptions};
use strahl::accel::kdtree::{KdOptions, KdTree};
use strahl::accel::registry::{AccelKind, Engine, TriKind};
use strahl::accel::{BuildOptions, Bvh4};
use strahl::geometry::{TriangleMesh, Watertight};
use strahl::io::rays::Answer;
use strahl::io::raysets::{SET_NAMES, StandardSets};
use strahl::measure::bench::make_sets;
use strahl::measure::mesh::MeshSpec;
use support::{RunSet, single};

/// Pixels per side of the primary set (the other sets follow from it).
const RES: usize = 256;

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
    let specs = support::meshes("accels");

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

criterion_group! {
    name = benches;
    config = support::config();
    targets = accels
}
criterion_main!(benches);
