//! Helpers shared by the integration tests (the one test binary, tests/suite,
//! declares this module once; each test module uses what it needs): the ray generators,
//! the oracles and the agreement rules, ../shared data with visible skips,
//! the fixed property-test configuration, and the robustness harness of
//! tests/suite/edges.rs and tests/suite/watertight.rs ([`robust`]).

#![allow(dead_code)]

pub mod robust;

use glam::Vec3;
use std::io::Write;
use std::path::PathBuf;
use strahl::geometry::{TriangleMesh, TriangleTest};
use strahl::math::rng::SplitMix64;
use strahl::math::{Hit, Ray};
use strahl::trace::Intersector;
use strahl::trace::brute::Brute;

// ------------------------------------------------------------ agreement

/// The protocol's agreement rule: both miss, or both hit the same triangle
/// or at `t` within `1e-4 · max(|t|, 1)`.
pub fn agree(a: &Hit, b: &Hit) -> bool {
    (!a.is_hit() && !b.is_hit())
        || (a.is_hit()
            && b.is_hit()
            && (a.prim == b.prim || (a.t - b.t).abs() <= 1e-4 * a.t.abs().max(1.0)))
}

/// Bit for bit: `t`, triangle, `u`, `v`.
pub fn same(a: &Hit, b: &Hit) -> bool {
    a.prim == b.prim
        && a.t.to_bits() == b.t.to_bits()
        && a.u.to_bits() == b.u.to_bits()
        && a.v.to_bits() == b.v.to_bits()
}

/// The value the packet kernels must leave in masked lanes.
pub const SENTINEL: Hit = Hit {
    t: -7.0,
    prim: 12345,
    u: 0.5,
    v: 0.5,
};

// ------------------------------------------------------------ oracles

/// The oracle's answers (brute force), computed once per mesh, test and
/// ray set.
pub struct Want {
    pub hits: Vec<Hit>,
    pub occl: Vec<bool>,
}

/// The brute-force answers for `rays` with triangle test `T`.
///
/// The any-hit answer is whether the closest hit exists (the same test over
/// the same triangles and interval: by definition), so the brute force runs
/// once per ray; its own any-hit kernel is held to that on every 16th ray.
/// The rays are split over rayon's pool: the oracle is most of the suite's
/// time, and its longest cases would otherwise end the run on one core.
pub fn oracle<T: TriangleTest>(mesh: &TriangleMesh, rays: &[Ray]) -> Want {
    use rayon::prelude::*;
    let brute = Brute::<T>::new(mesh);
    let hits: Vec<Hit> = rays.par_iter().map(|r| brute.first_hit(r)).collect();
    let occl: Vec<bool> = hits.iter().map(Hit::is_hit).collect();
    rays.par_iter()
        .zip(&occl)
        .enumerate()
        .step_by(16)
        .for_each(|(i, (r, &o))| {
            assert_eq!(
                brute.any_hit(r),
                o,
                "brute force any-hit against closest: ray {i} {r:?}"
            );
        });
    Want { hits, occl }
}

/// `accel` agrees with the oracle on every ray: the closest hit by
/// [`agree`], the any-hit answer exactly. Panics with the count and the
/// first disagreements on stderr.
pub fn check_against<A: Intersector>(name: &str, accel: &A, rays: &[Ray], want: &Want) {
    let mut bad = 0;
    for (i, r) in rays.iter().enumerate() {
        let got = accel.first_hit(r);
        if !agree(&want.hits[i], &got) {
            bad += 1;
            if bad < 5 {
                eprintln!(
                    "{name}: ray {i} {r:?}: brute {:?}, got {got:?}",
                    want.hits[i]
                );
            }
        }
        let occ = accel.any_hit(r);
        // The any-hit answer must equal whether the oracle finds any hit.
        if occ != want.occl[i] {
            bad += 1;
            if bad < 5 {
                eprintln!(
                    "{name} any-hit: ray {i} {r:?}: brute {}, got {occ}",
                    want.occl[i]
                );
            }
        }
    }
    assert_eq!(
        bad,
        0,
        "{name}: {bad} of {} rays disagree with brute force",
        rays.len()
    );
}

// ------------------------------------------------------------ rays

/// Rays of several kinds around a mesh: from outside toward the centre,
/// random inside the box, short segments, and axis-parallel ones with +0 and
/// -0 components.
pub fn test_rays(mesh: &TriangleMesh, n: usize, seed: u64) -> Vec<Ray> {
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

/// Rays for the packet kernels: coherent ones (a small camera), incoherent
/// ones, short segments, and bad ones (NaN, zero and infinite directions,
/// an empty interval) mixed in.
pub fn packet_rays(mesh: &TriangleMesh, n: usize, seed: u64) -> Vec<Ray> {
    let b = mesh.bounds();
    let c = b.center();
    let d = b.extent().length();
    let mut rng = SplitMix64::new(seed);
    let eye = c + Vec3::new(0.3, 0.4, 1.0) * d;
    (0..n)
        .map(|i| match i % 5 {
            0 | 1 => {
                let target = c + Vec3::new(rng.range(-0.5, 0.5), rng.range(-0.5, 0.5), 0.0) * d;
                Ray::new(eye, (target - eye).normalize(), 0.0, f32::INFINITY)
            }
            2 => Ray::new(
                rng.point_in(b.min, b.max),
                rng.unit_vector(),
                0.0,
                f32::INFINITY,
            ),
            3 => Ray::new(rng.point_in(b.min, b.max), rng.unit_vector() * d, 1e-3, 0.5),
            _ => match (i / 5) % 9 {
                0 => Ray::new(Vec3::new(f32::NAN, 0.0, 0.0), Vec3::X, 0.0, f32::INFINITY),
                1 => Ray::new(eye, Vec3::ZERO, 0.0, f32::INFINITY),
                2 => Ray::new(eye, Vec3::new(f32::INFINITY, 0.0, 0.0), 0.0, f32::INFINITY),
                3 => Ray::new(eye, (c - eye).normalize(), 2.0 * d, d),
                4 => Ray::new(
                    Vec3::new(c.x, c.y, b.max.z + 1.0),
                    Vec3::new(0.0, -0.0, -1.0),
                    0.0,
                    f32::INFINITY,
                ),
                _ => Ray::new(eye, (c - eye).normalize(), 0.0, f32::INFINITY),
            },
        })
        .collect()
}

// ------------------------------------------------------------ ../shared

/// The name of the running test (libtest names each test's thread after
/// it), `suite::test`.
fn test_name(suite: &str) -> String {
    let t = std::thread::current();
    match t.name() {
        Some(n) if n != "main" => format!("{suite}::{n}"),
        _ => suite.to_string(),
    }
}

/// Append `line` to the file named by `STRAHL_SKIP_LOG`, where it is set.
fn log_line(line: &str) {
    if let Some(path) = std::env::var_os("STRAHL_SKIP_LOG") {
        let f = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(&path);
        match f {
            // one write of the whole line: lines of tests running side by
            // side do not interleave
            Ok(mut f) => {
                let _ = f.write_all(format!("{line}\n").as_bytes());
            }
            Err(e) => eprintln!("STRAHL_SKIP_LOG {}: {e}", PathBuf::from(path).display()),
        }
    }
}

/// A test that cannot run here (its data is absent): say so on stderr and
/// append `SKIP <suite>::<test>: <reason>` to `$STRAHL_SKIP_LOG`, so that CI
/// can list what did not run. The caller returns after it.
pub fn skip(suite: &str, reason: &str) {
    let name = test_name(suite);
    eprintln!("SKIP {name}: {reason}");
    log_line(&format!("SKIP {name}: {reason}"));
}

/// A data-dependent test that did run: `RAN <suite>::<test>` in
/// `$STRAHL_SKIP_LOG` (and on stderr).
pub fn ran(suite: &str) {
    let name = test_name(suite);
    eprintln!("RAN {name}");
    log_line(&format!("RAN {name}"));
}

/// The path of `rel` under ../shared (next to the repository).
pub fn shared_path(rel: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../shared")
        .join(rel)
}

/// `rel` under ../shared where it exists; otherwise the test is skipped
/// visibly ([`skip`]) and `None` returned.
pub fn shared_file(suite: &str, rel: &str) -> Option<PathBuf> {
    let p = shared_path(rel);
    if p.exists() {
        Some(p)
    } else {
        skip(
            suite,
            &format!("{} not found (../shared is absent)", p.display()),
        );
        None
    }
}

/// The Stanford bunny of ../shared/meshes with its view, or a visible skip.
pub fn bunny(suite: &str) -> Option<strahl::measure::mesh::MeshSpec> {
    let p = shared_file(suite, "meshes/stanford-bunny.obj")?;
    Some(strahl::measure::mesh::load_mesh(p.to_str().unwrap()).unwrap())
}

// ------------------------------------------------------------ proptest

/// The property tests' configuration: `cases` cases from a fixed seed (a
/// failure reproduces run after run), failures persisted next to the test's
/// source under proptest-regressions/ and replayed first.
pub fn proptest_config(cases: u32) -> proptest::test_runner::Config {
    use proptest::test_runner::{Config, FileFailurePersistence, RngSeed};
    Config {
        cases,
        rng_seed: RngSeed::Fixed(0x5714_4c00),
        failure_persistence: Some(Box::new(FileFailurePersistence::WithSource(
            "proptest-regressions",
        ))),
        ..Config::default()
    }
}

/// Rays exactly along the lines of `procedural::quad_grid(n)` (spacing 0.5),
/// along each axis, with +0 and -0 in the other components.
pub fn grid_line_rays(n: usize) -> Vec<Ray> {
    let mut rays = Vec::new();
    for i in 0..=n {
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
    rays
}

/// One packet's answers against the single-ray kernel's: lanes past the
/// chunk or with an invalid ray are untouched ([`SENTINEL`]), the others
/// are `single[first + l]` bit for bit (closest, `h`) and its any-hit
/// answer `occl[first + l]` (`o`). `what` names the case in a failure.
pub fn check_lanes(
    what: &str,
    chunk: &[Ray],
    first: usize,
    (h, o): (&[Hit], &[Hit]),
    (single, occl): (&[Hit], &[bool]),
) {
    assert_eq!(h.len(), o.len());
    for l in 0..h.len() {
        let i = first + l;
        if l >= chunk.len() || !chunk[l].is_valid() {
            assert!(
                same(&h[l], &SENTINEL),
                "{what}: masked lane {l} was written"
            );
            assert!(
                same(&o[l], &SENTINEL),
                "{what}: masked lane {l} was written (any-hit)"
            );
            continue;
        }
        assert!(
            same(&h[l], &single[i]),
            "{what}: ray {i} {:?}: packet {:?}, single {:?}",
            chunk[l],
            h[l],
            single[i]
        );
        assert_eq!(o[l].is_hit(), occl[i], "{what}: any-hit ray {i}");
    }
}

/// Rays that every kernel must miss: a NaN origin or direction, a zero
/// direction, an infinite origin or direction, a NaN `tmin`, an empty
/// interval.
pub fn invalid_rays() -> [Ray; 7] {
    let (nan, inf) = (f32::NAN, f32::INFINITY);
    let o = Vec3::new(-5.0, 0.0, 0.0);
    [
        Ray::new(Vec3::new(nan, 0.0, 0.0), Vec3::X, 0.0, inf),
        Ray::new(o, Vec3::new(nan, 0.0, 0.0), 0.0, inf),
        Ray::new(o, Vec3::ZERO, 0.0, inf),
        Ray::new(Vec3::new(-inf, 0.0, 0.0), Vec3::X, 0.0, inf),
        Ray::new(o, Vec3::new(inf, 0.0, 0.0), 0.0, inf),
        Ray::new(o, Vec3::X, nan, inf),
        Ray::new(o, Vec3::X, 3.0, 2.0),
    ]
}

/// The procedural meshes every structure suite checks, as one `#[test]`
/// each calling `$check(label, &mesh, rays)`: an icosphere, a triangle
/// soup, a terrain, and degenerate and duplicate triangles.
#[macro_export]
macro_rules! procedural_mesh_cases {
    ($check:ident) => {
        #[test]
        fn icosphere() {
            $check(
                "icosphere",
                &strahl::geometry::procedural::icosphere(3, 1.0),
                2000,
            );
        }

        #[test]
        fn triangle_soup() {
            $check(
                "soup",
                &strahl::geometry::procedural::triangle_soup(3000, 7),
                2000,
            );
        }

        #[test]
        fn terrain() {
            $check(
                "terrain",
                &strahl::geometry::procedural::terrain(40, 3),
                2000,
            );
        }

        #[test]
        fn degenerate_and_duplicate_triangles() {
            $check(
                "degenerate",
                &strahl::geometry::procedural::degenerate_mix(11),
                2000,
            );
        }
    };
}
