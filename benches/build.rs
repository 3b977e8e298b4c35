//! Build throughput, in triangles per second: the binary BVH builder with
//! each split strategy ([`Algorithm`]) on procedural meshes and, where
//! `../shared/meshes` has it, the Stanford bunny; and the collapse of a
//! binary BVH into the 4-wide layout on its own.
//!
//! The builder runs its top levels on rayon's default pool, as it does in
//! `strahl bench`; the thread count is rayon's default (all cores).
//!
//! Names: `build/<algorithm>/<mesh>` (e.g. `build/binned32/terrain200`) and
//! `build/collapse-bvh4-<triangle>/<mesh>`.

#[path = "support/mod.rs"]
mod support;

use criterion::measurement::WallTime;
use criterion::{
    BenchmarkGroup, BenchmarkId, Criterion, Throughput, criterion_group, criterion_main,
};
use std::hint::black_box;
use strahl::accel::build::build_mesh;
use strahl::accel::{Algorithm, BuildOptions, Bvh4};
use strahl::geometry::{Fast, TriangleMesh, TriangleTest, Watertight, procedural};

/// The split strategies compared, in report order.
const ALGORITHMS: [Algorithm; 5] = [
    Algorithm::Binned(32),
    Algorithm::Binned(8),
    Algorithm::Sweep,
    Algorithm::MedianPrim,
    Algorithm::MedianSpace,
];

/// The meshes: procedural ones always, the bunny when it can be loaded (a
/// printed reason otherwise, never a panic).
fn meshes() -> Vec<(String, TriangleMesh)> {
    let mut out = vec![
        ("icosphere5".to_string(), procedural::icosphere(5, 1.0)),
        ("terrain200".to_string(), procedural::terrain(200, 1)),
        ("soup50k".to_string(), procedural::triangle_soup(50_000, 1)),
    ];
    if let Some(spec) = support::bunny("build") {
        out.push(("bunny".to_string(), spec.mesh));
    }
    out
}

/// The bvh2 -> bvh4 collapse alone, from the default (binned SAH) binary BVH.
fn collapse<T: TriangleTest>(
    g: &mut BenchmarkGroup<'_, WallTime>,
    name: &str,
    mesh: &TriangleMesh,
) {
    let bvh2 = match build_mesh(mesh, &BuildOptions::default()) {
        Ok(b) => b,
        Err(e) => {
            eprintln!("build bench: skipping the collapse on {name}: {e}");
            return;
        }
    };
    g.bench_with_input(
        BenchmarkId::new(format!("collapse-bvh4-{}", T::NAME), name),
        &bvh2,
        |b, bvh2| b.iter(|| Bvh4::<T>::from_bvh2(black_box(bvh2), mesh)),
    );
}

fn build(c: &mut Criterion) {
    let meshes = meshes();
    let mut g = c.benchmark_group("build");
    for (name, mesh) in &meshes {
        g.throughput(Throughput::Elements(mesh.len() as u64));
        for algorithm in ALGORITHMS {
            let opts = BuildOptions {
                algorithm,
                ..BuildOptions::default()
            };
            g.bench_with_input(BenchmarkId::new(algorithm.name(), name), mesh, |b, mesh| {
                b.iter(|| build_mesh(black_box(mesh), &opts).expect("valid build options"))
            });
        }
        // The small-node sweep (`--variant small-sweep=32`), three rounds
        // of reinsertion (`--variant reinsert=3`) and spatial splits at
        // Embree's budget (`--variant spatial=0.2`), beside the default.
        let options = [
            (
                "binned32-small-sweep32",
                BuildOptions {
                    small_sweep: 32,
                    ..BuildOptions::default()
                },
            ),
            (
                "binned32-reinsert3",
                BuildOptions {
                    reinsert: 3,
                    ..BuildOptions::default()
                },
            ),
            (
                "binned32-spatial0.2",
                BuildOptions {
                    spatial: 0.2,
                    ..BuildOptions::default()
                },
            ),
        ];
        for (label, opts) in options {
            g.bench_with_input(BenchmarkId::new(label, name), mesh, |b, mesh| {
                b.iter(|| build_mesh(black_box(mesh), &opts).expect("valid build options"))
            });
        }
        collapse::<Fast>(&mut g, name, mesh);
        collapse::<Watertight>(&mut g, name, mesh);
    }
    g.finish();
}

criterion_group! {
    name = benches;
    config = support::config();
    targets = build
}
criterion_main!(benches);
