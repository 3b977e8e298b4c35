//! Determinism (issue 8): answers and images are bitwise identical across
//! thread counts and runs, and builds give the same trees for the same
//! input.
//!
//! - every accelerator x mode (single, packet, stream) x query on random
//!   rays through procedural meshes, on 1, 2 and 3 threads and twice on
//!   each: the same `t`, triangle, `u`, `v` bits and occlusion answers;
//! - every builder, the wide BVHs, the kd-tree and both grids built on 1
//!   and on 2 threads, twice: the same structure (its whole `Debug` form);
//! - renders of every scene in scenes/ (Whitted, distribution effects,
//!   splatting filters, adaptive sampling) on 1, 2 and 3 threads.

use glam::Vec3;
use std::path::Path;
use strahl::accel::build::build_mesh;
use strahl::accel::grid::{Grid, Grid2, GridOptions};
use strahl::accel::kdtree::{KdOptions, KdTree};
use strahl::accel::registry::{AccelKind, Engine, Mode, TriKind};
use strahl::accel::{Algorithm, BuildOptions, Bvh4, Bvh8};
use strahl::geometry::procedural;
use strahl::geometry::{TriangleMesh, Watertight};
use strahl::io::rays::{Answer, RayKind, RaySet};
use strahl::math::Ray;
use strahl::math::rng::SplitMix64;
use strahl::render::filter::{Filter, FilterKind};
use strahl::render::sampling::SamplerKind;
use strahl::render::{self, Film, RenderOptions};
use strahl::scene;
use strahl::trace::driver::with_threads;

/// Rays from around the mesh's box towards points inside it, and from
/// inside it in random directions.
fn rays(mesh: &TriangleMesh, n: usize, seed: u64) -> Vec<Ray> {
    let b = mesh.bounds();
    let (c, e) = (b.center(), b.extent().max(Vec3::splat(1e-3)));
    let mut rng = SplitMix64::new(seed);
    (0..n)
        .map(|i| {
            let mut p =
                || Vec3::new(rng.next_f32(), rng.next_f32(), rng.next_f32()) - Vec3::splat(0.5);
            let inside = c + p() * e;
            if i % 2 == 0 {
                let org = c + p().normalize_or(Vec3::X) * e.length() * 1.5;
                Ray::new(org, (inside - org).normalize(), 0.0, f32::INFINITY)
            } else {
                Ray::new(inside, p().normalize_or(Vec3::Y), 0.0, e.length())
            }
        })
        .collect()
}

fn bits(a: &Answer) -> Vec<u64> {
    match a {
        Answer::Hits(h) => h
            .iter()
            .flat_map(|h| {
                [
                    h.t.to_bits() as u64,
                    h.prim as u64,
                    h.u.to_bits() as u64,
                    h.v.to_bits() as u64,
                ]
            })
            .collect(),
        Answer::Occl(o) => o.iter().map(|&b| b as u64).collect(),
    }
}

#[test]
fn answers_are_bitwise_identical_across_thread_counts_and_runs() {
    let meshes = [
        ("icosphere", procedural::by_name("icosphere").unwrap()),
        ("soup", procedural::by_name("soup").unwrap()),
        ("terrain", procedural::by_name("terrain").unwrap()),
    ];
    let mut runs = 0;
    for (name, mesh) in &meshes {
        let rs = rays(mesh, 6000, 17);
        let sets = [
            RaySet::new(RayKind::Closest, rs.clone()),
            RaySet::new(RayKind::Occlusion, rs),
        ];
        for &accel in AccelKind::ALL {
            if accel == AccelKind::Brute && mesh.len() > 20_000 {
                continue;
            }
            for tri in [TriKind::Watertight, TriKind::Fast] {
                let engine = Engine::build(mesh, accel, tri, &BuildOptions::default()).unwrap();
                for mode in [Mode::Single, Mode::Packet, Mode::Packet16, Mode::Stream] {
                    for set in &sets {
                        let first = with_threads(1, || bits(&engine.trace(set, mode))).unwrap();
                        for threads in [1, 2, 3, 2] {
                            let again =
                                with_threads(threads, || bits(&engine.trace(set, mode))).unwrap();
                            assert!(
                                first == again,
                                "{name} {} {} {} {:?}: {threads} threads differ",
                                accel.name(),
                                tri.name(),
                                mode.name(),
                                set.kind
                            );
                            runs += 1;
                        }
                    }
                }
            }
        }
    }
    eprintln!("{runs} repeated traces, all bitwise identical");
}

#[test]
fn builds_give_the_same_structure_for_the_same_input() {
    let meshes = [
        procedural::by_name("soup").unwrap(),
        procedural::by_name("terrain").unwrap(),
        procedural::by_name("degenerate").unwrap(),
    ];
    for mesh in &meshes {
        let twice = |f: &(dyn Fn() -> String + Sync)| {
            let a = with_threads(1, f).unwrap();
            let b = with_threads(2, f).unwrap();
            let c = with_threads(2, f).unwrap();
            assert!(
                a == b && b == c,
                "a build depends on the thread count or the run"
            );
            a.len()
        };
        for algorithm in [
            Algorithm::Binned(8),
            Algorithm::Binned(32),
            Algorithm::Sweep,
            Algorithm::MedianPrim,
            Algorithm::MedianSpace,
        ] {
            let opts = BuildOptions {
                algorithm,
                ..Default::default()
            };
            twice(&|| {
                let b = build_mesh(mesh, &opts).unwrap();
                format!("{:?}{:?}", b.nodes, b.prim_ids)
            });
            twice(&|| format!("{:?}", Bvh4::<Watertight>::build(mesh, &opts).unwrap()));
        }
        let opts = BuildOptions::default();
        twice(&|| format!("{:?}", Bvh8::<Watertight>::build(mesh, &opts).unwrap()));
        twice(&|| {
            format!(
                "{:?}",
                KdTree::<Watertight>::build(mesh, &KdOptions::default()).unwrap()
            )
        });
        twice(&|| {
            format!(
                "{:?}",
                Grid::<Watertight>::build(mesh, &GridOptions::default()).unwrap()
            )
        });
        twice(&|| {
            format!(
                "{:?}",
                Grid2::<Watertight>::build(mesh, &GridOptions::default()).unwrap()
            )
        });
    }
}

fn render_film(sc: &scene::Scene, o: &RenderOptions) -> Film {
    render::render(sc, o, &|_| {}, &|_| {}).unwrap().film
}

#[test]
fn images_are_bitwise_identical_across_thread_counts_and_runs() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut cases = Vec::new();
    for entry in std::fs::read_dir(root.join("scenes")).unwrap() {
        let p = entry.unwrap().path();
        if p.extension().and_then(|e| e.to_str()) == Some("toml") {
            cases.push(p);
        }
    }
    cases.sort();
    assert!(cases.len() >= 4);
    for p in &cases {
        let sc = scene::load(p).unwrap();
        let mut base = RenderOptions::of(&sc);
        base.width = 48;
        base.height = (48 * sc.settings.height / sc.settings.width).max(1);
        base.spp = base.spp.min(8);
        let variants = [
            base,
            RenderOptions {
                sampler: SamplerKind::Poisson,
                spp: 4,
                filter: Filter::new(FilterKind::Gaussian, None).unwrap(),
                ..base
            },
            RenderOptions {
                sampler: SamplerKind::Adaptive,
                filter: Filter::default(),
                ..base
            },
        ];
        for o in &variants {
            let one = with_threads(1, || render_film(&sc, o)).unwrap();
            for threads in [2, 3, 1] {
                let again = with_threads(threads, || render_film(&sc, o)).unwrap();
                assert!(
                    one == again,
                    "{} ({:?}, {:?}): {threads} threads give another image",
                    p.display(),
                    o.sampler,
                    o.filter.kind
                );
            }
        }
    }
}
