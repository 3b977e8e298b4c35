//! Embree as the reference: every query mode gives the same answers, and the
//! answers agree with the brute-force watertight oracle by the protocol's rule.
//! Built where `cfg(embree)` is set (Embree found by `build.rs`); run with
//! `cargo test --release --test embree -- --nocapture` to see the agreement
//! rates.
#![cfg(embree)]

use glam::Vec3;
use strahl::embree::{EmbreeMode, EmbreeOptions, EmbreeScene, Quality};
use strahl::geometry::{TriangleMesh, Watertight, procedural};
use strahl::math::rng::SplitMix64;
use strahl::math::{Hit, Ray};
use strahl::trace::Intersector;
use strahl::trace::brute::Brute;

/// A direction uniform on the unit sphere (z uniform in [-1, 1], then the
/// azimuth): two draws, unlike the crate's rejection-sampled `unit_vector`.
fn on_sphere(rng: &mut SplitMix64) -> Vec3 {
    let z = rng.range(-1.0, 1.0);
    let phi = rng.range(0.0, std::f32::consts::TAU);
    let r = (1.0 - z * z).max(0.0).sqrt();
    Vec3::new(r * phi.cos(), r * phi.sin(), z)
}

/// The unit quad in z = 0, two triangles sharing the diagonal (0,0)-(1,1).
fn quad() -> TriangleMesh {
    TriangleMesh::new(
        vec![
            Vec3::new(0.0, 0.0, 0.0),
            Vec3::new(1.0, 0.0, 0.0),
            Vec3::new(1.0, 1.0, 0.0),
            Vec3::new(0.0, 1.0, 0.0),
        ],
        vec![[0, 1, 2], [0, 2, 3]],
    )
}

/// The regular icosahedron on (0, ±1, ±φ) and its cyclic permutations (up
/// to rounding): the icosphere without subdivision, at their radius.
fn icosahedron() -> TriangleMesh {
    let phi = (1.0 + 5f32.sqrt()) / 2.0;
    procedural::icosphere(0, (1.0 + phi * phi).sqrt())
}

/// `n` random triangles of size about 0.3 in [-1, 1]^3 (overlapping).
fn soup(rng: &mut SplitMix64, n: usize) -> TriangleMesh {
    let mut positions = Vec::with_capacity(3 * n);
    let mut indices = Vec::with_capacity(n);
    for i in 0..n as u32 {
        let c = rng.point_in(Vec3::splat(-1.0), Vec3::splat(1.0));
        for _ in 0..3 {
            positions.push(c + 0.3 * rng.point_in(Vec3::splat(-1.0), Vec3::splat(1.0)));
        }
        indices.push([3 * i, 3 * i + 1, 3 * i + 2]);
    }
    TriangleMesh::new(positions, indices)
}

/// Rays about the mesh: origins in the box grown to twice its size, aimed at
/// a point of the box (or in a random direction), with a mix of unit and
/// non-unit directions, `tmin` 0 or not, `tmax` +inf or finite.
fn random_rays(rng: &mut SplitMix64, mesh: &TriangleMesh, n: usize) -> Vec<Ray> {
    let b = mesh.bounds();
    let (c, h) = (b.center(), b.extent().max(Vec3::splat(1e-3)));
    (0..n)
        .map(|_| {
            let org = rng.point_in(c - h, c + h);
            let mut dir = if rng.next_f32() < 0.8 {
                rng.point_in(b.min, b.max) - org
            } else {
                on_sphere(rng)
            };
            if dir == Vec3::ZERO {
                dir = Vec3::X;
            }
            if rng.next_f32() < 0.5 {
                dir = dir.normalize();
            }
            let tmin = if rng.next_f32() < 0.7 {
                0.0
            } else {
                rng.range(0.0, 0.3)
            };
            let tmax = if rng.next_f32() < 0.6 {
                f32::INFINITY
            } else {
                tmin + rng.range(0.0, 3.0)
            };
            Ray::new(org, dir, tmin, tmax)
        })
        .collect()
}

/// The protocol's rule: both miss, the same triangle, or |dt| <= 1e-4 max(1, |t|).
fn agree(a: &Hit, b: &Hit) -> bool {
    match (a.is_hit(), b.is_hit()) {
        (false, false) => true,
        (true, true) => a.prim == b.prim || (a.t - b.t).abs() <= 1e-4 * a.t.abs().max(1.0),
        _ => false,
    }
}

const ALL_OPTIONS: [EmbreeOptions; 4] = [
    EmbreeOptions {
        quality: Quality::Medium,
        robust: false,
        threads: None,
    },
    EmbreeOptions {
        quality: Quality::Medium,
        robust: true,
        threads: None,
    },
    EmbreeOptions {
        quality: Quality::High,
        robust: false,
        threads: None,
    },
    EmbreeOptions {
        quality: Quality::High,
        robust: true,
        threads: None,
    },
];

fn trace_all(
    scene: &EmbreeScene,
    rays: &[Ray],
    mode: EmbreeMode,
    coherent: bool,
) -> (Vec<Hit>, Vec<bool>) {
    let mut hits = vec![Hit::MISS; rays.len()];
    let mut occl = vec![false; rays.len()];
    scene.intersect(rays, mode, coherent, &mut hits);
    scene.occluded(rays, mode, coherent, &mut occl);
    (hits, occl)
}

/// Every mode and coherence gives exactly the single-ray answers; those agree
/// with the oracle on at least 99.99% of the rays (closest hit and any hit),
/// and same-triangle hits have the same barycentrics.
fn check_mesh(name: &str, mesh: &TriangleMesh, rays: &[Ray]) {
    let brute = Brute::<Watertight>::new(mesh);
    let want_hits: Vec<Hit> = rays.iter().map(|r| brute.first_hit(r)).collect();
    let want_occl: Vec<bool> = rays.iter().map(|r| brute.any_hit(r)).collect();
    let allowed = rays.len() / 10_000;
    let n_hit = want_hits.iter().filter(|h| h.is_hit()).count();
    let n_occl = want_occl.iter().filter(|&&o| o).count();

    for opts in ALL_OPTIONS {
        let label = format!("{name} ({} quality, robust {})", opts.quality, opts.robust);
        let scene = EmbreeScene::new(mesh, opts).expect("embree build");
        assert!(
            scene.memory_bytes() > 0,
            "{label}: memory_bytes() is 0 after a build"
        );
        assert!(scene.peak_memory_bytes() >= scene.memory_bytes());

        let (ref_hits, ref_occl) = trace_all(&scene, rays, EmbreeMode::Single, false);
        for &mode in EmbreeMode::ALL {
            for coherent in [false, true] {
                let (hits, occl) = trace_all(&scene, rays, mode, coherent);
                let bad: Vec<usize> = (0..rays.len())
                    .filter(|&i| hits[i] != ref_hits[i] || occl[i] != ref_occl[i])
                    .collect();
                for &i in bad.iter().take(10) {
                    eprintln!(
                        "{label}: {mode} coherent={coherent} ray {i} {:?}: {:?}/{} vs single {:?}/{}",
                        rays[i], hits[i], occl[i], ref_hits[i], ref_occl[i]
                    );
                }
                assert!(
                    bad.is_empty(),
                    "{label}: {mode} coherent={coherent}: {} rays differ from single",
                    bad.len()
                );
            }
        }

        let bad_hit: Vec<usize> = (0..rays.len())
            .filter(|&i| !agree(&ref_hits[i], &want_hits[i]))
            .collect();
        let bad_occl: Vec<usize> = (0..rays.len())
            .filter(|&i| ref_occl[i] != want_occl[i])
            .collect();
        let same = (0..rays.len())
            .filter(|&i| ref_hits[i].is_hit() && ref_hits[i].prim == want_hits[i].prim);
        let bad_uv: Vec<usize> = same
            .filter(|&i| {
                (ref_hits[i].u - want_hits[i].u).abs() > 1e-3
                    || (ref_hits[i].v - want_hits[i].v).abs() > 1e-3
            })
            .collect();
        for &i in bad_hit.iter().take(10) {
            eprintln!(
                "{label}: closest-hit disagreement, ray {i} {:?}: embree {:?} brute {:?}",
                rays[i], ref_hits[i], want_hits[i]
            );
        }
        for &i in bad_occl.iter().take(10) {
            eprintln!(
                "{label}: any-hit disagreement, ray {i} {:?}: embree {} brute {}",
                rays[i], ref_occl[i], want_occl[i]
            );
        }
        for &i in bad_uv.iter().take(10) {
            eprintln!(
                "{label}: u,v differ, ray {i}: embree {:?} brute {:?}",
                ref_hits[i], want_hits[i]
            );
        }
        eprintln!(
            "{label}: {} rays ({n_hit} hit, {n_occl} occluded): {} closest-hit, {} any-hit, {} u,v \
             disagreements; {} bytes ({} peak)",
            rays.len(),
            bad_hit.len(),
            bad_occl.len(),
            bad_uv.len(),
            scene.memory_bytes(),
            scene.peak_memory_bytes()
        );
        assert!(
            bad_hit.len() <= allowed,
            "{label}: {} closest-hit disagreements",
            bad_hit.len()
        );
        assert!(
            bad_occl.len() <= allowed,
            "{label}: {} any-hit disagreements",
            bad_occl.len()
        );
        assert!(
            bad_uv.len() <= allowed,
            "{label}: {} u,v disagreements",
            bad_uv.len()
        );
    }
}

#[test]
fn quad_agrees_with_brute() {
    let mut rng = SplitMix64::new(1);
    let mesh = quad();
    let rays = random_rays(&mut rng, &mesh, 5000);
    check_mesh("quad", &mesh, &rays);
}

#[test]
fn icosahedron_agrees_with_brute() {
    let mesh = icosahedron();
    // A closed mesh: every edge is shared by exactly two triangles.
    let mut edges = std::collections::HashMap::new();
    for t in &mesh.indices {
        for k in 0..3 {
            let (a, b) = (t[k], t[(k + 1) % 3]);
            *edges.entry((a.min(b), a.max(b))).or_insert(0) += 1;
        }
    }
    assert_eq!(edges.len(), 30);
    assert!(edges.values().all(|&c| c == 2));

    let mut rng = SplitMix64::new(2);
    let mut rays = random_rays(&mut rng, &mesh, 8000);
    // Rays from the centre must all leave through a face.
    rays.extend((0..2000).map(|_| Ray::new(Vec3::ZERO, on_sphere(&mut rng), 0.0, f32::INFINITY)));
    check_mesh("icosahedron", &mesh, &rays);

    let scene = EmbreeScene::new(&mesh, EmbreeOptions::default()).unwrap();
    let mut hits = vec![Hit::MISS; 2000];
    scene.intersect(&rays[8000..], EmbreeMode::Stream, false, &mut hits);
    let leaks = hits.iter().filter(|h| !h.is_hit()).count();
    assert!(leaks <= 1, "{leaks} rays from the centre escaped");
}

#[test]
fn triangle_soup_agrees_with_brute() {
    let mut rng = SplitMix64::new(3);
    let mesh = soup(&mut rng, 400);
    let rays = random_rays(&mut rng, &mesh, 20_000);
    check_mesh("soup", &mesh, &rays);
}

/// Ray counts 1..=29 exercise every packet tail; 2 chunks + 13 the chunking.
/// Each answer must equal the answer the same ray gets in a long batch.
#[test]
fn packet_tails_and_chunk_boundaries() {
    let mut rng = SplitMix64::new(4);
    let mesh = soup(&mut rng, 200);
    let rays = random_rays(&mut rng, &mesh, 2 * strahl::embree::CHUNK + 13);
    let scene = EmbreeScene::new(&mesh, EmbreeOptions::default()).unwrap();
    let (all_hits, all_occl) = trace_all(&scene, &rays, EmbreeMode::Single, false);
    let brute = Brute::<Watertight>::new(&mesh);
    let disagree = (0..rays.len())
        .filter(|&i| !agree(&all_hits[i], &brute.first_hit(&rays[i])))
        .count();
    assert!(
        disagree <= rays.len() / 10_000,
        "{disagree} disagreements with brute force"
    );

    for &mode in EmbreeMode::ALL {
        for coherent in [false, true] {
            for n in (1..=29).chain([rays.len()]) {
                let (hits, occl) = trace_all(&scene, &rays[..n], mode, coherent);
                assert_eq!(
                    hits,
                    all_hits[..n],
                    "{mode} coherent={coherent} n={n}: hits"
                );
                assert_eq!(
                    occl,
                    all_occl[..n],
                    "{mode} coherent={coherent} n={n}: occlusion"
                );
            }
            // A tail that starts mid-packet.
            let (hits, _) = trace_all(&scene, &rays[5..5 + 21], mode, coherent);
            assert_eq!(hits, all_hits[5..5 + 21], "{mode}: offset tail");
        }
    }
    let (hits, occl) = trace_all(&scene, &[], EmbreeMode::Packet16, false);
    assert!(hits.is_empty() && occl.is_empty());
}

/// Invalid rays (and valid ones whose interval lies at t < 0) miss in every
/// mode, also when they share a packet with good ones, and do not disturb
/// their neighbours.
#[test]
fn invalid_rays_miss() {
    let mesh = quad();
    let scene = EmbreeScene::new(&mesh, EmbreeOptions::default()).unwrap();
    let down = |x: f32, y: f32, tmin: f32, tmax: f32| {
        Ray::new(Vec3::new(x, y, 1.0), Vec3::new(0.0, 0.0, -1.0), tmin, tmax)
    };
    let (nan, inf) = (f32::NAN, f32::INFINITY);
    let good = down(0.3, 0.6, 0.0, inf);
    let bad = [
        down(nan, 0.5, 0.0, inf),
        Ray::new(Vec3::new(0.5, 0.5, 1.0), Vec3::ZERO, 0.0, inf),
        Ray::new(
            Vec3::new(0.5, 0.5, 1.0),
            Vec3::new(0.0, inf, -1.0),
            0.0,
            inf,
        ),
        down(0.5, 0.5, 2.0, 1.0),
        down(0.5, 0.5, nan, 5.0),
        // Valid, but the interval lies behind the origin. Embree marks an
        // occluded ray by tfar = -inf: this one must still read "miss".
        down(0.5, 0.5, -inf, -inf),
        down(0.5, 0.5, -2.0, -1.0),
    ];
    let rays: Vec<Ray> = (0..40)
        .map(|i| if i % 3 == 0 { good } else { bad[i % bad.len()] })
        .collect();
    for &mode in EmbreeMode::ALL {
        for coherent in [false, true] {
            let (hits, occl) = trace_all(&scene, &rays, mode, coherent);
            for (i, r) in rays.iter().enumerate() {
                if i % 3 == 0 {
                    assert!(hits[i].is_hit() && occl[i], "{mode}: ray {i} should hit");
                    assert_eq!(hits[i].prim, 1, "{mode}: (0.3, 0.6) lies in triangle 1");
                    assert!((hits[i].t - 1.0).abs() < 1e-6);
                    // hit = (1-u-v) p0 + u p2 + v p3 for triangle [0, 2, 3]:
                    // (0.3, 0.6) = u (1, 1) + v (0, 1): u = 0.3, v = 0.3.
                    assert!((hits[i].u - 0.3).abs() < 1e-6 && (hits[i].v - 0.3).abs() < 1e-6);
                } else {
                    assert_eq!(hits[i], Hit::MISS, "{mode}: ray {i} {r:?}");
                    assert!(!occl[i], "{mode}: ray {i} {r:?}");
                }
            }
        }
    }
}

#[test]
fn empty_mesh_and_errors() {
    let empty = TriangleMesh::default();
    let scene = EmbreeScene::new(&empty, EmbreeOptions::default()).expect("empty scene");
    assert!(scene.is_empty());
    let rays = [Ray::new(Vec3::ZERO, Vec3::X, 0.0, f32::INFINITY); 20];
    for &mode in EmbreeMode::ALL {
        let (hits, occl) = trace_all(&scene, &rays, mode, false);
        assert!(hits.iter().all(|h| *h == Hit::MISS) && occl.iter().all(|&o| !o));
    }

    let mut broken = quad();
    broken.indices.push([0, 1, 4]);
    let err = EmbreeScene::new(&broken, EmbreeOptions::default()).unwrap_err();
    eprintln!("bad index: {err}");
    assert!(err.to_string().starts_with("embree:"), "{err}");

    assert!("nope".parse::<EmbreeMode>().is_err());
    assert!("best".parse::<Quality>().is_err());
    for &mode in EmbreeMode::ALL {
        assert_eq!(mode.name().parse::<EmbreeMode>().unwrap(), mode);
    }
    for q in [Quality::Medium, Quality::High] {
        assert_eq!(q.name().parse::<Quality>().unwrap(), q);
    }
}

#[test]
fn options_threads_and_bounds() {
    let mesh = icosahedron();
    let opts = EmbreeOptions {
        threads: Some(1),
        ..EmbreeOptions::default()
    };
    let scene = EmbreeScene::new(&mesh, opts).unwrap();
    assert!(scene.memory_bytes() > 0);
    assert_eq!(scene.len(), 20);
    let (b, want) = (scene.bounds(), mesh.bounds());
    assert!(
        (b.min - want.min).abs().max_element() < 1e-5
            && (b.max - want.max).abs().max_element() < 1e-5
    );

    fn send_sync<T: Send + Sync>() {}
    send_sync::<EmbreeScene>();
    // A scene moves to and is queried and dropped on another thread.
    let hit = std::thread::spawn(move || {
        let mut out = [Hit::MISS];
        let ray = Ray::new(Vec3::ZERO, Vec3::Y, 0.0, f32::INFINITY);
        scene.intersect(&[ray], EmbreeMode::Single, false, &mut out);
        out[0]
    })
    .join()
    .unwrap();
    assert!(hit.is_hit());
}
