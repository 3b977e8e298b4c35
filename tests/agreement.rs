//! Every accelerator, query and triangle test agrees ray by ray with the
//! brute-force oracle: on procedural meshes and, where ../shared/meshes is
//! present, on the bunny's four standard sets.

use glam::Vec3;
use strahl::accel::validate::{validate_bvh2, validate_bvh4};
use strahl::accel::{Algorithm, BuildOptions, Bvh2, Bvh4, Bvh8};
use strahl::geometry::procedural;
use strahl::geometry::{Fast, TriangleMesh, TriangleTest, Watertight};
use strahl::math::rng::SplitMix64;
use strahl::math::{Hit, Ray};
use strahl::trace::Intersector;
use strahl::trace::brute::Brute;

/// The protocol's agreement rule.
fn agree(a: &Hit, b: &Hit) -> bool {
    (!a.is_hit() && !b.is_hit())
        || (a.is_hit()
            && b.is_hit()
            && (a.prim == b.prim || (a.t - b.t).abs() <= 1e-4 * a.t.abs().max(1.0)))
}

/// Rays of several kinds around a mesh: from outside toward the centre,
/// random inside the box, short segments, and axis-parallel ones with +0 and
/// -0 components.
fn test_rays(mesh: &TriangleMesh, n: usize, seed: u64) -> Vec<Ray> {
    let b = mesh.bounds();
    let c = b.center();
    let d = b.extent().length().max(1e-6);
    let mut rng = SplitMix64::new(seed);
    let mut rays = Vec::with_capacity(n);
    for i in 0..n {
        let inside = b.min + b.extent() * Vec3::new(rng.next_f32(), rng.next_f32(), rng.next_f32());
        let ray = match i % 4 {
            0 => {
                let o = c + rng.unit_vector() * d;
                let target =
                    b.min + b.extent() * Vec3::new(rng.next_f32(), rng.next_f32(), rng.next_f32());
                Ray::new(o, (target - o).normalize(), 0.0, f32::INFINITY)
            }
            1 => Ray::new(inside, rng.unit_vector(), 0.0, f32::INFINITY),
            2 => Ray::new(inside, rng.unit_vector() * d, 0.01, 0.3),
            _ => {
                let axis = (i / 4) % 3;
                let mut dir = Vec3::splat(if (i / 12) % 2 == 0 { 0.0 } else { -0.0 });
                dir[axis] = if (i / 24) % 2 == 0 { 1.0 } else { -1.0 };
                let mut o = inside;
                o[axis] = if dir[axis] > 0.0 {
                    b.min[axis] - 1.0
                } else {
                    b.max[axis] + 1.0
                };
                Ray::new(o, dir, 0.0, f32::INFINITY)
            }
        };
        rays.push(ray);
    }
    rays
}

fn check_accel<A: Intersector, T: TriangleTest>(
    name: &str,
    accel: &A,
    mesh: &TriangleMesh,
    rays: &[Ray],
) {
    let brute = Brute::<T>::new(mesh);
    let mut bad = 0;
    for (i, r) in rays.iter().enumerate() {
        let want = brute.first_hit(r);
        let got = accel.first_hit(r);
        if !agree(&want, &got) {
            bad += 1;
            if bad < 5 {
                eprintln!(
                    "{name}/{}: ray {i} {r:?}: brute {want:?}, got {got:?}",
                    T::NAME
                );
            }
        }
        let occ = accel.any_hit(r);
        // The any-hit answer must equal whether the oracle finds any hit.
        if occ != want.is_hit() {
            bad += 1;
            if bad < 5 {
                eprintln!(
                    "{name}/{} any-hit: ray {i}: brute {}, got {occ}",
                    T::NAME,
                    want.is_hit()
                );
            }
        }
    }
    assert_eq!(
        bad,
        0,
        "{name}/{}: {bad} of {} rays disagree with brute force",
        T::NAME,
        rays.len()
    );
}

fn check_mesh_with<T: TriangleTest>(label: &str, mesh: &TriangleMesh, rays: &[Ray]) {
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
            check_accel::<_, T>(&format!("{name} bvh2"), &b2.tracer::<T>(mesh), mesh, rays);
            check_accel::<_, T>(&format!("{name} bvh4"), &b4, mesh, rays);
            let b8 = Bvh8::<T>::from_bvh2(&b2, mesh);
            validate_bvh4(&b8, mesh).unwrap_or_else(|e| panic!("{label} {alg:?} bvh8: {e}"));
            check_accel::<_, T>(&format!("{name} bvh8"), &b8, mesh, rays);
        }
    }
}

fn check_mesh(label: &str, mesh: &TriangleMesh, n: usize) {
    let rays = test_rays(mesh, n, 0x5eed ^ mesh.len() as u64);
    check_mesh_with::<Fast>(label, mesh, &rays);
    check_mesh_with::<Watertight>(label, mesh, &rays);
}

#[test]
fn icosphere() {
    check_mesh("icosphere", &procedural::icosphere(3, 1.0), 2000);
}

#[test]
fn triangle_soup() {
    check_mesh("soup", &procedural::triangle_soup(3000, 7), 2000);
}

#[test]
fn terrain() {
    check_mesh("terrain", &procedural::terrain(40, 3), 2000);
}

#[test]
fn degenerate_and_duplicate_triangles() {
    check_mesh("degenerate", &procedural::degenerate_mix(11), 2000);
}

#[test]
fn axis_aligned_quads_with_signed_zero_rays() {
    let mesh = procedural::quad_grid(12);
    check_mesh("quads", &mesh, 2000);
    // Rays exactly along the grid lines, with +0 and -0 components.
    let mut rays = Vec::new();
    for i in 0..=12 {
        for z in [0.0f32, -0.0] {
            let x = i as f32 * 0.5;
            rays.push(Ray::new(
                Vec3::new(x, x, 5.0),
                Vec3::new(z, z, -1.0),
                0.0,
                f32::INFINITY,
            ));
            rays.push(Ray::new(
                Vec3::new(x, -5.0, x),
                Vec3::new(z, 1.0, z),
                0.0,
                f32::INFINITY,
            ));
            rays.push(Ray::new(
                Vec3::new(5.0, x, x),
                Vec3::new(-1.0, z, z),
                0.0,
                f32::INFINITY,
            ));
        }
    }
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
}

#[test]
fn invalid_rays_miss() {
    let mesh = procedural::icosphere(2, 1.0);
    let b4 = Bvh4::<Fast>::build(&mesh, &BuildOptions::default()).unwrap();
    let nan = f32::NAN;
    let inf = f32::INFINITY;
    for r in [
        Ray::new(Vec3::new(nan, 0.0, 0.0), Vec3::X, 0.0, inf),
        Ray::new(
            Vec3::new(-5.0, 0.0, 0.0),
            Vec3::new(nan, 0.0, 0.0),
            0.0,
            inf,
        ),
        Ray::new(Vec3::new(-5.0, 0.0, 0.0), Vec3::ZERO, 0.0, inf),
        Ray::new(Vec3::new(-inf, 0.0, 0.0), Vec3::X, 0.0, inf),
        Ray::new(
            Vec3::new(-5.0, 0.0, 0.0),
            Vec3::new(inf, 0.0, 0.0),
            0.0,
            inf,
        ),
        Ray::new(Vec3::new(-5.0, 0.0, 0.0), Vec3::X, nan, inf),
        Ray::new(Vec3::new(-5.0, 0.0, 0.0), Vec3::X, 3.0, 2.0),
    ] {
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
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../shared/meshes/stanford-bunny.obj"
    );
    if !std::path::Path::new(path).exists() {
        eprintln!("skipping: {path} not found (../shared is absent)");
        return;
    }
    use strahl::accel::registry::{AccelKind, Engine, TriKind};
    let spec = strahl::measure::bench::load_mesh(path).unwrap();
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
        check_accel::<_, Fast>(&format!("bunny {name} bvh4"), &b4f, mesh, &rays);
        check_accel::<_, Watertight>(&format!("bunny {name} bvh4"), &b4w, mesh, &rays);
        check_accel::<_, Watertight>(
            &format!("bunny {name} bvh2"),
            &b2.tracer::<Watertight>(mesh),
            mesh,
            &rays,
        );
    }
}
