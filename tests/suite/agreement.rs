//! Every accelerator, query and triangle test agrees ray by ray with the
//! brute-force oracle: on procedural meshes and, where ../shared/meshes is
//! present, on the bunny's four standard sets.

use crate::common;

use common::{Want, check_against, grid_line_rays, oracle, test_rays};
use glam::Vec3;
use strahl::accel::validate::{validate_bvh2, validate_bvh4};
use strahl::accel::{Algorithm, BuildOptions, Bvh2, Bvh4, Bvh8};
use strahl::geometry::procedural;
use strahl::geometry::{Fast, TriangleMesh, TriangleTest, Watertight};
use strahl::math::Ray;
use strahl::trace::Intersector;

/// `accel` against the oracle's answers `want` (of test `T`): the closest
/// hit by the protocol's rule, the any-hit answer exactly.
fn check_accel<A: Intersector, T: TriangleTest>(name: &str, accel: &A, rays: &[Ray], want: &Want) {
    check_against(&format!("{name}/{}", T::NAME), accel, rays, want);
}

fn check_mesh_with<T: TriangleTest>(label: &str, mesh: &TriangleMesh, rays: &[Ray]) {
    // the oracle once per mesh, test and ray set (not once per structure)
    let want = oracle::<T>(mesh, rays);
    for alg in [
        Algorithm::Binned(32),
        Algorithm::Binned(8),
        Algorithm::Sweep,
        Algorithm::MedianPrim,
        Algorithm::MedianSpace,
    ] {
        for max_leaf in [1, 4, 8] {
            let opts = BuildOptions {
                algorithm: alg,
                max_leaf,
                ..Default::default()
            };
            let b2 = strahl::accel::build::build_mesh(mesh, &opts).unwrap();
            validate_bvh2(&b2, mesh).unwrap_or_else(|e| panic!("{label} {alg:?}: {e}"));
            let b4 = Bvh4::<T>::from_bvh2(&b2, mesh);
            validate_bvh4(&b4, mesh).unwrap_or_else(|e| panic!("{label} {alg:?}: {e}"));
            let name = format!("{label} {} leaf{max_leaf}", alg.name());
            check_accel::<_, T>(&format!("{name} bvh2"), &b2.tracer::<T>(mesh), rays, &want);
            check_accel::<_, T>(&format!("{name} bvh4"), &b4, rays, &want);
            let b8 = Bvh8::<T>::from_bvh2(&b2, mesh);
            validate_bvh4(&b8, mesh).unwrap_or_else(|e| panic!("{label} {alg:?} bvh8: {e}"));
            check_accel::<_, T>(&format!("{name} bvh8"), &b8, rays, &want);
        }
    }
}

fn check_mesh(label: &str, mesh: &TriangleMesh, n: usize) {
    let rays = test_rays(mesh, n, 0x5eed ^ mesh.len() as u64);
    check_mesh_with::<Fast>(label, mesh, &rays);
    check_mesh_with::<Watertight>(label, mesh, &rays);
}

procedural_mesh_cases!(check_mesh);

#[test]
fn axis_aligned_quads_with_signed_zero_rays() {
    let mesh = procedural::quad_grid(12);
    check_mesh("quads", &mesh, 2000);
    // Rays exactly along the grid lines, with +0 and -0 components.
    let rays = grid_line_rays(12);
    check_mesh_with::<Fast>("quads-grid-lines", &mesh, &rays);
    check_mesh_with::<Watertight>("quads-grid-lines", &mesh, &rays);
}

#[test]
fn empty_and_tiny_meshes() {
    let empty = TriangleMesh::default();
    let b4 = Bvh4::<Watertight>::build(&empty, &BuildOptions::default()).unwrap();
    validate_bvh4(&b4, &empty).unwrap();
    let r = Ray::new(Vec3::ZERO, Vec3::X, 0.0, f32::INFINITY);
    assert!(!b4.first_hit(&r).is_hit());
    let one = TriangleMesh::new(vec![Vec3::ZERO, Vec3::X, Vec3::Y], vec![[0, 1, 2]]);
    let b4 = Bvh4::<Watertight>::build(&one, &BuildOptions::default()).unwrap();
    let h = b4.first_hit(&Ray::new(
        Vec3::new(0.2, 0.2, 1.0),
        -Vec3::Z,
        0.0,
        f32::INFINITY,
    ));
    assert_eq!(h.prim, 0);
    let b2: Bvh2 = strahl::accel::build::build_mesh(&one, &BuildOptions::default()).unwrap();
    validate_bvh2(&b2, &one).unwrap();
    let r = Ray::new(Vec3::new(0.2, 0.2, 1.0), -Vec3::Z, 0.0, f32::INFINITY);
    assert_eq!(b2.tracer::<Watertight>(&one).first_hit(&r).prim, 0);
    let b2 = strahl::accel::build::build_mesh(&empty, &BuildOptions::default()).unwrap();
    validate_bvh2(&b2, &empty).unwrap();
    assert!(!b2.tracer::<Watertight>(&empty).first_hit(&r).is_hit());
}

#[test]
fn invalid_rays_miss() {
    let mesh = procedural::icosphere(2, 1.0);
    let b4 = Bvh4::<Fast>::build(&mesh, &BuildOptions::default()).unwrap();
    for r in common::invalid_rays() {
        assert!(!b4.first_hit(&r).is_hit());
        assert!(!b4.any_hit(&r));
    }
}

#[test]
fn builds_are_deterministic() {
    let mesh = procedural::triangle_soup(20_000, 5);
    for alg in [Algorithm::Binned(32), Algorithm::Sweep] {
        let opts = BuildOptions {
            algorithm: alg,
            ..Default::default()
        };
        let a = strahl::accel::build::build_mesh(&mesh, &opts).unwrap();
        let b = strahl::accel::build::build_mesh(&mesh, &opts).unwrap();
        assert_eq!(a.nodes, b.nodes);
        assert_eq!(a.prim_ids, b.prim_ids);
    }
}

/// The bunny's four standard sets (at 256², every 31st ray, for time): every
/// accelerator, query and triangle test against brute force.
#[test]
fn bunny_standard_sets_agree_with_brute_force() {
    use strahl::accel::registry::{AccelKind, Engine, TriKind};
    let Some(spec) = common::bunny("agreement") else {
        return;
    };
    let mesh = &spec.mesh;
    let e = Engine::build(
        mesh,
        AccelKind::Bvh4,
        TriKind::Watertight,
        &BuildOptions::default(),
    )
    .unwrap();
    let sets = strahl::measure::bench::make_sets(&e, &spec.view, 256);
    let opts = BuildOptions {
        block_size: 4,
        ..Default::default()
    };
    let b2 = strahl::accel::build::build_mesh(mesh, &opts).unwrap();
    validate_bvh2(&b2, mesh).unwrap();
    let b4f = Bvh4::<Fast>::from_bvh2(&b2, mesh);
    let b4w = Bvh4::<Watertight>::from_bvh2(&b2, mesh);
    validate_bvh4(&b4w, mesh).unwrap();
    for (name, set) in sets.iter() {
        let rays: Vec<Ray> = set.rays.iter().step_by(31).copied().collect();
        eprintln!("bunny {name}: {} rays", rays.len());
        let fast = oracle::<Fast>(mesh, &rays);
        let wt = oracle::<Watertight>(mesh, &rays);
        check_accel::<_, Fast>(&format!("bunny {name} bvh4"), &b4f, &rays, &fast);
        check_accel::<_, Watertight>(&format!("bunny {name} bvh4"), &b4w, &rays, &wt);
        check_accel::<_, Watertight>(
            &format!("bunny {name} bvh2"),
            &b2.tracer::<Watertight>(mesh),
            &rays,
            &wt,
        );
    }
    common::ran("agreement");
}
