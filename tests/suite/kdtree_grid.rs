//! The kd-tree, the uniform grid and the two-level grid agree ray by ray
//! with the brute-force oracle (closest hit by the protocol's rule, any-hit
//! exactly), on procedural meshes, a small detailed object in a large empty
//! box, and (where ../shared/meshes has it) samples of the bunny's four
//! standard sets; the kd-tree's packet kernel gives the single-ray answers
//! bit for bit; every structure built here is validated.
//!
//! `cargo test --release --test suite -- kdtree_grid:: --ignored --nocapture`
//! prints build and single-thread figures on the bunny: `STRAHL_RES` (512)
//! is the resolution of the standard sets, `STRAHL_PASSES` (5) the passes
//! (interleaved, the best kept), `STRAHL_SWEEP=1` adds other densities and
//! kd-tree costs, `STRAHL_ONLY_KD=1` leaves the grids out of the table,
//! `STRAHL_BUILD_ONLY=1` stops after the builds.

use crate::common;

use common::{
    SENTINEL, agree, check_against, check_lanes, grid_line_rays, oracle, packet_rays, same,
    test_rays,
};
use glam::Vec3;
use std::time::Instant;
use strahl::accel::grid::{Grid, Grid2, GridOptions};
use strahl::accel::kdtree::{KdOptions, KdTree};
use strahl::accel::registry::{AccelKind, Engine, TriKind};
use strahl::accel::{BuildOptions, Bvh4};
use strahl::geometry::procedural;
use strahl::geometry::{Fast, TriangleMesh, TriangleTest, Watertight};
use strahl::io::rays::{RayKind, RaySet};
use strahl::math::packet::Packet8;
use strahl::math::rng::SplitMix64;
use strahl::math::{Hit, Ray};
use strahl::measure::bench::make_sets;
use strahl::trace::Intersector;
use strahl::trace::brute::Brute;

/// Build and validate (every structure built in these tests is validated).
fn kd<T: TriangleTest>(mesh: &TriangleMesh, opts: &KdOptions) -> KdTree<T> {
    let k = KdTree::<T>::build(mesh, opts).unwrap();
    k.validate(mesh)
        .unwrap_or_else(|e| panic!("kd-tree {opts:?}: {e}"));
    k
}

fn grid<T: TriangleTest>(mesh: &TriangleMesh, opts: &GridOptions) -> Grid<T> {
    let g = Grid::<T>::build(mesh, opts).unwrap();
    g.validate(mesh)
        .unwrap_or_else(|e| panic!("grid {opts:?}: {e}"));
    g
}

fn grid2<T: TriangleTest>(mesh: &TriangleMesh, opts: &GridOptions) -> Grid2<T> {
    let g = Grid2::<T>::build(mesh, opts).unwrap();
    g.validate(mesh)
        .unwrap_or_else(|e| panic!("grid2 {opts:?}: {e}"));
    g
}

/// The packet kernel gives the single-ray kernel's answers bit for bit, for
/// every ray count 1..=29 cut into packets, with the masked lanes untouched.
fn check_packets<T: TriangleTest>(label: &str, kd: &KdTree<T>, rays: &[Ray]) {
    let single: Vec<Hit> = rays.iter().map(|r| kd.first_hit(r)).collect();
    let occl: Vec<bool> = rays.iter().map(|r| kd.any_hit(r)).collect();
    let sentinel = SENTINEL;
    for single_below in [0, 2, 9] {
        for n in 1..=29usize {
            for offset in [0, 3] {
                let Some(set) = rays.get(offset..offset + n) else {
                    continue;
                };
                for (k, chunk) in set.chunks(8).enumerate() {
                    let p = Packet8::new(chunk);
                    let mut h = [sentinel; 8];
                    kd.trace8::<false>(&p, &mut h, single_below);
                    let mut o = [sentinel; 8];
                    kd.trace8::<true>(&p, &mut o, single_below);
                    check_lanes(
                        &format!("{label} {} n {n} below {single_below}", T::NAME),
                        chunk,
                        offset + k * 8,
                        (&h, &o),
                        (&single, &occl),
                    );
                }
            }
        }
    }
    // the whole set through the trait's entry point (the stream drivers' path)
    for (k, chunk) in rays.chunks(8).enumerate() {
        let p = Packet8::new(chunk);
        let mut h = [Hit::MISS; 8];
        Intersector::trace8::<false>(kd, &p, &mut h);
        for (l, r) in chunk.iter().enumerate() {
            if r.is_valid() {
                assert!(
                    same(&h[l], &single[k * 8 + l]),
                    "{label}: trace8 ray {}",
                    k * 8 + l
                );
            }
        }
    }
}

/// Every structure, with several options, against the oracle.
fn check_mesh_with<T: TriangleTest>(label: &str, mesh: &TriangleMesh, rays: &[Ray]) {
    let want = oracle::<T>(mesh, rays);
    let name = |s: &str| format!("{label} {s} {}", T::NAME);
    for (tag, opts) in [
        ("kd", KdOptions::default()),
        (
            "kd-leaf4-nobonus",
            KdOptions {
                min_leaf: 4,
                empty_bonus: 0.0,
                ..Default::default()
            },
        ),
        (
            "kd-depth3",
            KdOptions {
                max_depth: Some(3),
                ..Default::default()
            },
        ),
        (
            "kd-cheap-traversal",
            KdOptions {
                traversal_cost: 1.0,
                intersection_cost: 1.5,
                empty_bonus: 0.5,
                min_leaf: 0,
                ..Default::default()
            },
        ),
    ] {
        let mut kd = KdTree::<T>::build(mesh, &opts).unwrap();
        kd.validate(mesh)
            .unwrap_or_else(|e| panic!("{}: {e}", name(tag)));
        check_against(&name(tag), &kd, rays, &want);
        kd.mailbox = !kd.mailbox;
        check_against(&name(&format!("{tag} mailbox toggled")), &kd, rays, &want);
    }
    for density in [0.5, 2.0, 8.0] {
        let opts = GridOptions {
            density,
            ..Default::default()
        };
        let mut g = Grid::<T>::build(mesh, &opts).unwrap();
        g.validate(mesh)
            .unwrap_or_else(|e| panic!("{}: {e}", name("grid")));
        check_against(&name(&format!("grid {density}")), &g, rays, &want);
        g.mailbox = false;
        check_against(
            &name(&format!("grid {density} no mailbox")),
            &g,
            rays,
            &want,
        );
        let mut g2 = Grid2::<T>::build(mesh, &opts).unwrap();
        g2.validate(mesh)
            .unwrap_or_else(|e| panic!("{}: {e}", name("grid2")));
        check_against(&name(&format!("grid2 {density}")), &g2, rays, &want);
        g2.mailbox = false;
        check_against(
            &name(&format!("grid2 {density} no mailbox")),
            &g2,
            rays,
            &want,
        );
    }
    // a tiny cell budget
    let opts = GridOptions {
        density: 4.0,
        max_cells: 10,
    };
    let g = Grid::<T>::build(mesh, &opts).unwrap();
    assert!(g.cell_count() <= 10);
    g.validate(mesh).unwrap();
    check_against(&name("grid capped"), &g, rays, &want);
    let g2 = Grid2::<T>::build(mesh, &opts).unwrap();
    assert!(g2.cell_count() <= 10);
    g2.validate(mesh).unwrap();
    check_against(&name("grid2 capped"), &g2, rays, &want);
}

fn check_mesh(label: &str, mesh: &TriangleMesh, n: usize) {
    let rays = test_rays(mesh, n, 0x5eed ^ mesh.len() as u64);
    check_mesh_with::<Fast>(label, mesh, &rays);
    check_mesh_with::<Watertight>(label, mesh, &rays);
    let prays = packet_rays(mesh, 400, 99);
    for mailbox in [true, false] {
        let opts = KdOptions {
            mailbox,
            ..Default::default()
        };
        check_packets(label, &kd::<Fast>(mesh, &opts), &prays);
        check_packets(label, &kd::<Watertight>(mesh, &opts), &prays);
    }
}

procedural_mesh_cases!(check_mesh);

#[test]
fn box_mesh() {
    check_mesh(
        "box",
        &procedural::box_mesh(Vec3::splat(-1.0), Vec3::new(2.0, 1.0, 0.5), 6),
        2000,
    );
}

#[test]
fn axis_aligned_quads_with_signed_zero_rays() {
    let mesh = procedural::quad_grid(12);
    check_mesh("quads", &mesh, 2000);
    // Rays exactly along the grid lines, with +0 and -0 components, and
    // in a split or cell plane, along it.
    let mut rays = grid_line_rays(12);
    for i in 0..=12 {
        for z in [0.0f32, -0.0] {
            let x = i as f32 * 0.5;
            rays.push(Ray::new(
                Vec3::new(x - 3.0, -7.0, 0.0),
                Vec3::new(z, 1.0, z),
                0.0,
                f32::INFINITY,
            ));
        }
    }
    check_mesh_with::<Fast>("quads-grid-lines", &mesh, &rays);
    check_mesh_with::<Watertight>("quads-grid-lines", &mesh, &rays);
    check_packets(
        "quads-grid-lines",
        &kd::<Watertight>(&mesh, &KdOptions::default()),
        &rays,
    );
}

/// A small detailed mesh in a large box of few triangles: an icosphere of
/// radius 0.01 (5120 triangles) inside a box of size 100 (12 triangles).
#[test]
fn teapot_in_a_stadium() {
    let mut mesh = procedural::box_mesh(Vec3::splat(-50.0), Vec3::splat(50.0), 1);
    let centre = Vec3::new(1.3, -0.7, 2.1);
    let mut ball = procedural::icosphere(4, 0.01);
    ball.transform(1.0, centre);
    mesh.append(&ball);
    assert_eq!(mesh.len(), 12 + 5120);
    let mut rays = test_rays(&mesh, 1000, 17);
    let mut rng = SplitMix64::new(3);
    for i in 0..2000 {
        let o = match i % 3 {
            0 => rng.point_in(Vec3::splat(-45.0), Vec3::splat(45.0)),
            1 => centre + rng.unit_vector() * 0.05,
            _ => centre + rng.unit_vector() * rng.range(0.011, 2.0),
        };
        let target = centre + rng.unit_vector() * rng.range(0.0, 0.012);
        rays.push(Ray::new(o, (target - o).normalize(), 0.0, f32::INFINITY));
    }
    let want = oracle::<Watertight>(&mesh, &rays);
    let on_ball = want
        .hits
        .iter()
        .filter(|h| h.prim >= 12 && h.is_hit())
        .count();
    assert!(on_ball > 1000, "{on_ball} rays hit the ball");

    let kd = KdTree::<Watertight>::build(&mesh, &KdOptions::default()).unwrap();
    kd.validate(&mesh).unwrap();
    check_against("stadium kd", &kd, &rays, &want);
    check_packets("stadium kd", &kd, &packet_rays(&mesh, 200, 5));

    let g = Grid::<Watertight>::build(&mesh, &GridOptions::default()).unwrap();
    g.validate(&mesh).unwrap();
    check_against("stadium grid", &g, &rays, &want);

    let g2 = Grid2::<Watertight>::build(&mesh, &GridOptions::default()).unwrap();
    g2.validate(&mesh).unwrap();
    check_against("stadium grid2", &g2, &rays, &want);
    // The ball gets its own fine grid, finer than the uniform grid's cells.
    assert!(g2.sub_count() >= 1);
    let fine = g2.cell_count() - g2.resolution().iter().product::<u32>() as usize;
    assert!(fine >= 1000, "the fine grids hold {fine} cells");
    let b = grid2::<Fast>(&mesh, &GridOptions::default());
    check_against(
        "stadium grid2 fast",
        &b,
        &rays,
        &oracle::<Fast>(&mesh, &rays),
    );
}

#[test]
fn empty_tiny_and_bad_meshes() {
    let r = Ray::new(Vec3::new(0.2, 0.2, 1.0), -Vec3::Z, 0.0, f32::INFINITY);
    let empty = TriangleMesh::default();
    let kd = KdTree::<Watertight>::build(&empty, &KdOptions::default()).unwrap();
    kd.validate(&empty).unwrap();
    assert!(!kd.first_hit(&r).is_hit() && !kd.any_hit(&r));
    let g = Grid::<Watertight>::build(&empty, &GridOptions::default()).unwrap();
    g.validate(&empty).unwrap();
    assert!(!g.first_hit(&r).is_hit());
    let g2 = Grid2::<Watertight>::build(&empty, &GridOptions::default()).unwrap();
    g2.validate(&empty).unwrap();
    assert!(!g2.first_hit(&r).is_hit());

    let one = TriangleMesh::new(vec![Vec3::ZERO, Vec3::X, Vec3::Y], vec![[0, 1, 2]]);
    let kd = KdTree::<Watertight>::build(&one, &KdOptions::default()).unwrap();
    kd.validate(&one).unwrap();
    assert_eq!(kd.first_hit(&r).prim, 0);
    let g = Grid::<Watertight>::build(&one, &GridOptions::default()).unwrap();
    g.validate(&one).unwrap();
    assert_eq!(g.first_hit(&r).prim, 0);
    let g2 = Grid2::<Fast>::build(&one, &GridOptions::default()).unwrap();
    g2.validate(&one).unwrap();
    assert_eq!(g2.first_hit(&r).prim, 0);

    // a corner index out of range is an error, not a panic
    let bad = TriangleMesh::new(vec![Vec3::ZERO, Vec3::X, Vec3::Y], vec![[0, 1, 3]]);
    assert!(KdTree::<Fast>::build(&bad, &KdOptions::default()).is_err());
    assert!(Grid::<Fast>::build(&bad, &GridOptions::default()).is_err());
    assert!(Grid2::<Fast>::build(&bad, &GridOptions::default()).is_err());

    // non-finite corners: left out, the rest still agrees with the oracle
    let mut mesh = procedural::icosphere(2, 1.0);
    let k = mesh.positions.len() as u32;
    mesh.positions
        .extend([Vec3::new(f32::NAN, 0.0, 0.0), Vec3::X, Vec3::Y]);
    mesh.indices.push([k, k + 1, k + 2]);
    let rays = test_rays(&mesh, 500, 1);
    let want = oracle::<Watertight>(&mesh, &rays);
    let kd = KdTree::<Watertight>::build(&mesh, &KdOptions::default()).unwrap();
    kd.validate(&mesh).unwrap();
    check_against("nan kd", &kd, &rays, &want);
    let g = Grid::<Watertight>::build(&mesh, &GridOptions::default()).unwrap();
    g.validate(&mesh).unwrap();
    check_against("nan grid", &g, &rays, &want);
    let g2 = Grid2::<Watertight>::build(&mesh, &GridOptions::default()).unwrap();
    g2.validate(&mesh).unwrap();
    check_against("nan grid2", &g2, &rays, &want);
}

/// Corners near the largest `f32` (extents and areas overflow to infinity:
/// the builds fall back to one leaf or cell, no triangle test can hit
/// without overflowing, and nothing panics), and at 10^18 (hits with
/// large magnitudes): every structure answers as the oracle does.
#[test]
fn huge_coordinates() {
    for (half, hits_expected) in [(3e38f32, false), (1e18, true)] {
        let mut mesh = procedural::triangle_soup(300, 9);
        mesh.transform(half, Vec3::splat(-0.5 * half));
        mesh.transform(2.0, Vec3::ZERO);
        // points inside the box as min (1 - s) + max s, which does not overflow
        let b = mesh.bounds();
        let mut rng = SplitMix64::new(4);
        let mut inside = || {
            let s = Vec3::new(rng.next_f32(), rng.next_f32(), rng.next_f32());
            b.min * (Vec3::ONE - s) + b.max * s
        };
        let rays: Vec<Ray> = (0..400)
            .map(|_| {
                let (o, target) = (inside(), inside());
                Ray::new(
                    o,
                    (target * 0.5 - o * 0.5).normalize_or(Vec3::X),
                    0.0,
                    f32::INFINITY,
                )
            })
            .collect();
        let want = oracle::<Watertight>(&mesh, &rays);
        let hits = want.hits.iter().filter(|h| h.is_hit()).count();
        assert!(!hits_expected || hits > 10, "{hits} rays hit");
        let label = |s: &str| format!("{s} at {half:e}");
        let opts = KdOptions::default();
        check_against(&label("kd"), &kd::<Watertight>(&mesh, &opts), &rays, &want);
        let opts = GridOptions::default();
        check_against(
            &label("grid"),
            &grid::<Watertight>(&mesh, &opts),
            &rays,
            &want,
        );
        check_against(
            &label("grid2"),
            &grid2::<Watertight>(&mesh, &opts),
            &rays,
            &want,
        );
    }
}

#[test]
fn bad_options_are_errors() {
    let mesh = procedural::icosphere(1, 1.0);
    for opts in [
        KdOptions {
            traversal_cost: -1.0,
            ..Default::default()
        },
        KdOptions {
            intersection_cost: f32::NAN,
            ..Default::default()
        },
        KdOptions {
            empty_bonus: 1.0,
            ..Default::default()
        },
        KdOptions {
            max_depth: Some(1000),
            ..Default::default()
        },
    ] {
        assert!(KdTree::<Fast>::build(&mesh, &opts).is_err(), "{opts:?}");
    }
    for opts in [
        GridOptions {
            density: 0.0,
            ..Default::default()
        },
        GridOptions {
            density: f32::NAN,
            ..Default::default()
        },
        GridOptions {
            density: f32::INFINITY,
            ..Default::default()
        },
        GridOptions {
            max_cells: 0,
            ..Default::default()
        },
    ] {
        assert!(Grid::<Fast>::build(&mesh, &opts).is_err(), "{opts:?}");
        assert!(Grid2::<Fast>::build(&mesh, &opts).is_err(), "{opts:?}");
    }
}

#[test]
fn invalid_rays_miss() {
    let mesh = procedural::icosphere(2, 1.0);
    let kd = kd::<Fast>(&mesh, &KdOptions::default());
    let g = grid::<Fast>(&mesh, &GridOptions::default());
    let g2 = grid2::<Fast>(&mesh, &GridOptions::default());
    let inf = f32::INFINITY;
    for r in common::invalid_rays() {
        assert!(!kd.first_hit(&r).is_hit() && !kd.any_hit(&r));
        assert!(!g.first_hit(&r).is_hit() && !g.any_hit(&r));
        assert!(!g2.first_hit(&r).is_hit() && !g2.any_hit(&r));
    }
    // a tiny but valid direction (1/d overflows to inf on every axis)
    let tiny = Ray::new(
        Vec3::new(-5.0, 0.0, 0.0),
        Vec3::new(1e-40, 0.0, 0.0),
        0.0,
        inf,
    );
    let want = Brute::<Fast>::new(&mesh).first_hit(&tiny);
    assert!(agree(&want, &kd.first_hit(&tiny)));
    assert!(agree(&want, &g.first_hit(&tiny)));
    assert!(agree(&want, &g2.first_hit(&tiny)));
}

#[test]
fn builds_are_deterministic() {
    let mesh = procedural::triangle_soup(20_000, 5);
    let a = kd::<Fast>(&mesh, &KdOptions::default());
    let b = kd::<Fast>(&mesh, &KdOptions::default());
    assert_eq!(a.nodes, b.nodes);
    assert_eq!(a.refs, b.refs);
    a.validate(&mesh).unwrap();
    let g = grid2::<Fast>(&mesh, &GridOptions::default());
    let h = grid2::<Fast>(&mesh, &GridOptions::default());
    assert_eq!(
        (g.cell_count(), g.ref_count(), g.bytes()),
        (h.cell_count(), h.ref_count(), h.bytes())
    );
    g.validate(&mesh).unwrap();
}

/// Every `step`-th ray of a set, at most `n`.
fn sample(set: &RaySet, n: usize) -> Vec<Ray> {
    let step = set.len().div_ceil(n.max(1)).max(1);
    set.rays.iter().step_by(step).copied().collect()
}

fn check_bunny_with<T: TriangleTest>(
    mesh: &TriangleMesh,
    sets: &strahl::io::raysets::StandardSets,
    n: usize,
) {
    let kd = KdTree::<T>::build(mesh, &KdOptions::default()).unwrap();
    kd.validate(mesh).unwrap();
    let g = Grid::<T>::build(mesh, &GridOptions::default()).unwrap();
    g.validate(mesh).unwrap();
    let g2 = Grid2::<T>::build(mesh, &GridOptions::default()).unwrap();
    g2.validate(mesh).unwrap();
    let brute = Brute::<T>::new(mesh);
    for (name, set) in sets.iter() {
        let rays = sample(set, n);
        let want = if set.kind == RayKind::Closest {
            oracle::<T>(mesh, &rays)
        } else {
            // occlusion sets: only the any-hit answer is asked for
            let occl: Vec<bool> = rays.iter().map(|r| brute.any_hit(r)).collect();
            for (i, r) in rays.iter().enumerate() {
                for (label, got) in [
                    ("kd", kd.any_hit(r)),
                    ("grid", g.any_hit(r)),
                    ("grid2", g2.any_hit(r)),
                ] {
                    assert_eq!(got, occl[i], "bunny {name} {label} {}: ray {i}", T::NAME);
                }
            }
            continue;
        };
        check_against(&format!("bunny {name} kd {}", T::NAME), &kd, &rays, &want);
        check_against(&format!("bunny {name} grid {}", T::NAME), &g, &rays, &want);
        check_against(
            &format!("bunny {name} grid2 {}", T::NAME),
            &g2,
            &rays,
            &want,
        );
        check_packets(&format!("bunny {name}"), &kd, &rays[..rays.len().min(300)]);
    }
}

#[test]
fn bunny_standard_sets() {
    let Some(spec) = common::bunny("kdtree_grid") else {
        return;
    };
    let e = Engine::build(
        &spec.mesh,
        AccelKind::Bvh4,
        TriKind::Watertight,
        &Default::default(),
    )
    .unwrap();
    let sets = make_sets(&e, &spec.view, 96);
    check_bunny_with::<Watertight>(&spec.mesh, &sets, 1500);
    check_bunny_with::<Fast>(&spec.mesh, &sets, 300);
    common::ran("kdtree_grid");
}

// ---------------------------------------------------------------------------
// figures (ignored by default)
// ---------------------------------------------------------------------------

/// The best of `passes` timings of `f`, in seconds, after one warm-up (the
/// best, not the median: the machine is shared, and contention only ever
/// adds time).
fn best_secs(passes: usize, mut f: impl FnMut()) -> f64 {
    f();
    (0..passes)
        .map(|_| {
            let t = Instant::now();
            f();
            t.elapsed().as_secs_f64()
        })
        .fold(f64::INFINITY, f64::min)
}

/// Traces a whole set, one thread, into a hit buffer.
type Run<'a> = Box<dyn Fn(&RaySet, &mut [Hit]) + 'a>;

/// The single-ray kernel (closest or any hit by the set's kind).
fn single<'a, A: Intersector>(accel: &'a A) -> Run<'a> {
    Box::new(move |set, out| {
        let any = set.kind != RayKind::Closest;
        for (o, r) in out.iter_mut().zip(&set.rays) {
            *o = if any {
                accel.trace1::<true>(r)
            } else {
                accel.trace1::<false>(r)
            };
        }
    })
}

/// The packet kernel over consecutive packets of 8.
fn packets<'a, A: Intersector>(accel: &'a A) -> Run<'a> {
    Box::new(move |set, out| {
        let any = set.kind != RayKind::Closest;
        for (o, c) in out.chunks_mut(8).zip(set.rays.chunks(8)) {
            let p = Packet8::new(c);
            let mut h = [Hit::MISS; 8];
            if any {
                accel.trace8::<true>(&p, &mut h);
            } else {
                accel.trace8::<false>(&p, &mut h);
            }
            o.copy_from_slice(&h[..c.len()]);
        }
    })
}

/// Mrays/s of every contender on every set: passes interleaved round-robin
/// (contender by contender, set by set), the best pass of each kept, so
/// that the load of a shared machine hits all contenders alike.
fn table(sets: &strahl::io::raysets::StandardSets, runs: &[(String, Run)], passes: usize) {
    let names: Vec<&str> = sets.iter().map(|(k, _)| k).collect();
    let mut best = vec![vec![f64::INFINITY; names.len()]; runs.len()];
    let mut out: Vec<Vec<Hit>> = sets.iter().map(|(_, s)| vec![Hit::MISS; s.len()]).collect();
    for pass in 0..=passes {
        for (i, (_, run)) in runs.iter().enumerate() {
            for (j, (_, set)) in sets.iter().enumerate() {
                let t = Instant::now();
                run(set, &mut out[j]);
                std::hint::black_box(&out[j]);
                if pass > 0 {
                    best[i][j] = best[i][j].min(t.elapsed().as_secs_f64());
                }
            }
        }
    }
    println!(
        "single thread, Mrays/s, best of {passes}{:>w$}",
        names.iter().map(|k| format!("{k:>9}")).collect::<String>(),
        w = 1
    );
    for ((label, _), b) in runs.iter().zip(&best) {
        let figs: String = sets
            .iter()
            .zip(b)
            .map(|((_, s), t)| format!("{:>9.2}", s.len() as f64 / t / 1e6))
            .collect();
        println!("{label:<44}{figs}");
    }
}

#[test]
#[ignore = "prints figures; run with --ignored --nocapture"]
fn bunny_figures() {
    let Some(spec) = common::bunny("kdtree_grid") else {
        return;
    };
    let mesh = &spec.mesh;
    let env = |k: &str, d: usize| {
        std::env::var(k)
            .ok()
            .and_then(|s| s.parse().ok())
            .unwrap_or(d)
    };
    let res = env("STRAHL_RES", 512);
    let passes = env("STRAHL_PASSES", 5);
    let e = Engine::build(
        mesh,
        AccelKind::Bvh4,
        TriKind::Watertight,
        &Default::default(),
    )
    .unwrap();
    let sets = make_sets(&e, &spec.view, res);
    let n = mesh.len() as f64;
    println!(
        "bunny: {} triangles, sets at {res}x{res}: {:?}",
        mesh.len(),
        sets.iter().map(|(k, s)| (k, s.len())).collect::<Vec<_>>()
    );
    println!("isa: {}", strahl::measure::isa());

    let ms = |f: &mut dyn FnMut()| best_secs(3, f) * 1e3;
    let mut kd = None;
    let t =
        ms(&mut || kd = Some(KdTree::<Watertight>::build(mesh, &KdOptions::default()).unwrap()));
    let kd = kd.unwrap();
    println!(
        "kdtree build {t:.1} ms, {} nodes, {} refs ({:.2}/tri), {:.1} bytes/tri, SAH {:.1}, depth limit {}",
        kd.node_count(),
        kd.refs.len(),
        kd.refs.len() as f64 / n,
        kd.bytes() as f64 / n,
        kd.sah_cost(),
        kd.max_depth
    );
    let mut g = None;
    let t = ms(&mut || g = Some(Grid::<Watertight>::build(mesh, &GridOptions::default()).unwrap()));
    let g = g.unwrap();
    println!(
        "grid   build {t:.1} ms, res {:?}, {} refs ({:.2}/tri), {:.1} bytes/tri",
        g.resolution(),
        g.ref_count(),
        g.ref_count() as f64 / n,
        g.bytes() as f64 / n
    );
    let mut g2 = None;
    let t =
        ms(&mut || g2 = Some(Grid2::<Watertight>::build(mesh, &GridOptions::default()).unwrap()));
    let g2 = g2.unwrap();
    println!(
        "grid2  build {t:.1} ms, top {:?}, {} fine grids, {} cells, {} refs ({:.2}/tri), {:.1} bytes/tri",
        g2.resolution(),
        g2.sub_count(),
        g2.cell_count(),
        g2.ref_count(),
        g2.ref_count() as f64 / n,
        g2.bytes() as f64 / n
    );
    kd.validate(mesh).unwrap();
    g.validate(mesh).unwrap();
    g2.validate(mesh).unwrap();
    if std::env::var("STRAHL_BUILD_ONLY").is_ok() {
        return;
    }
    // -- options (STRAHL_SWEEP): other densities and kd-tree costs
    let sweep = std::env::var("STRAHL_SWEEP").is_ok();
    let mut grids = Vec::new();
    let mut grid2s = Vec::new();
    for density in [0.5, 1.0, 4.0, 8.0]
        .into_iter()
        .filter(|_| sweep && std::env::var("STRAHL_ONLY_KD").is_err())
    {
        let o = GridOptions {
            density,
            ..Default::default()
        };
        grids.push((density, grid::<Watertight>(mesh, &o)));
        grid2s.push((density, grid2::<Watertight>(mesh, &o)));
    }
    let mut grid2_levels = Vec::new();
    for (top, sub_min) in [
        (1.0 / 27.0, 12),
        (1.0 / 64.0, 12),
        (1.0 / 125.0, 12),
        (1.0 / 27.0, 4),
        (1.0 / 64.0, 4),
        (1.0 / 27.0, 24),
    ]
    .into_iter()
    .filter(|_| sweep && std::env::var("STRAHL_ONLY_KD").is_err())
    {
        let g =
            Grid2::<Watertight>::build_levels(mesh, &GridOptions::default(), top, sub_min).unwrap();
        g.validate(mesh).unwrap();
        let label = format!(
            "grid2 top {top:.3} sub>{sub_min} {:.0}B",
            g.bytes() as f64 / n
        );
        grid2_levels.push((label, g));
    }
    let mut kds = Vec::new();
    for (kt, ki, bonus, leaf) in [
        (15.0, 20.0, 0.2, 1),
        (1.0, 80.0, 0.5, 1),
        (15.0, 20.0, 0.5, 1),
        (30.0, 20.0, 0.2, 1),
        (60.0, 20.0, 0.2, 1),
        (40.0, 20.0, 0.2, 2),
    ]
    .into_iter()
    .filter(|_| sweep)
    {
        let o = KdOptions {
            traversal_cost: kt,
            intersection_cost: ki,
            empty_bonus: bonus,
            min_leaf: leaf,
            ..Default::default()
        };
        let t = Instant::now();
        let k = KdTree::<Watertight>::build(mesh, &o).unwrap();
        let label = format!(
            "kd {kt}/{ki} b{bonus} l{leaf} {:.0}ms {:.1}r {:.0}B",
            t.elapsed().as_secs_f64() * 1e3,
            k.refs.len() as f64 / n,
            k.bytes() as f64 / n
        );
        k.validate(mesh).unwrap();
        if kt == 15.0 && bonus == 0.2 {
            let mut off = k.clone();
            off.mailbox = false;
            kds.push((format!("{label} no mailbox"), off));
        }
        kds.push((label, k));
    }
    let bvh = Bvh4::<Watertight>::build(mesh, &BuildOptions::default()).unwrap();
    let mut kd_nomb = kd.clone();
    kd_nomb.mailbox = false;
    let kd_below: Vec<KdTree<Watertight>> = [0, 2, 3, 5]
        .into_iter()
        .map(|b| {
            let mut k = kd.clone();
            k.single_below = b;
            k
        })
        .collect();
    let mut g_nomb = g.clone();
    g_nomb.mailbox = false;
    let mut g2_nomb = g2.clone();
    g2_nomb.mailbox = false;
    let only_kd = std::env::var("STRAHL_ONLY_KD").is_ok();
    let mut runs: Vec<(String, Run)> = vec![
        ("bvh4 (reference)".into(), single(&bvh)),
        ("kdtree, mailbox".into(), single(&kd)),
        ("kdtree, no mailbox".into(), single(&kd_nomb)),
    ];
    for k in &kd_below {
        runs.push((
            format!("kdtree packets, single below {}", k.single_below),
            packets(k),
        ));
    }
    if !only_kd {
        runs.push(("grid, mailbox".into(), single(&g)));
        runs.push(("grid, no mailbox".into(), single(&g_nomb)));
        runs.push(("grid2, mailbox".into(), single(&g2)));
        runs.push(("grid2, no mailbox".into(), single(&g2_nomb)));
    }
    for (d, g) in &grids {
        runs.push((format!("grid density {d}"), single(g)));
    }
    for (d, g) in &grid2s {
        runs.push((format!("grid2 density {d}"), single(g)));
    }
    for (label, g) in &grid2_levels {
        runs.push((label.clone(), single(g)));
    }
    for (label, k) in &kds {
        runs.push((label.clone(), single(k)));
    }
    table(&sets, &runs, passes);
}
