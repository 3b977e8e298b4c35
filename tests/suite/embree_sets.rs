//! strahl against Embree on the protocol's four standard ray sets: at least
//! 99.99% agreement by the protocol's rule, for procedural meshes and, where
//! ../shared/meshes is present, the bunny and the dragon (871k triangles).
//! Disagreements are printed with their explanation.
//!
//! What they are, measured: with Embree's default (non-watertight) kernels a
//! primary ray now and then (1 of 262,144 on the bunny at 512², 1 of 65,536
//! on the dragon at 256²) passes between two triangles through their shared
//! edge and hits a triangle behind them, while strahl's watertight test hits
//! the front one (a smaller t); with Embree's robust flag those rays agree.
//! Ties (two triangles at the same t along a shared edge) count as
//! agreement by the protocol's rule.
#![cfg(embree)]

use strahl::accel::BuildOptions;
use strahl::accel::registry::{AccelKind, Engine, Mode, TriKind};
use strahl::embree::{EmbreeMode, EmbreeOptions, EmbreeScene};
use strahl::geometry::TriangleMesh;
use strahl::geometry::procedural;
use strahl::io::compare::compare_answers;
use strahl::io::rays::{Answer, RayKind};
use strahl::io::raysets::View;
use strahl::math::Hit;
use strahl::measure::bench::{coherent, make_sets};
use strahl::measure::mesh::load_mesh;

fn check(label: &str, mesh: &TriangleMesh, view: &View, res: usize) {
    let engine = Engine::build(
        mesh,
        AccelKind::Bvh4,
        TriKind::Watertight,
        &BuildOptions::default(),
    )
    .unwrap();
    let sets = make_sets(&engine, view, res);
    for robust in [false, true] {
        let scene = EmbreeScene::new(
            mesh,
            EmbreeOptions {
                robust,
                ..Default::default()
            },
        )
        .unwrap();
        for (name, set) in sets.iter() {
            let coherent = coherent(name);
            let ours = engine.trace(set, Mode::Stream);
            let theirs = match set.kind {
                RayKind::Closest => {
                    let mut h = vec![Hit::MISS; set.len()];
                    scene.intersect(&set.rays, EmbreeMode::Packet8, coherent, &mut h);
                    Answer::Hits(h)
                }
                RayKind::Occlusion => {
                    let mut o = vec![false; set.len()];
                    scene.occluded(&set.rays, EmbreeMode::Packet8, coherent, &mut o);
                    Answer::Occl(o)
                }
            };
            let c = compare_answers(&ours, &theirs).expect("answer kind follows the set kind");
            let report = format!(
                "{label} {name} robust={robust}: {:.5}% agree\n{c}",
                c.share() * 100.0
            );
            println!("{report}");
            assert!(c.share() >= 0.9999, "{report}");
        }
    }
}

#[test]
fn procedural_meshes_agree_with_embree() {
    for name in ["icosphere", "terrain", "box", "soup"] {
        let mesh = procedural::by_name(name).unwrap();
        check(name, &mesh, &View::default(), 128);
    }
}

fn shared(name: &str) -> Option<strahl::measure::mesh::MeshSpec> {
    let path = format!("{}/../shared/meshes/{name}", env!("CARGO_MANIFEST_DIR"));
    if !std::path::Path::new(&path).exists() {
        eprintln!("skipping: {path} not found (../shared is absent)");
        return None;
    }
    Some(load_mesh(&path).unwrap())
}

#[test]
fn bunny_agrees_with_embree() {
    if let Some(spec) = shared("stanford-bunny.obj") {
        check("bunny", &spec.mesh, &spec.view, 512);
    }
}

#[test]
fn dragon_agrees_with_embree() {
    if let Some(spec) = shared("stanford-dragon.obj") {
        check("dragon", &spec.mesh, &spec.view, 256);
    }
}
