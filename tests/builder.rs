//! The fast binned builder (src/accel/build/refs.rs) against the first one:
//! every step ([`Steps`]) builds the first builder's tree (the same node
//! array; the same primitives in every leaf), on any thread count the same
//! layout, and the parallel collapse the sequential collapse's wide tree;
//! so the answers are the first builder's bit for bit. The meshes are big
//! enough for the parallel paths (binning and partition above
//! `PARALLEL_BIN_MIN`, tasks above 8192 primitives) and small enough to
//! take well under a second.

mod common;

use common::{same, test_rays};
use glam::Vec3;
use strahl::accel::build::{BuildPrim, PARALLEL_BIN_MIN, Steps, build, build_mesh};
use strahl::accel::validate::{validate_bvh2, validate_bvh4};
use strahl::accel::{Algorithm, BuildOptions, Bvh2, Bvh4, Bvh8};
use strahl::geometry::{Fast, TriangleMesh, TriangleTest, Watertight, procedural};
use strahl::trace::Intersector;
use strahl::trace::driver::with_threads;

/// The meshes: a soup and a terrain past the parallel thresholds, one
/// triangle copied 12,000 times (every centroid the same: the index-median
/// splits, in parallel tasks), and a small icosphere (sequential only).
fn meshes() -> Vec<(&'static str, TriangleMesh)> {
    let copies = TriangleMesh::new(vec![Vec3::ZERO, Vec3::X, Vec3::Y], vec![[0, 1, 2]; 12_000]);
    vec![
        ("soup", procedural::triangle_soup(24_000, 3)),
        ("terrain", procedural::terrain(90, 5)),
        ("copies", copies),
        ("icosphere", procedural::icosphere(3, 1.0)),
    ]
}

fn opts(steps: Steps, bins: usize, block_size: usize) -> BuildOptions {
    BuildOptions {
        algorithm: Algorithm::Binned(bins),
        steps,
        block_size,
        ..Default::default()
    }
}

/// Each leaf's primitives, sorted: the tree as sets.
fn leaf_sets(b: &Bvh2) -> Vec<Vec<u32>> {
    b.nodes
        .iter()
        .filter(|n| n.is_leaf())
        .map(|n| {
            let mut v = b.prim_ids[n.first as usize..(n.first + n.count) as usize].to_vec();
            v.sort_unstable();
            v
        })
        .collect()
}

#[test]
fn every_step_builds_the_first_builders_tree() {
    let mut compared = 0;
    for (name, mesh) in meshes() {
        assert!(
            name == "icosphere" || mesh.len() > 2 * PARALLEL_BIN_MIN,
            "{name} is too small for the parallel paths"
        );
        for (bins, block_size) in [(32, 4), (8, 1)] {
            let legacy = build_mesh(&mesh, &opts(Steps::Legacy, bins, block_size)).unwrap();
            validate_bvh2(&legacy, &mesh).unwrap();
            for &steps in &Steps::ALL[1..] {
                let b = build_mesh(&mesh, &opts(steps, bins, block_size)).unwrap();
                validate_bvh2(&b, &mesh).unwrap_or_else(|e| panic!("{name} {steps}: {e}"));
                assert_eq!(
                    b.nodes, legacy.nodes,
                    "{name} {steps} binned{bins}: the nodes"
                );
                assert_eq!(
                    leaf_sets(&b),
                    leaf_sets(&legacy),
                    "{name} {steps} binned{bins}: the leaves' primitives"
                );
                if steps == Steps::Merged {
                    // Sequential partitions make the first builder's swaps.
                    assert_eq!(b.prim_ids, legacy.prim_ids, "{name}: the primitive order");
                }
                compared += 1;
            }
        }
    }
    eprintln!("{compared} trees equal to the first builder's");
}

#[test]
fn the_builder_over_boxes_builds_the_same_tree() {
    // `build` over boxes (the scene tracer's path) against the first builder.
    let mesh = procedural::triangle_soup(20_000, 8);
    let prims: Vec<BuildPrim> = (0..mesh.len())
        .map(|i| {
            let b = mesh.triangle_bounds(i);
            BuildPrim {
                bounds: b,
                centroid: b.center(),
                id: (i * 7 % mesh.len()) as u32,
            }
        })
        .collect();
    let a = build(prims.clone(), &opts(Steps::Legacy, 32, 1));
    let b = build(prims, &opts(Steps::Full, 32, 1));
    assert_eq!(a.nodes, b.nodes);
    assert_eq!(leaf_sets(&a), leaf_sets(&b));
}

#[test]
fn builds_are_the_same_on_one_and_two_threads() {
    for (name, mesh) in meshes() {
        for steps in [Steps::Parallel, Steps::InPlace, Steps::Full] {
            let o = opts(steps, 32, 4);
            let one = with_threads(1, || build_mesh(&mesh, &o).unwrap()).unwrap();
            let two = with_threads(2, || build_mesh(&mesh, &o).unwrap()).unwrap();
            assert_eq!(one.nodes, two.nodes, "{name} {steps}: nodes");
            assert_eq!(
                one.prim_ids, two.prim_ids,
                "{name} {steps}: primitive order"
            );
        }
        let o = opts(Steps::Full, 32, 4);
        let w1 = with_threads(1, || Bvh8::<Watertight>::build(&mesh, &o).unwrap()).unwrap();
        let w2 = with_threads(2, || Bvh8::<Watertight>::build(&mesh, &o).unwrap()).unwrap();
        assert_eq!(format!("{w1:?}"), format!("{w2:?}"), "{name}: bvh8");
    }
}

fn collapse_and_trace<T: TriangleTest + std::fmt::Debug>(name: &str, mesh: &TriangleMesh) {
    let o = opts(Steps::Full, 32, 4);
    let b2 = build_mesh(mesh, &o).unwrap();
    let par = Bvh4::<T>::from_bvh2(&b2, mesh);
    let seq = Bvh4::<T>::from_bvh2_sequential(&b2, mesh);
    validate_bvh4(&par, mesh).unwrap();
    assert_eq!(
        format!("{par:?}"),
        format!("{seq:?}"),
        "{name}: the collapses"
    );
    let p8 = Bvh8::<T>::from_bvh2(&b2, mesh);
    assert_eq!(
        format!("{p8:?}"),
        format!("{:?}", Bvh8::<T>::from_bvh2_sequential(&b2, mesh)),
        "{name}: the 8-wide collapses"
    );
    // The first builder's tree and collapse: the same answers, bit for bit.
    let legacy = Bvh4::<T>::build(mesh, &opts(Steps::Legacy, 32, 4)).unwrap();
    let rays = test_rays(mesh, 400, 21);
    for r in &rays {
        let (a, b) = (par.first_hit(r), legacy.first_hit(r));
        assert!(same(&a, &b), "{name}: {r:?}: {a:?} against {b:?}");
        assert_eq!(par.any_hit(r), legacy.any_hit(r), "{name}: {r:?}");
    }
}

#[test]
fn the_parallel_collapse_is_the_sequential_one() {
    for (name, mesh) in meshes() {
        collapse_and_trace::<Fast>(name, &mesh);
        collapse_and_trace::<Watertight>(name, &mesh);
    }
}
