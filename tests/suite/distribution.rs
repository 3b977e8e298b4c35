//! Distribution ray tracing: the samplers, the filters, adaptive sampling,
//! and each effect against its closed form (issue 7).
//!
//! - jitter puts exactly one sample in each cell; Poisson disk keeps its
//!   minimum distance; every sampler is deterministic for a seed;
//! - on a scene with an edge the error falls with spp for every sampler,
//!   faster for jitter than for random; adaptive sampling reaches the
//!   error of uniform sampling with fewer rays;
//! - soft shadows: the penumbra of a rectangle light on a plane against
//!   its closed form; motion blur: the coverage of a moving sphere against
//!   the expected fraction of the shutter interval; depth of field: the
//!   circle of confusion of a point off the plane in focus;
//! - scenes without area lights, motion or a lens render bitwise the same
//!   through the distribution path as through the Whitted path.

use glam::{Vec2, Vec3};
use std::path::Path;
use strahl::render::camera::Camera;
use strahl::render::filter::{Filter, FilterKind};
use strahl::render::integrator::whitted::glossy;
use strahl::render::sampling::{Interpolation, Sampler, SamplerKind, dim, toroidal_distance};
use strahl::render::{self, Film, RenderOptions};
use strahl::scene::{self, Scene};
use strahl::trace::driver::with_threads;

fn parse(text: &str) -> Scene {
    scene::parse(text, Path::new("test.toml")).expect("scene")
}

fn root() -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).to_path_buf()
}

fn render(scene: &Scene, opts: &RenderOptions) -> (Film, u64) {
    let out = render::render(scene, opts, &|_| {}, &|_| {}).expect("render");
    (out.film, out.stats.rays.total())
}

fn rmse(a: &Film, b: &Film) -> f64 {
    assert_eq!((a.width, a.height), (b.width, b.height));
    let mut s = 0.0;
    for (p, q) in a.pixels.iter().zip(&b.pixels) {
        let d = (*p - *q).as_dvec3();
        s += d.length_squared();
    }
    (s / (a.pixels.len() * 3) as f64).sqrt()
}

const SAMPLERS: [SamplerKind; 6] = [
    SamplerKind::Grid,
    SamplerKind::Random,
    SamplerKind::Poisson,
    SamplerKind::Jitter,
    SamplerKind::Hammersley,
    SamplerKind::Sobol,
];

// ------------------------------------------------------------------ samplers

#[test]
fn jitter_puts_one_sample_in_each_cell() {
    for spp in [1u32, 4, 12, 16, 64, 7] {
        let s = Sampler::new(SamplerKind::Jitter, spp, 3).unwrap();
        assert_eq!(s.nx * s.ny, spp);
        for (px, py) in [(0, 0), (5, 9), (511, 511)] {
            for d in [dim::PIXEL, dim::LENS, dim::bounce(0, dim::LIGHT)] {
                let mut count = vec![0u32; spp as usize];
                for i in 0..spp {
                    let p = s.get(px, py, i, d);
                    assert!(p.x >= 0.0 && p.x < 1.0 && p.y >= 0.0 && p.y < 1.0, "{p}");
                    let cx = (p.x * s.nx as f32) as u32;
                    let cy = (p.y * s.ny as f32) as u32;
                    count[(cy * s.nx + cx) as usize] += 1;
                }
                assert!(
                    count.iter().all(|&c| c == 1),
                    "spp {spp} dim {d}: cells {count:?}"
                );
                // Stratified in 1D too.
                let mut c1 = vec![0u32; spp as usize];
                for i in 0..spp {
                    c1[(s.get1(px, py, i, dim::TIME) * spp as f32) as usize] += 1;
                }
                assert!(c1.iter().all(|&c| c == 1), "1D strata {c1:?}");
            }
        }
    }
}

#[test]
fn grid_is_regular() {
    let s = Sampler::new(SamplerKind::Grid, 16, 0).unwrap();
    let mut pts: Vec<Vec2> = (0..16).map(|i| s.get(3, 4, i, dim::PIXEL)).collect();
    pts.sort_by(|a, b| (a.y, a.x).partial_cmp(&(b.y, b.x)).unwrap());
    for (k, p) in pts.iter().enumerate() {
        let want = Vec2::new((k % 4) as f32 * 0.25 + 0.125, (k / 4) as f32 * 0.25 + 0.125);
        assert!((*p - want).length() < 1e-6, "{p} != {want}");
    }
}

#[test]
fn poisson_disk_keeps_its_minimum_distance() {
    for spp in [2u32, 16, 64, 256] {
        let s = Sampler::new(SamplerKind::Poisson, spp, 11).unwrap();
        let hex = (2.0 / (3f32.sqrt() * spp as f32)).sqrt();
        assert!(
            s.poisson_radius >= 0.45 * hex,
            "spp {spp}: radius {} vs hexagonal {hex}",
            s.poisson_radius
        );
        let mut min = f32::INFINITY;
        for (px, py) in [(0, 0), (17, 3), (100, 200), (7, 7)] {
            for d in [dim::PIXEL, dim::LENS] {
                let pts: Vec<Vec2> = (0..spp).map(|i| s.get(px, py, i, d)).collect();
                for i in 0..pts.len() {
                    assert!(pts[i].x >= 0.0 && pts[i].x < 1.0 && pts[i].y >= 0.0 && pts[i].y < 1.0);
                    for j in 0..i {
                        let e = (pts[i] - pts[j]).length();
                        let t = toroidal_distance(pts[i], pts[j]);
                        // Shifting wraps points around; in the pixel they are
                        // at least as far apart as on the torus.
                        assert!(e >= t * 0.9999);
                        min = min.min(t);
                    }
                }
            }
        }
        assert!(
            min >= s.poisson_radius * 0.9999,
            "spp {spp}: two samples {min} apart, radius {}",
            s.poisson_radius
        );
        eprintln!(
            "poisson spp {spp}: radius {:.4} = {:.2} of hexagonal packing, closest pair {min:.4}",
            s.poisson_radius,
            s.poisson_radius / hex
        );
    }
}

#[test]
fn random_samples_clump_where_poisson_ones_do_not() {
    // The lecture: random "tends to clump", Poisson "without clumping".
    let n = 64;
    let closest = |k: SamplerKind| {
        let s = Sampler::new(k, n, 5).unwrap();
        let mut m = f32::INFINITY;
        for px in 0..32 {
            let pts: Vec<Vec2> = (0..n).map(|i| s.get(px, 0, i, dim::PIXEL)).collect();
            for i in 0..pts.len() {
                for j in 0..i {
                    m = m.min((pts[i] - pts[j]).length());
                }
            }
        }
        m
    };
    let (r, p) = (closest(SamplerKind::Random), closest(SamplerKind::Poisson));
    assert!(r < 0.2 * p, "random closest pair {r}, poisson {p}");
}

#[test]
fn every_sampler_is_deterministic_for_a_seed() {
    for k in SAMPLERS.into_iter().chain([SamplerKind::Adaptive]) {
        let a = Sampler::new(k, 16, 42).unwrap();
        let b = Sampler::new(k, 16, 42).unwrap();
        let c = Sampler::new(k, 16, 43).unwrap();
        let mut differs = false;
        for i in 0..16 {
            for d in [dim::PIXEL, dim::LENS, dim::TIME, dim::bounce(2, dim::GLOSS)] {
                let (pa, pb) = (a.get(9, 4, i, d), b.get(9, 4, i, d));
                assert_eq!(
                    pa.to_array().map(f32::to_bits),
                    pb.to_array().map(f32::to_bits)
                );
                assert_eq!(a.get1(9, 4, i, d).to_bits(), b.get1(9, 4, i, d).to_bits());
                differs |= pa != c.get(9, 4, i, d);
            }
        }
        // Only the regular grid and Hammersley's pixel positions ignore the seed.
        assert!(
            differs || k == SamplerKind::Grid,
            "{k:?}: the seed changes nothing"
        );
    }
    // And a whole distribution render: same seed, same image, any thread count.
    let mut sc = scene::load(&root().join("scenes/card.toml")).unwrap();
    sc.settings.width = 48;
    sc.settings.height = 48;
    let mut o = RenderOptions::of(&sc);
    (o.width, o.height, o.spp) = (48, 48, 8);
    let one = with_threads(1, || render(&sc, &o).0).unwrap();
    let two = with_threads(2, || render(&sc, &o).0).unwrap();
    let three = with_threads(3, || render(&sc, &o).0).unwrap();
    assert!(one == two && two == three, "thread count changed the image");
    o.seed = 1;
    assert!(render(&sc, &o).0 != one, "the seed changed nothing");
}

// ---------------------------------------------------------- error and spp

/// A white box face, rotated so that its edges cross the pixels obliquely,
/// on black: each pixel's value is the share of it that the face covers.
const EDGE: &str = include_str!("../data/scenes/distribution-edge.toml");

fn edge_reference(sc: &Scene) -> Film {
    let mut o = RenderOptions::of(sc);
    o.sampler = SamplerKind::Jitter;
    o.spp = 4096;
    o.seed = 999;
    render(sc, &o).0
}

#[test]
fn error_falls_with_spp_faster_for_jitter_than_for_random() {
    let sc = parse(EDGE);
    let reference = edge_reference(&sc);
    let mut slope = std::collections::BTreeMap::new();
    for k in SAMPLERS {
        let mut errs = Vec::new();
        for spp in [4u32, 16, 64] {
            let mut o = RenderOptions::of(&sc);
            o.sampler = k;
            o.spp = spp;
            o.seed = 7;
            errs.push(rmse(&render(&sc, &o).0, &reference));
        }
        eprintln!("{k:?}: RMSE at 4, 16, 64 spp: {errs:.5?}");
        assert!(
            errs[0] > errs[1] && errs[1] > errs[2],
            "{k:?}: error does not fall with spp: {errs:?}"
        );
        // log-log slope against spp over the series
        slope.insert(k.name(), (errs[2] / errs[0]).ln() / 16f64.ln());
    }
    eprintln!("slopes of log RMSE against log spp: {slope:.3?}");
    for fast in ["jitter", "sobol"] {
        assert!(
            slope[fast] < slope["random"] - 0.1,
            "{fast} {} is not faster than random {}",
            slope[fast],
            slope["random"]
        );
    }
    assert!(
        slope["random"] < -0.35 && slope["random"] > -0.65,
        "random should fall as n^-1/2"
    );
}

/// A diffuse sphere on a floor under a point light: smooth shading, a
/// silhouette and a hard shadow edge.
const SHADED: &str = include_str!("../data/scenes/distribution-shaded.toml");

#[test]
fn adaptive_sampling_saves_rays_at_equal_error() {
    for (name, text) in [("edge", EDGE), ("shaded", SHADED)] {
        let sc = parse(text);
        let reference = edge_reference(&sc);
        let mut jitter = Vec::new();
        for spp in [1u32, 4, 16, 64] {
            let mut o = RenderOptions::of(&sc);
            o.sampler = SamplerKind::Jitter;
            o.spp = spp;
            let (f, rays) = render(&sc, &o);
            jitter.push((rays, rmse(&f, &reference)));
        }
        eprintln!("{name}: uniform jitter (rays, RMSE) at 1, 4, 16, 64 spp: {jitter:.5?}");
        for interpolation in [Interpolation::Bilinear, Interpolation::Constant] {
            let mut prev = (u64::MAX, f64::INFINITY);
            for threshold in [0.2f32, 0.05, 0.01] {
                let mut o = RenderOptions::of(&sc);
                o.sampler = SamplerKind::Adaptive;
                o.adaptive.threshold = threshold;
                o.adaptive.finer = 3;
                o.adaptive.interpolation = interpolation;
                let (f, rays) = render(&sc, &o);
                let e = rmse(&f, &reference);
                // The uniform render that reaches no smaller error with the most rays.
                let uniform = jitter.iter().filter(|j| j.1 >= e).map(|j| j.0).max();
                eprintln!(
                    "{name}: adaptive {interpolation:?} threshold {threshold}: {rays} rays \
                     ({:.2} per pixel), RMSE {e:.5}; uniform at no smaller error: {uniform:?} rays",
                    rays as f64 / (48.0 * 48.0)
                );
                assert!(e <= prev.1 * 1.05, "a lower threshold gave a larger error");
                assert!(
                    rays >= prev.0 || prev.0 == u64::MAX,
                    "a lower threshold traced fewer rays"
                );
                prev = (rays, e);
                if threshold == 0.01 {
                    let u = uniform.expect("adaptive beats a uniform render here");
                    assert!(
                        rays < u,
                        "{rays} adaptive rays, {u} uniform at no smaller error"
                    );
                }
            }
        }
    }
    // On the shaded scene the threshold matters: smooth shading refines
    // only where the interpolation misses by more than it.
    let sc = parse(SHADED);
    let rays_at = |threshold: f32| {
        let mut o = RenderOptions::of(&sc);
        o.sampler = SamplerKind::Adaptive;
        o.adaptive.threshold = threshold;
        render(&sc, &o).1
    };
    assert!(rays_at(0.2) < rays_at(0.002));
}

#[test]
fn adaptive_sampling_is_exact_on_flat_regions_and_refines_edges() {
    let sc = parse(EDGE);
    let mut o = RenderOptions::of(&sc);
    o.sampler = SamplerKind::Adaptive;
    o.adaptive.threshold = 0.01;
    o.adaptive.start = 8;
    o.adaptive.finer = 0;
    let (f, rays) = render(&sc, &o);
    // Deep inside the face and far outside it: exactly 1 and 0.
    assert_eq!(f.get(24, 24), Vec3::ONE);
    assert_eq!(f.get(0, 0), Vec3::ZERO);
    // Coarse cells over flat areas: far fewer than one ray per pixel.
    assert!(rays < 48 * 48, "{rays} rays");
}

// ------------------------------------------------------------------- filters

#[test]
fn filters_are_normalised_and_smooth() {
    let flat = parse(
        r#"
[render]
width = 40
height = 24
[camera]
eye = [0, 0, 0]
direction = [0, 0, -1]
[background]
color = [0.25, 0.5, 0.75]
"#,
    );
    let edge = parse(EDGE);
    let reference = edge_reference(&edge);
    for kind in [FilterKind::Box, FilterKind::Tent, FilterKind::Gaussian] {
        for radius in [None, Some(2.0)] {
            let mut o = RenderOptions::of(&flat);
            o.sampler = SamplerKind::Jitter;
            o.spp = 4;
            o.filter = Filter::new(kind, radius).unwrap();
            let (f, _) = render(&flat, &o);
            for p in &f.pixels {
                assert!(
                    (*p - Vec3::new(0.25, 0.5, 0.75)).abs().max_element() < 1e-6,
                    "{kind:?} {radius:?}: {p}"
                );
            }
        }
        // On the edge a wider filter blurs: farther from the box-filtered
        // reference, but never outside [0, 1].
        let mut o = RenderOptions::of(&edge);
        o.sampler = SamplerKind::Jitter;
        o.spp = 64;
        o.filter = Filter::new(kind, None).unwrap();
        let (f, _) = render(&edge, &o);
        assert!(
            f.pixels
                .iter()
                .all(|p| p.min_element() >= 0.0 && p.max_element() <= 1.0 + 1e-6)
        );
        let e = rmse(&f, &reference);
        eprintln!("{kind:?}: RMSE against the box reference {e:.4}");
        if kind == FilterKind::Box {
            assert!(e < 0.01);
        } else {
            assert!(e > 0.01, "{kind:?} does not blur");
        }
    }
}

// ------------------------------------------------------------ soft shadows

#[test]
fn penumbra_of_a_rectangle_light_matches_its_closed_form() {
    // A white floor z = 0 lit by the square light [-1, 1]² at z = 10 (no
    // falloff); an opaque sheet at z = 5 covers x < 0. From the floor
    // point (x, y, 0) the sheet hides the light points with
    // (x + lx) / 2 < 0: the visible part of the light is lx > -x, and
    // E(x, y) = mean over the visible light points of cos = 10 / dist
    // (the Lambert factor; the light's colour 1 per sample).
    let sc = parse(
        r#"
[render]
width = 64
height = 16
spp = 256
sampler = "jitter"
ambient = 0
[camera]
eye = [0, 0, 2]
direction = [0, 0, -1]
up = [0, 1, 0]
fov = 28
[[lights]]
type = "rect"
position = [-1, -1, 10]
edges = [[2, 0, 0], [0, 2, 0]]
color = 1
falloff = "none"
[materials.white]
diffuse = 1
[materials.black]
[[shapes]]
type = "plane"
normal = [0, 0, 1]
material = "white"
[[shapes]]
type = "box"
min = [-100, -100, 5]
max = [0, 100, 5.01]
material = "black"
"#,
    );
    let o = RenderOptions::of(&sc);
    let (f, _) = render(&sc, &o);
    let cam = Camera::new(&sc.camera, o.width, o.height);
    // The closed form by quadrature over the visible part of the light.
    let expected = |x: f32, y: f32| -> f64 {
        let n = 400;
        let mut sum = 0.0;
        for i in 0..n {
            for j in 0..n {
                let lx = -1.0 + 2.0 * (i as f64 + 0.5) / n as f64;
                let ly = -1.0 + 2.0 * (j as f64 + 0.5) / n as f64;
                if lx > -x as f64 {
                    let d = ((lx - x as f64).powi(2) + (ly - y as f64).powi(2) + 100.0).sqrt();
                    sum += 10.0 / d;
                }
            }
        }
        sum / (n * n) as f64
    };
    let (mut max_err, mut penumbra_px) = (0f64, 0);
    for px in 0..o.width {
        let py = o.height / 2;
        let r = cam.ray(px as f32 + 0.5, py as f32 + 0.5, Vec2::ZERO);
        let t = -r.org.z / r.dir.z;
        let p = r.at(t);
        let want = expected(p.x, p.y);
        let got = f.get(px, py).x as f64;
        if want > 0.02 && want < 0.95 {
            penumbra_px += 1;
        }
        max_err = max_err.max((got - want).abs());
        assert!(
            (got - want).abs() < 0.03,
            "floor x = {:.3}: rendered {got:.4}, closed form {want:.4}",
            p.x
        );
    }
    eprintln!("penumbra: {penumbra_px} pixels, largest error {max_err:.4}");
    assert!(penumbra_px > 20, "the penumbra should span the view");
}

// ------------------------------------------------------------ motion blur

#[test]
fn a_moving_sphere_covers_the_expected_fraction_of_the_shutter() {
    // A white sphere of radius 1 moving by (2, 0, 0) over the shutter
    // [0, 1], seen from far away: a pixel is covered for the share of the
    // interval in which the sphere's centre is within 1 of its ray.
    let sc = parse(
        r#"
[render]
width = 64
height = 32
spp = 256
sampler = "jitter"
ambient = 1
[camera]
eye = [1, 0, 100]
look_at = [1, 0, 0]
fov = 2.6
shutter = [0, 1]
[materials.white]
ambient = 1
[[shapes]]
type = "sphere"
center = [0, 0, 0]
radius = 1
velocity = [2, 0, 0]
material = "white"
"#,
    );
    assert!(sc.features.motion && sc.moving_spheres.len() == 1);
    let o = RenderOptions::of(&sc);
    let (f, _) = render(&sc, &o);
    let cam = Camera::new(&sc.camera, o.width, o.height);
    let (mut sum_err, mut n, mut max_err) = (0f64, 0, 0f64);
    for py in 0..o.height {
        for px in 0..o.width {
            let r = cam.ray(px as f32 + 0.5, py as f32 + 0.5, Vec2::ZERO);
            let (o3, d) = (r.org.as_dvec3(), r.dir.as_dvec3());
            // |c(t) - line|² = |w + v t|² - ((w + v t)·d)² with w = c0 - o
            let (w, v) = (-o3, glam::DVec3::new(2.0, 0.0, 0.0));
            let (wp, vp) = (w - d * w.dot(d), v - d * v.dot(d));
            let (a, b, c) = (vp.dot(vp), 2.0 * wp.dot(vp), wp.dot(wp) - 1.0);
            let disc = b * b - 4.0 * a * c;
            let want = if disc <= 0.0 {
                0.0
            } else {
                let (t0, t1) = (
                    (-b - disc.sqrt()) / (2.0 * a),
                    (-b + disc.sqrt()) / (2.0 * a),
                );
                (t1.min(1.0) - t0.max(0.0)).max(0.0)
            };
            // Leave out the pixels on the swept silhouette's top and bottom,
            // where coverage changes steeply within the pixel.
            let y_line = (w + v * 0.5 - d * (w + v * 0.5).dot(d)).y.abs();
            if (y_line - 1.0).abs() < 0.12 {
                continue;
            }
            let got = f.get(px, py).x as f64;
            let e = (got - want).abs();
            sum_err += e;
            n += 1;
            max_err = max_err.max(e);
        }
    }
    let mean = sum_err / n as f64;
    eprintln!("motion blur: {n} pixels, mean error {mean:.4}, largest {max_err:.4}");
    assert!(mean < 0.01 && max_err < 0.08, "mean {mean}, max {max_err}");
}

#[test]
fn a_closed_shutter_or_zero_velocity_renders_the_static_scene_bitwise() {
    let base = r#"
[render]
width = 32
height = 32
spp = 4
[camera]
eye = [0, 1, 6]
look_at = [0, 0, 0]
SHUTTER
[[lights]]
type = "point"
position = [3, 5, 4]
intensity = 30
[materials.red]
diffuse = [0.8, 0.2, 0.1]
[[shapes]]
type = "sphere"
center = [0, 0.5, 0]
radius = 1
material = "red"
VELOCITY
[[shapes]]
type = "plane"
normal = [0, 1, 0]
point = [0, -0.5, 0]
material = "red"
"#;
    let make = |sh: &str, v: &str| parse(&base.replace("SHUTTER", sh).replace("VELOCITY", v));
    let still = make("", "");
    let closed = make("shutter = [0, 0]", "velocity = [3, 0, 0]");
    let zero_v = make("shutter = [0, 1]", "velocity = [0, 0, 0]");
    assert!(!closed.features.motion && !zero_v.features.motion);
    let a = render(&still, &RenderOptions::of(&still)).0;
    assert!(a == render(&closed, &RenderOptions::of(&closed)).0);
    assert!(a == render(&zero_v, &RenderOptions::of(&zero_v)).0);
    // An open shutter with motion blurs.
    let moving = make("shutter = [0, 1]", "velocity = [1, 0, 0]");
    assert!(moving.features.motion);
    assert!(a != render(&moving, &RenderOptions::of(&moving)).0);
}

#[test]
fn moving_mesh_instances_blur_like_moving_spheres_would() {
    // A moving box mesh (rotated boxes are meshes) against its static
    // copies at the shutter's ends: the blurred image lies between.
    let dir = std::env::temp_dir().join(format!("strahl-motion-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(
        dir.join("tri.obj"),
        "v -1 -1 0\nv 1 -1 0\nv 1 1 0\nv -1 1 0\nf 1 2 3\nf 1 3 4\n",
    )
    .unwrap();
    let text = |shutter: &str, velocity: &str, translate: &str| {
        format!(
            r#"
[render]
width = 48
height = 16
spp = 64
sampler = "jitter"
ambient = 1
[camera]
eye = [0, 0, 10]
look_at = [0, 0, 0]
fov = 24
shutter = {shutter}
[materials.white]
ambient = 1
[[shapes]]
type = "mesh"
file = "tri.obj"
material = "white"
translate = {translate}
velocity = {velocity}
"#
        )
    };
    let load = |t: String| scene::parse(&t, &dir.join("s.toml")).unwrap();
    let moving = load(text("[0, 1]", "[2, 0, 0]", "[-1, 0, 0]"));
    assert!(moving.features.motion && moving.moving_meshes.len() == 1);
    let o = RenderOptions::of(&moving);
    let (f, _) = render(&moving, &o);
    // The quad spans x in [-2, 0] at t = 0 and [0, 2] at t = 1: a point at
    // x is covered while x - 2 <= 2t - 2 ... : for x in [-2, 2] the share
    // of the interval is 1 - |x| / 2.
    let cam = Camera::new(&moving.camera, o.width, o.height);
    let py = o.height / 2;
    for px in 0..o.width {
        let r = cam.ray(px as f32 + 0.5, py as f32 + 0.5, Vec2::ZERO);
        let x = r.at(-r.org.z / r.dir.z).x;
        let want = (1.0 - x.abs() / 2.0).clamp(0.0, 1.0);
        let got = f.get(px, py).x;
        assert!((got - want).abs() < 0.06, "x = {x}: {got} vs {want}");
    }
    std::fs::remove_dir_all(&dir).ok();
}

// ---------------------------------------------------------- depth of field

#[test]
fn circle_of_confusion_of_a_point_off_the_focal_plane() {
    // A small bright sphere at distance z = 10 with the focus at f = 5 and
    // a lens of radius A = 0.5: its image spreads over a disk of radius
    // A |z - f| / (z f) = 0.05 at unit distance, 11.9 pixels here. The
    // intensity-weighted second moment of a uniform disk of radius R is
    // R² / 2, and the moments of the lens disk and of the sphere's own
    // (pinhole) image add.
    let text = |aperture: f32| {
        format!(
            r#"
[render]
width = 96
height = 96
spp = 256
sampler = "jitter"
ambient = 1
[camera]
eye = [0, 0, 0]
direction = [0, 0, -1]
fov = 30
aperture = {aperture}
focus_distance = 5
[materials.light]
ambient = 1
[[shapes]]
type = "sphere"
center = [0, 0, -10]
radius = 0.1
material = "light"
"#
        )
    };
    let moment = |f: &Film| {
        let (mut w, mut mx, mut my) = (0f64, 0f64, 0f64);
        for y in 0..f.height {
            for x in 0..f.width {
                let v = f.get(x, y).x as f64;
                w += v;
                mx += v * (x as f64 + 0.5);
                my += v * (y as f64 + 0.5);
            }
        }
        let (cx, cy) = (mx / w, my / w);
        let mut m2 = 0.0;
        for y in 0..f.height {
            for x in 0..f.width {
                let v = f.get(x, y).x as f64;
                m2 += v * ((x as f64 + 0.5 - cx).powi(2) + (y as f64 + 0.5 - cy).powi(2));
            }
        }
        (w, m2 / w, cx, cy)
    };
    let pin = parse(&text(0.0));
    let lens = parse(&text(0.5));
    assert!(lens.features.depth_of_field && !pin.features.depth_of_field);
    let (w0, m0, _, _) = moment(&render(&pin, &RenderOptions::of(&pin)).0);
    let (w1, m1, cx, cy) = moment(&render(&lens, &RenderOptions::of(&lens)).0);
    let pixel = 2.0 * (15f64.to_radians()).tan() / 96.0;
    let want = 0.5 * 5.0 / (10.0 * 5.0) / pixel;
    let got = (2.0 * (m1 - m0)).sqrt();
    eprintln!(
        "circle of confusion: radius {got:.2} px, thin-lens formula {want:.2} px; energy {w1:.1} vs \
         pinhole {w0:.1}"
    );
    assert!((got - want).abs() < 0.05 * want, "{got} vs {want}");
    assert!(
        (w1 - w0).abs() < 0.05 * w0,
        "the lens should keep the energy"
    );
    assert!((cx - 48.0).abs() < 0.3 && (cy - 48.0).abs() < 0.3);
    // In focus: a point on the focal plane stays as sharp as the pinhole's.
    let focused = parse(&text(0.5).replace("focus_distance = 5", "focus_distance = 10"));
    let (_, mf, _, _) = moment(&render(&focused, &RenderOptions::of(&focused)).0);
    assert!(
        (mf - m0).abs() < 0.1 * m0 + 0.1,
        "in focus {mf} vs pinhole {m0}"
    );
}

// ------------------------------------------------------------ glossy

#[test]
fn glossy_directions_follow_the_phong_lobe() {
    // For the lobe cos^e about v_r, E[cos] = (e + 1) / (e + 2).
    let v_r = Vec3::new(0.3, 0.8, -0.2).normalize();
    for e in [1.0f32, 10.0, 100.0] {
        let s = Sampler::new(SamplerKind::Jitter, 1024, 1).unwrap();
        let mut sum = 0.0;
        for i in 0..1024 {
            let d = glossy(v_r, v_r, e, s.get(0, 0, i, dim::bounce(0, dim::GLOSS)));
            assert!((d.length() - 1.0).abs() < 1e-4);
            sum += d.dot(v_r) as f64;
        }
        let mean = sum / 1024.0;
        let want = (e as f64 + 1.0) / (e as f64 + 2.0);
        assert!(
            (mean - want).abs() < 0.01,
            "e {e}: mean cos {mean}, want {want}"
        );
    }
    // Below the surface falls back to the mirror direction.
    let ng = Vec3::Z;
    let grazing = Vec3::new(1.0, 0.0, 0.01).normalize();
    let s = Sampler::new(SamplerKind::Random, 256, 1).unwrap();
    for i in 0..256 {
        let d = glossy(grazing, ng, 1.0, s.get(0, 0, i, dim::LENS));
        assert!(d.dot(ng) > 0.0);
    }
}

#[test]
fn a_glossy_mirror_blurs_its_reflection() {
    let text = |gloss: &str| {
        format!(
            r#"
[render]
width = 48
height = 32
spp = 32
sampler = "jitter"
ambient = 1
[camera]
eye = [0, 2, 6]
look_at = [0, 0, 0]
[textures.c]
type = "checker"
size = 0.3
[materials.floor]
ambient = 1
texture = "c"
[materials.m]
mirror = 1
{gloss}
[[shapes]]
type = "plane"
normal = [0, 1, 0]
point = [0, -1, 0]
material = "floor"
[[shapes]]
type = "sphere"
center = [0, 0.3, 0]
radius = 1.2
material = "m"
"#
        )
    };
    let sharp = parse(&text(""));
    let glossy_sc = parse(&text("gloss = 4"));
    assert!(glossy_sc.features.glossy && !sharp.features.glossy);
    let a = render(&sharp, &RenderOptions::of(&sharp)).0;
    let b = render(&glossy_sc, &RenderOptions::of(&glossy_sc)).0;
    // Blurring lowers the contrast of the reflected checker.
    let var = |f: &Film| {
        let c: Vec<f64> = (10..22)
            .flat_map(|y| (16..32).map(move |x| (x, y)))
            .map(|(x, y)| f.get(x, y).x as f64)
            .collect();
        let m = c.iter().sum::<f64>() / c.len() as f64;
        c.iter().map(|v| (v - m).powi(2)).sum::<f64>() / c.len() as f64
    };
    assert!(
        var(&b) < 0.7 * var(&a),
        "glossy {} vs sharp {}",
        var(&b),
        var(&a)
    );
}

// ---------------------------------------------- the Whitted path is unchanged

#[test]
fn scenes_without_distribution_effects_render_bitwise_as_the_whitted_path() {
    let mut scenes = vec![
        scene::load(&root().join("scenes/whitted.toml")).unwrap(),
        parse(EDGE),
    ];
    // The card with a pinhole and its light's centre as a point light.
    let mut card = scene::load(&root().join("scenes/card.toml")).unwrap();
    card.camera.aperture = 0.0;
    card.lights = vec![strahl::scene::Light::Point {
        position: Vec3::new(9.5, 9.5, 16.0),
        color: Vec3::ONE,
        falloff: strahl::scene::Falloff::None,
    }];
    card.update_features();
    scenes.push(card);
    for sc in &scenes {
        assert!(!sc.features.distribution(), "{}", sc.path.display());
        for (sampler, spp) in [(SamplerKind::Hammersley, 1), (SamplerKind::Jitter, 4)] {
            let mut o = RenderOptions::of(sc);
            (o.width, o.height, o.spp, o.sampler) = (64, 64, spp, sampler);
            let whitted = render(sc, &o).0;
            let dist = render(
                sc,
                &RenderOptions {
                    general_distribution: true,
                    ..o
                },
            )
            .0;
            assert!(
                whitted == dist,
                "{}: the distribution path differs",
                sc.path.display()
            );
        }
    }
}

#[test]
fn the_full_card_renders_with_soft_shadows_and_depth_of_field() {
    let sc = scene::load(&root().join("scenes/card.toml")).unwrap();
    let f = &sc.features;
    assert!(f.area_lights && f.depth_of_field && !f.motion);
    assert_eq!(sc.settings.spp, 64);
    assert!(sc.film.wrap);
    let mut o = RenderOptions::of(&sc);
    (o.width, o.height, o.spp) = (64, 64, 16);
    let (img, rays) = render(&sc, &o);
    assert!(rays > 64 * 64 * 16);
    assert!(
        img.pixels
            .iter()
            .all(|p| p.is_finite() && p.min_element() >= 0.0)
    );
}

// ------------------------------------------- the motion layer's oracle

#[test]
fn the_motion_layer_agrees_with_brute_force_at_every_time() {
    use strahl::geometry::Watertight;
    use strahl::geometry::procedural::icosphere;
    use strahl::geometry::sphere::Sphere;
    use strahl::math::Ray;
    use strahl::math::rng::SplitMix64;
    use strahl::render::motion::MotionLayer;
    use strahl::scene::{MovingMesh, MovingSphere};
    use strahl::trace::Intersector;
    use strahl::trace::brute::Brute;

    // Two moving spheres and two moving icosphere instances, against brute
    // force on the geometry placed at each ray's time.
    let mut sc = parse(EDGE);
    sc.camera.shutter = [0.0, 2.0];
    sc.moving_spheres = vec![
        MovingSphere {
            sphere: Sphere::new(Vec3::new(-2.0, 0.0, 0.0), 0.8),
            velocity: Vec3::new(1.5, 0.2, 0.0),
            material: 0,
        },
        MovingSphere {
            sphere: Sphere::new(Vec3::new(2.0, 1.0, -1.0), 0.5),
            velocity: Vec3::new(-1.0, 0.0, 0.5),
            material: 0,
        },
    ];
    let ico = icosphere(2, 0.7);
    let offsets = [Vec3::new(0.0, -1.5, 0.0), Vec3::new(1.0, 1.5, 0.5)];
    sc.moving_meshes = offsets
        .iter()
        .map(|&o| {
            let mut m = ico.clone();
            for p in &mut m.positions {
                *p += o;
            }
            MovingMesh {
                materials: vec![0; m.len()],
                mesh: m,
                velocity: Vec3::new(0.7, -0.3, 0.2),
            }
        })
        .collect();
    sc.update_features();
    let layer = MotionLayer::build(&sc).unwrap().expect("a motion layer");
    let mut rng = SplitMix64::new(5);
    let mut u = || rng.next_f32();
    let (mut hits, mut n) = (0, 0);
    for _ in 0..4000 {
        let time = 2.0 * u();
        let org = Vec3::new(6.0 * u() - 3.0, 6.0 * u() - 3.0, 6.0);
        let target = Vec3::new(5.0 * u() - 2.5, 4.0 * u() - 2.0, 0.0);
        let ray = Ray::new(org, (target - org).normalize(), 0.0, f32::INFINITY);
        // Brute force at `time`.
        let mut best = f32::INFINITY;
        for m in &sc.moving_spheres {
            let s = Sphere::new(m.sphere.center + m.velocity * time, m.sphere.radius);
            if let Some(h) = s.intersect(&ray, best) {
                best = best.min(h.t);
            }
        }
        for m in &sc.moving_meshes {
            let mut placed = m.mesh.clone();
            for p in &mut placed.positions {
                *p += m.velocity * time;
            }
            let h = Brute::<Watertight>::new(&placed).first_hit(&ray);
            if h.is_hit() {
                best = best.min(h.t);
            }
        }
        let got = layer.trace::<false>(&ray, time, f32::INFINITY);
        let any = layer.trace::<true>(&ray, time, f32::INFINITY).is_some();
        n += 1;
        match got {
            Some(s) => {
                hits += 1;
                // Moving the ray instead of the mesh rounds differently: a few ulps.
                assert!(
                    (s.t - best).abs() <= 1e-5 * best.max(1.0),
                    "t {} vs brute force {best}",
                    s.t
                );
                assert!(any);
            }
            None => {
                assert!(best.is_infinite(), "missed a hit at {best}");
                assert!(!any);
            }
        }
        // Bounded by a static hit in front: nothing behind it.
        assert!(layer.trace::<false>(&ray, time, best * 0.5).is_none() || best.is_infinite());
    }
    assert!(hits > n / 5, "{hits} of {n} rays hit");
    // Invalid rays miss.
    for r in [
        Ray::new(Vec3::NAN, Vec3::Z, 0.0, f32::INFINITY),
        Ray::new(Vec3::ZERO, Vec3::ZERO, 0.0, f32::INFINITY),
        Ray::new(
            Vec3::ZERO,
            Vec3::new(f32::INFINITY, 0.0, 0.0),
            0.0,
            f32::INFINITY,
        ),
    ] {
        assert!(layer.trace::<false>(&r, 0.5, f32::INFINITY).is_none());
    }
}
