//! The renderer: an analytic scene against its closed form, refraction
//! through a glass slab and total internal reflection, bitwise-equal images
//! for 1 and 2 threads, golden images of every scene in scenes/ (regenerate
//! with `STRAHL_BLESS=1 cargo test --release --test render`), no acne far
//! from the origin, and clear errors for bad scene files.

use crate::common;

use glam::{DVec3, Vec3};
use std::path::{Path, PathBuf};
use strahl::cli::render::RenderArgs;
use strahl::geometry::aabox::AaBox;
use strahl::math::Ray;
use strahl::render::shading::{critical_angle, reflect, refract};
use strahl::render::{self, Film, OffsetMode, RenderOptions};
use strahl::scene::{self, Scene};
use strahl::trace::driver::with_threads;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn render_film(scene: &Scene, opts: &RenderOptions) -> Film {
    render::render(scene, opts, &|_| {}, &|_| {})
        .expect("render")
        .film
}

fn sized(scene: &Scene, w: u32, h: u32) -> RenderOptions {
    RenderOptions {
        width: w,
        height: h,
        ..RenderOptions::of(scene)
    }
}

// ---------------------------------------------------------------- analytic

/// The camera's ray through pixel centre (x, y), in f64, as the camera
/// defines it (unit direction through the image plane at unit distance).
fn pixel_dir(scene: &Scene, w: u32, h: u32, x: u32, y: u32) -> DVec3 {
    dir_at(scene, w, h, x as f64 + 0.5, y as f64 + 0.5)
}

/// The camera's pinhole ray through image point (px, py) (in pixels).
fn dir_at(scene: &Scene, w: u32, h: u32, px: f64, py: f64) -> DVec3 {
    let c = &scene.camera;
    let f = c.forward.as_dvec3();
    let right = f.cross(c.up.as_dvec3()).normalize();
    let up = right.cross(f).normalize();
    let th = (c.fov as f64 * 0.5).to_radians().tan();
    let u = (2.0 * px / w as f64 - 1.0) * th * (w as f64 / h as f64);
    let v = (1.0 - 2.0 * py / h as f64) * th;
    (f + right * u + up * v).normalize()
}

/// The entry of a unit ray into a sphere and the impact parameter.
fn sphere_hit(o: DVec3, d: DVec3, c: DVec3, r: f64) -> (Option<f64>, f64) {
    let f = o - c;
    let b = f.dot(d);
    let perp = (f - d * b).length();
    let disc = r * r - perp * perp;
    if disc < 0.0 {
        return (None, perp);
    }
    (Some(-b - disc.sqrt()), perp)
}

const ANALYTIC: &str = include_str!("../data/scenes/render-analytic.toml");

#[test]
fn diffuse_sphere_matches_the_closed_form() {
    let scene = scene::parse(ANALYTIC, Path::new("analytic.toml")).unwrap();
    let (w, h) = (64, 48);
    let film = render_film(&scene, &RenderOptions::of(&scene));
    let eye = scene.camera.eye.as_dvec3();
    let light = DVec3::new(3.0, 4.0, 5.0);
    let lc = DVec3::new(1.0, 0.9, 0.8) * 40.0;
    let (ka, kd, la) = (DVec3::new(0.2, 0.1, 0.1), DVec3::new(0.7, 0.6, 0.5), 0.5);
    let (mut on, mut off) = (0, 0);
    for y in 0..h {
        for x in 0..w {
            let d = pixel_dir(&scene, w, h, x, y);
            let got = film.get(x, y).as_dvec3();
            let (t, perp) = sphere_hit(eye, d, DVec3::ZERO, 1.0);
            if (perp - 1.0).abs() < 2e-3 {
                continue; // the silhouette: f32 and f64 may disagree
            }
            let want = match t {
                None => {
                    off += 1;
                    DVec3::new(0.05, 0.1, 0.2)
                }
                Some(t) => {
                    on += 1;
                    let p = eye + d * t;
                    let n = p.normalize();
                    let l = light - p;
                    let cos = n.dot(l.normalize()).max(0.0);
                    ka * la + kd * lc * cos / l.length_squared()
                }
            };
            let err = (got - want).abs().max_element();
            assert!(
                err <= 1e-4 * want.max_element() + 1e-6,
                "pixel ({x}, {y}): rendered {got}, closed form {want}"
            );
        }
    }
    assert!(on > 500 && off > 500, "{on} on the sphere, {off} off it");
}

// ------------------------------------------------- reflection, refraction

#[test]
fn glass_slab_output_is_parallel_and_offset_as_snell_says() {
    let n_glass = 1.5f32;
    let thickness = 1.0f32;
    let slab = AaBox::new(
        Vec3::new(-50.0, 0.0, -50.0),
        Vec3::new(50.0, thickness, 50.0),
    );
    for deg in [0.0f32, 10.0, 30.0, 45.0, 60.0, 80.0] {
        let th = deg.to_radians();
        let v = Vec3::new(th.sin(), -th.cos(), 0.0);
        let o = Vec3::new(0.0, 3.0, 0.0) - v * 1.0;
        let entry = slab
            .intersect(&Ray::new(o, v, 0.0, f32::INFINITY), f32::INFINITY)
            .unwrap();
        assert_eq!(entry.normal, Vec3::Y);
        let p1 = o + v * entry.t;
        let t = refract(v, entry.normal, 1.0 / n_glass).unwrap().normalize();
        // Snell: sin(theta_t) = sin(theta_i) / n.
        assert!((t.x - th.sin() / n_glass).abs() < 1e-6, "{deg}: {t}");
        // Leave through the bottom face (from inside, the exit face's
        // outward normal is -y; the normal facing the ray is +y).
        let inside = Ray::new(p1, t, 1e-3, f32::INFINITY);
        let exit = slab.intersect(&inside, f32::INFINITY).unwrap();
        assert_eq!(exit.normal, -Vec3::Y);
        let p2 = inside.org + t * exit.t;
        let out = refract(t, -exit.normal, n_glass).unwrap().normalize();
        assert!((out - v).length() < 2e-6, "{deg}: out {out}, in {v}");
        // The lateral offset between the lines: d sin(th - th_t) / cos(th_t).
        let th_t = (th.sin() / n_glass).asin();
        let want = thickness * (th - th_t).sin() / th_t.cos();
        let w = p2 - o;
        let got = (w - v * w.dot(v)).length();
        assert!(
            (got - want).abs() < 1e-5,
            "{deg}: offset {got}, Snell {want}"
        );
    }
}

#[test]
fn total_internal_reflection_above_the_critical_angle() {
    let n = Vec3::Y; // facing the ray, which travels inside glass (n = 1.5)
    let crit = critical_angle(1.5, 1.0).unwrap();
    assert!((crit - (1.0f32 / 1.5).asin()).abs() < 1e-7);
    assert!(critical_angle(1.0, 1.5).is_none());
    for deg in [5.0f32, 20.0, 40.0, 41.5] {
        let a = deg.to_radians();
        let v = Vec3::new(a.sin(), -a.cos(), 0.0);
        let t = refract(v, n, 1.5).expect("below the critical angle");
        assert!((t.x - 1.5 * a.sin()).abs() < 1e-6);
    }
    for deg in [42.0f32, 50.0, 70.0, 89.0] {
        let a = deg.to_radians();
        let v = Vec3::new(a.sin(), -a.cos(), 0.0);
        assert!(
            refract(v, n, 1.5).is_none(),
            "{deg} degrees should reflect totally"
        );
        let r = reflect(v, n);
        assert!((r - Vec3::new(v.x, -v.y, 0.0)).length() < 1e-7);
    }
    // From air into glass there is always a refracted ray.
    for deg in [0.0f32, 45.0, 89.9] {
        let a = deg.to_radians();
        assert!(refract(Vec3::new(a.sin(), -a.cos(), 0.0), n, 1.0 / 1.5).is_some());
    }
}

// ------------------------------------------------------------ determinism

#[test]
fn images_are_bitwise_equal_for_1_and_2_threads() {
    for name in ["whitted", "card"] {
        let scene = scene::load(&root().join(format!("scenes/{name}.toml"))).unwrap();
        let opts = sized(&scene, 96, 80);
        let a = with_threads(1, || render_film(&scene, &opts)).unwrap();
        let b = with_threads(2, || render_film(&scene, &opts)).unwrap();
        let bits = |f: &Film| -> Vec<u32> {
            f.pixels
                .iter()
                .flat_map(|p| [p.x.to_bits(), p.y.to_bits(), p.z.to_bits()])
                .collect()
        };
        assert!(bits(&a) == bits(&b), "{name}: 1 and 2 threads differ");
    }
}

#[test]
fn every_stream_policy_renders_the_same_image() {
    use strahl::trace::stream::StreamPolicy;
    let scene = scene::load(&root().join("scenes/whitted.toml")).unwrap();
    let opts = sized(&scene, 64, 64);
    let a = render_film(&scene, &opts);
    for policy in [
        StreamPolicy::Auto,
        StreamPolicy::Sorted,
        StreamPolicy::Sorted64,
        StreamPolicy::Single,
    ] {
        let b = render_film(&scene, &RenderOptions { policy, ..opts });
        assert!(a == b, "{policy:?} gives another image than packets");
    }
}

#[test]
fn the_general_path_renders_the_same_image() {
    for name in ["card", "bunny"] {
        let scene = scene::load(&root().join(format!("scenes/{name}.toml"))).unwrap();
        let opts = sized(&scene, 64, 64);
        let a = render_film(&scene, &opts);
        let b = render_film(
            &scene,
            &RenderOptions {
                general_layers: true,
                general_shading: true,
                ..opts
            },
        );
        assert!(a == b, "{name}: the general path gives another image");
    }
}

/// The mesh BVH with spatial splits renders the same image: a split
/// triangle is hit in any of its leaves with the same answer (the triangle
/// scene: a big floor slab of long triangles, split where it overlaps the
/// bunny; the scene key and the command line's override).
#[test]
fn spatial_splits_render_the_same_image() {
    let mut scene = triangle_only_scene();
    // long slanted beams through the bunny's box (the bunny's or its
    // stand-in's), which overlap it wherever an object split puts them
    for i in 0..40 {
        let base = scene.mesh.positions.len() as u32;
        let y = 0.035 * i as f32;
        scene.mesh.positions.extend([
            glam::Vec3::new(-0.8, y, -0.6),
            glam::Vec3::new(0.8, 1.5 - y, 0.6),
            glam::Vec3::new(0.8, 1.52 - y, 0.62),
        ]);
        scene.mesh.indices.push([base, base + 1, base + 2]);
        if !scene.vertex_normals.is_empty() {
            scene.vertex_normals.extend([glam::Vec3::ZERO; 3]);
        }
        scene.triangle_materials.push(scene.triangle_materials[0]);
    }
    let opts = sized(&scene, 96, 96);
    let a = render_film(&scene, &opts);
    scene.settings.spatial_splits = 0.5;
    let accel = strahl::render::tracer::SceneAccel::build(&scene).unwrap();
    scene.settings.spatial_splits = 0.0;
    let plain = strahl::render::tracer::SceneAccel::build(&scene).unwrap();
    scene.settings.spatial_splits = 0.5;
    use strahl::geometry::TriangleTest;
    let refs = |b: &strahl::accel::Bvh8<strahl::geometry::Watertight>| -> usize {
        b.blocks
            .iter()
            .map(|k| {
                strahl::geometry::Watertight::block_ids(k)
                    .iter()
                    .filter(|&&id| id != strahl::geometry::triangle::NO_PRIM)
                    .count()
            })
            .sum()
    };
    let (n0, n1) = (refs(&plain.mesh), refs(&accel.mesh));
    eprintln!(
        "references {n0} -> {n1}, SAH {} -> {}",
        plain.mesh.sah_cost(1.0, 1.0),
        accel.mesh.sah_cost(1.0, 1.0)
    );
    assert!(
        n1 > n0,
        "no triangle was split: the test would prove nothing"
    );
    let b = render_film(&scene, &opts);
    assert!(a == b, "spatial splits changed the image");
    let text = "[render]\nspatial_splits = 9\n[camera]\neye = [0, 0, 5]\nlook_at = [0, 0, 0]\n";
    let e = scene::parse(text, Path::new("bad.toml"))
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("bad.toml") && e.contains("spatial_splits"),
        "{e}"
    );
}

/// A triangle-only scene: the bunny (or its stand-in) on a floor slab of
/// 49,152 triangles, two lights.
fn triangle_only_scene() -> Scene {
    let bunny = root().join("../shared/meshes/stanford-bunny.obj");
    let text = format!(
        r#"
[render]
width = 512
height = 512
max_depth = 4

[camera]
eye = [0.6, 1.5, 4.2]
look_at = [0, 0.72, 0]
fov = 32

[background]
color = [0.2, 0.22, 0.3]

[[lights]]
type = "point"
position = [-3, 5, 3]
intensity = 30

[[lights]]
type = "directional"
direction = [1.5, -1, -1]
color = 0.5

[materials.clay]
ambient = 0.05
diffuse = [0.75, 0.55, 0.4]
specular = 0.25
shininess = 40

[materials.floor]
ambient = 0.04
diffuse = 0.3
specular = 0.6
shininess = 120
mirror = 0.35

[[shapes]]
type = "mesh"
file = "builtin:box"
scale = [20, 0.01, 20]
translate = [0, -0.01, 0]
material = "floor"

[[shapes]]
type = "mesh"
file = "{}"
fallback = {{ file = "builtin:icosphere", scale = 0.072, translate = [-0.017, 0.105, 0] }}
smooth = true
material = "clay"
scale = 10
translate = [0.17, -0.33, 0]
"#,
        bunny.display()
    );
    scene::parse(&text, Path::new("triangles.toml")).unwrap()
}

/// The CPU seconds this process has used (user and system, from
/// /proc/self/stat, in ticks of 1/100 s), or `None` off Linux.
fn cpu_secs() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/self/stat").ok()?;
    let rest = &stat[stat.rfind(')')? + 2..];
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks: f64 = f.get(11)?.parse::<f64>().ok()? + f.get(12)?.parse::<f64>().ok()?;
    Some(ticks / 100.0)
}

/// What specialising saves on a triangle-only scene (1024 x 1024): the
/// variants rendered in turn, five rounds of four renders each; reported are
/// the fastest wall time of a render and the CPU time per render (which the
/// other processes on a shared machine disturb less). Run with
/// `cargo test --release --test render -- --ignored --nocapture measure`.
#[test]
#[ignore]
fn measure_specialisation() {
    let scene = triangle_only_scene();
    assert!(scene.features.triangles && !scene.features.planes && !scene.features.spheres);
    println!(
        "scene: {} triangles, features: {}",
        scene.mesh.len(),
        scene.features
    );
    for n in &scene.notes {
        println!("note: {n}");
    }
    let base = sized(&scene, 1024, 1024);
    let accel = render::tracer::SceneAccel::build(&scene).unwrap();
    let variants = [
        ("specialised", false, false),
        ("general layers", true, false),
        ("general shading", false, true),
        ("general", true, true),
    ];
    for threads in [1, 2] {
        let mut wall = [f64::INFINITY; 4];
        let mut cpu = [0f64; 4];
        let mut rays = [0u64; 4];
        let (rounds, per_round) = (5, 4);
        for _ in 0..rounds {
            for (k, (_, layers, shading)) in variants.iter().enumerate() {
                let opts = RenderOptions {
                    general_layers: *layers,
                    general_shading: *shading,
                    ..base
                };
                let c0 = cpu_secs().unwrap_or(0.0);
                for _ in 0..per_round {
                    let out = with_threads(threads, || {
                        render::render_with(&scene, &accel, &opts, &|_| {}, &|_| {})
                    })
                    .unwrap()
                    .unwrap();
                    wall[k] = wall[k].min(out.stats.render_secs);
                    rays[k] = out.stats.rays.total();
                }
                cpu[k] += cpu_secs().unwrap_or(0.0) - c0;
            }
        }
        for (k, (name, _, _)) in variants.iter().enumerate() {
            let c = cpu[k] / (rounds * per_round) as f64;
            println!(
                "{threads} threads, {name:16}: wall {:.3} s ({:+.1}%), cpu {:.3} s ({:+.1}%), {} rays, {:.2} Mrays/s",
                wall[k],
                (wall[k] / wall[0] - 1.0) * 100.0,
                c,
                (c / (cpu[0] / (rounds * per_round) as f64) - 1.0) * 100.0,
                rays[k],
                rays[k] as f64 / wall[k] / 1e6,
            );
        }
    }
}

// ----------------------------------------------------------------- goldens

fn rmse(a: &[u8], b: &[u8]) -> f64 {
    let s: f64 = a
        .iter()
        .zip(b)
        .map(|(&x, &y)| (x as f64 - y as f64).powi(2))
        .sum();
    (s / a.len() as f64).sqrt()
}

/// The angle of one pixel of a `h` pixels high image.
fn pixel_angle(scene: &Scene, h: u32) -> f64 {
    2.0 * (scene.camera.fov as f64 * 0.5).to_radians().tan() / h as f64
}

/// How far (in pixels) from its centre a pixel's samples look: the pixel,
/// the reconstruction filter (at most 2 pixels) and the lens (its rays meet
/// at the plane in focus, so they spread by the aperture over the focus
/// distance).
fn reach(scene: &Scene, h: u32) -> f64 {
    let c = &scene.camera;
    let lens = if c.aperture > 0.0 {
        1.5 * c.aperture as f64 / c.focus_distance as f64 / pixel_angle(scene, h)
    } else {
        0.0
    };
    3.0 + lens
}

/// The primitives as bounding spheres (centre, radius) for
/// [`leaves_at_once`]: computed once per image (a mesh's bounds are a pass
/// over its vertices; per pixel they were 20 s of the suite's CPU time).
fn bounding_spheres(scene: &Scene) -> Vec<(DVec3, f64)> {
    let mut shapes: Vec<(DVec3, f64)> = Vec::new();
    for s in &scene.spheres {
        shapes.push((s.center.as_dvec3(), s.radius as f64));
    }
    for b in &scene.boxes {
        let (lo, hi) = (b.min.as_dvec3(), b.max.as_dvec3());
        shapes.push(((lo + hi) * 0.5, (hi - lo).length() * 0.5));
    }
    if !scene.mesh.is_empty() {
        let b = scene.mesh.bounds();
        let (lo, hi) = (b.min.as_dvec3(), b.max.as_dvec3());
        shapes.push(((lo + hi) * 0.5, (hi - lo).length() * 0.5));
    }
    let [t0, t1] = scene.camera.shutter.map(|t| t as f64);
    for m in &scene.moving_spheres {
        let (c0, v) = (m.sphere.center.as_dvec3(), m.velocity.as_dvec3());
        let (a, b) = (c0 + v * t0, c0 + v * t1);
        shapes.push((
            (a + b) * 0.5,
            m.sphere.radius as f64 + (b - a).length() * 0.5,
        ));
    }
    for m in &scene.moving_meshes {
        let bb = m.mesh.bounds();
        let (lo, hi) = (bb.min.as_dvec3(), bb.max.as_dvec3());
        let v = m.velocity.as_dvec3();
        let sweep = (v * (t1 - t0)).length();
        let centre = (lo + hi) * 0.5 + v * (t0 + t1) * 0.5;
        shapes.push((centre, (hi - lo).length() * 0.5 + sweep * 0.5));
    }
    shapes
}

/// Whether the camera's rays through pixel (x, y) of a `w x h` image leave
/// the scene at once, whatever their place in the pixel and on the lens: the
/// pinhole ray misses every primitive grown by the samples' reach
/// ([`reach`]) and the lens at the primitive's distance, and heads away from
/// every plane by more than that. Meshes and boxes count as their bounding
/// spheres ([`bounding_spheres`]); moving shapes are swept over the
/// shutter.
fn leaves_at_once(scene: &Scene, shapes: &[(DVec3, f64)], w: u32, h: u32, x: u32, y: u32) -> bool {
    let c = &scene.camera;
    let eye = c.eye.as_dvec3();
    let d = pixel_dir(scene, w, h, x, y);
    let pix = reach(scene, h) * pixel_angle(scene, h);
    let lens = c.aperture as f64 * 1.5;
    let misses = |centre: DVec3, r: f64| {
        let dist = (centre - eye).length();
        let (_, perp) = sphere_hit(eye, d, centre, 0.0);
        // behind the eye (and not around it) or beside the ray
        let behind = (centre - eye).dot(d) < -(r + lens) && dist > r + lens;
        behind || perp > r + lens + pix * dist
    };
    let planes_ok = scene.planes.iter().all(|p| {
        let n = p.normal.as_dvec3();
        let side = n.dot(eye) - p.d as f64;
        // heading away from the plane (or along it from afar) by more than
        // the footprint
        side * n.dot(d) > 0.0 && n.dot(d).abs() > pix
    });
    planes_ok && shapes.iter().all(|&(c, r)| misses(c, r))
}

/// What the background gives a unit direction `d`, in f64.
fn background_of(scene: &Scene, d: DVec3) -> DVec3 {
    match scene.background {
        scene::Background::Color(c) => c.as_dvec3(),
        scene::Background::Sky {
            zenith,
            horizon,
            up,
            exponent,
        } => {
            let (z, hz) = (zenith.as_dvec3(), horizon.as_dvec3());
            let k = (1.0 - d.dot(up.as_dvec3().normalize())).powf(exponent as f64);
            z + (hz - z) * k
        }
    }
}

/// The golden's independent check: every pixel whose rays leave the scene
/// at once ([`leaves_at_once`]) is the background's closed form for its
/// directions (within the range over 5 x 5 points across the samples'
/// [`reach`], and 1 % and a hair beyond it), and there are at least
/// `min_sky` of them.
fn check_background(name: &str, scene: &Scene, film: &Film, w: u32, h: u32, min_sky: usize) {
    let mut sky = 0;
    let shapes = bounding_spheres(scene);
    for y in 0..h {
        for x in 0..w {
            if !leaves_at_once(scene, &shapes, w, h, x, y) {
                continue;
            }
            sky += 1;
            // the closed form over the samples' footprint (5 x 5 points)
            let r = reach(scene, h);
            let (mut lo, mut hi) = (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY));
            for j in -2..=2 {
                for i in -2..=2 {
                    let (px, py) = (x as f64 + 0.5, y as f64 + 0.5);
                    let (dx, dy) = (i as f64 * r / 2.0, j as f64 * r / 2.0);
                    let d = dir_at(scene, w, h, px + dx, py + dy);
                    let v = background_of(scene, d);
                    lo = lo.min(v);
                    hi = hi.max(v);
                }
            }
            let got = film.get(x, y).as_dvec3();
            let tol = 0.01 * hi.max_element() + 1e-4;
            let ok = (got.cmpge(lo - DVec3::splat(tol)) & got.cmple(hi + DVec3::splat(tol))).all();
            assert!(
                ok,
                "{name}: pixel ({x}, {y}) leaves the scene: rendered {got}, background {lo}..{hi}"
            );
        }
    }
    eprintln!("{name}: {sky} background pixels match the closed form");
    assert!(
        sky >= min_sky,
        "{name}: {sky} background pixels checked (< {min_sky})"
    );
}

/// Render at 128 x 128 and compare with tests/data/golden/NAME.png by RMSE
/// (8-bit units); with STRAHL_BLESS=1 write the golden instead. The film is
/// also checked against the background's closed form ([`check_background`],
/// at least `min_sky` pixels): the golden is not its own oracle.
fn golden(name: &str, scene: &Scene, min_sky: usize) {
    let opts = sized(scene, 128, 128);
    let film = render_film(scene, &opts);
    check_background(name, scene, &film, 128, 128, min_sky);
    let bytes = film.to_rgb8(&scene.film);
    let path = root().join(format!("tests/data/golden/{name}.png"));
    if std::env::var_os("STRAHL_BLESS").is_some_and(|v| v == "1") {
        film.write_png(&path, &scene.film).unwrap();
        eprintln!("blessed {}", path.display());
        return;
    }
    let img = image::open(&path)
        .unwrap_or_else(|e| {
            panic!(
                "{}: {e} (make it with STRAHL_BLESS=1 cargo test --release --test render)",
                path.display()
            )
        })
        .to_rgb8();
    assert_eq!((img.width(), img.height()), (128, 128));
    let e = rmse(img.as_raw(), &bytes);
    assert!(
        e <= 1.5,
        "{name}: RMSE {e:.3} against {} (> 1.5)",
        path.display()
    );
}

// The background pixels each golden scene must have (the closed form is
// checked on all of them; the counts at 128 x 128 are a little above).
// (card 4769, distribution 3588, whitted 4818, the bunny's fallback 764).
const MIN_SKY_CARD: usize = 4000;
const MIN_SKY_DISTRIBUTION: usize = 3000;
const MIN_SKY_WHITTED: usize = 4000;
const MIN_SKY_BUNNY: usize = 300;

/// The card scene against the card program itself
/// (../shared/reference/card.cpp, compiled with g++): both at 512 x 512 and
/// 64 samples, the 8-bit images within the noise of two independent
/// renders (README: 2.1 RMSE between them, 1.5 each against a 1024-sample
/// reference; 3.0 allowed). Skipped, visibly, without ../shared or g++.
#[test]
fn card_matches_the_card_program() {
    let Some(src) = common::shared_file("render", "reference/card.cpp") else {
        return;
    };
    let dir = std::env::temp_dir().join(format!("strahl-card-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let exe = dir.join("card");
    let built = std::process::Command::new("g++")
        .args(["-O2", "-o"])
        .arg(&exe)
        .arg(&src)
        .status();
    if !built.is_ok_and(|s| s.success()) {
        common::skip("render", "g++ is absent or could not compile card.cpp");
        return;
    }
    let out = std::process::Command::new(&exe).output().unwrap();
    assert!(out.status.success(), "card.cpp failed");
    std::fs::remove_dir_all(&dir).ok();
    // P6 512 512 255, then the bytes
    let header = b"P6 512 512 255 ";
    assert!(
        out.stdout.starts_with(header),
        "card.cpp's output is no 512 x 512 P6"
    );
    let card = &out.stdout[header.len()..];
    assert_eq!(card.len(), 512 * 512 * 3);
    let scene = scene::load(&root().join("scenes/card.toml")).unwrap();
    let film = render_film(&scene, &sized(&scene, 512, 512));
    let ours = film.to_rgb8(&scene.film);
    let e = rmse(card, &ours);
    eprintln!("card: RMSE {e:.3} against card.cpp");
    assert!(e <= 3.0, "card: RMSE {e:.3} against card.cpp (> 3.0)");
    common::ran("render");
}

#[test]
fn golden_card() {
    golden(
        "card",
        &scene::load(&root().join("scenes/card.toml")).unwrap(),
        MIN_SKY_CARD,
    );
}

#[test]
fn golden_distribution() {
    golden(
        "distribution",
        &scene::load(&root().join("scenes/distribution.toml")).unwrap(),
        MIN_SKY_DISTRIBUTION,
    );
}

#[test]
fn golden_whitted() {
    golden(
        "whitted",
        &scene::load(&root().join("scenes/whitted.toml")).unwrap(),
        MIN_SKY_WHITTED,
    );
}

#[test]
fn golden_bunny() {
    let path = root().join("scenes/bunny.toml");
    let scene = scene::load(&path).unwrap();
    if !scene.notes.is_empty() {
        common::skip(
            "render",
            &format!("the bunny golden: {}", scene.notes.join("; ")),
        );
        return;
    }
    golden("bunny", &scene, MIN_SKY_BUNNY);
    common::ran("render");
}

#[test]
fn golden_bunny_fallback() {
    // The same scene with the bunny's file missing: the icosphere stands in.
    let path = root().join("scenes/bunny.toml");
    let text = std::fs::read_to_string(&path).unwrap();
    let old = "file = \"../../shared/meshes/stanford-bunny.obj\"";
    assert!(text.contains(old));
    let text = text.replace(old, "file = \"no-such-dir/stanford-bunny.obj\"");
    let scene = scene::parse(&text, &path).unwrap();
    assert_eq!(scene.notes.len(), 1, "{:?}", scene.notes);
    assert!(scene.notes[0].contains("builtin:icosphere"));
    golden("bunny-fallback", &scene, MIN_SKY_BUNNY);
}

// -------------------------------------------------------------------- acne

/// A matte floor and sphere around (1e4, 1e4, 1e4), where an ulp is about
/// 0.001: floor pixels not in the sphere's shadow and sphere pixels facing
/// the light must all be lit exactly as the closed form says.
const FAR: &str = include_str!("../data/scenes/render-far.toml");

/// Pixels that the closed form says are lit but that came out darker.
fn acne_pixels(offset: OffsetMode) -> (usize, usize) {
    let scene = scene::parse(FAR, Path::new("far.toml")).unwrap();
    let (w, h) = (96, 72);
    let film = render_film(
        &scene,
        &RenderOptions {
            offset,
            ..RenderOptions::of(&scene)
        },
    );
    let eye = scene.camera.eye.as_dvec3();
    let c = DVec3::new(10000.0, 10010.0, 10000.0);
    let l = -DVec3::new(-0.3, -1.0, -0.2).normalize();
    let (mut lit, mut bad) = (0, 0);
    for y in 0..h {
        for x in 0..w {
            let d = pixel_dir(&scene, w, h, x, y);
            let (ts, perp) = sphere_hit(eye, d, c, 10.0);
            if (perp - 10.0).abs() < 0.05 {
                continue;
            }
            let cos = match ts {
                Some(t) => {
                    let n = (eye + d * t - c) / 10.0;
                    n.dot(l)
                }
                None => {
                    if d.y >= 0.0 {
                        continue;
                    }
                    let p = eye + d * ((10000.0 - eye.y) / d.y);
                    let (shadow, perp) = sphere_hit(p, l, c, 10.0);
                    if shadow.is_some() || (perp - 10.0).abs() < 0.5 {
                        continue; // in the sphere's shadow, or near its edge
                    }
                    l.y
                }
            };
            if cos < 0.05 {
                continue;
            }
            lit += 1;
            let want = 0.5 * 0.2 + 0.8 * cos;
            let got = film.get(x, y).x as f64;
            if (got - want).abs() > 1e-3 * want {
                bad += 1;
            }
        }
    }
    (lit, bad)
}

#[test]
fn no_acne_far_from_the_origin() {
    let (lit, bad) = acne_pixels(OffsetMode::Robust);
    assert!(lit > 3000, "{lit} lit pixels");
    assert_eq!(
        bad, 0,
        "{bad} of {lit} lit pixels are dark (self-shadowing)"
    );
    // The test sees acne where there is some: a global epsilon fails here.
    let (lit, bad) = acne_pixels(OffsetMode::Epsilon(1e-4));
    eprintln!("global epsilon 1e-4: {bad} of {lit} lit pixels dark");
    assert!(
        bad > lit / 50,
        "a global epsilon gave only {bad} of {lit} dark pixels"
    );
}

// --------------------------------------------------------- bad scene files

#[test]
fn bad_scene_files_give_clear_errors() {
    let dir = root().join("tests/data/bad_scenes");
    // (file, line, what the message must say)
    let cases: &[(&str, usize, &[&str])] = &[
        (
            "missing_key.toml",
            9,
            &["missing key `radius`", "shapes[0] (sphere)"],
        ),
        (
            "unknown_material.toml",
            13,
            &["unknown material `glass`", "known: red"],
        ),
        (
            "negative_radius.toml",
            12,
            &["`radius` must be positive", "-1.5"],
        ),
        (
            "missing_mesh.toml",
            11,
            &[
                "cannot read mesh `meshes/no-such-mesh.obj`",
                "no-such-mesh.obj",
            ],
        ),
        ("unknown_key.toml", 12, &["unknown field `radus`", "radius"]),
        ("missing_camera_key.toml", 2, &["missing field `eye`"]),
        ("wrong_type.toml", 5, &["invalid type", "fov = \"wide\""]),
        ("syntax_error.toml", 5, &["fov = 40 degrees"]),
        ("unknown_texture.toml", 8, &["unknown texture `checkers`"]),
        ("huge_image.toml", 3, &["out of range"]),
        (
            "plane_with_radius.toml",
            9,
            &["a plane has no key `radius`"],
        ),
    ];
    for (file, line, needles) in cases {
        let path = dir.join(file);
        let e = scene::load(&path).expect_err(file).to_string();
        let prefix = format!("{}:{line}:", path.display());
        assert!(
            e.starts_with(&prefix),
            "{file}: `{e}` does not start with `{prefix}`"
        );
        for n in *needles {
            assert!(e.contains(n), "{file}: `{e}` does not say `{n}`");
        }
    }
}

#[test]
fn failed_renders_leave_existing_files_alone() {
    let dir = std::env::temp_dir().join(format!("strahl-render-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let out = dir.join("out.png");
    std::fs::write(&out, b"keep me").unwrap();
    let args = |scene: PathBuf, out: PathBuf, hdr: Option<PathBuf>| RenderArgs {
        scene,
        out,
        hdr,
        width: Some(32),
        height: None,
        spp: None,
        threads: 1,
        max_depth: None,
        ..RenderArgs::default()
    };
    let bad = root().join("tests/data/bad_scenes/negative_radius.toml");
    assert!(strahl::cli::render::run(args(bad, out.clone(), None)).is_err());
    assert_eq!(std::fs::read(&out).unwrap(), b"keep me");
    // Limits are checked before anything is allocated or written.
    let mut a = args(root().join("scenes/card.toml"), out.clone(), None);
    a.spp = Some(1 << 30);
    assert!(strahl::cli::render::run(a).is_err());
    assert_eq!(std::fs::read(&out).unwrap(), b"keep me");
    // A good render replaces it, and the PFM holds the film.
    let pfm = dir.join("out.pfm");
    strahl::cli::render::run(args(
        root().join("scenes/card.toml"),
        out.clone(),
        Some(pfm.clone()),
    ))
    .unwrap();
    let png = image::open(&out).unwrap().to_rgb8();
    assert_eq!((png.width(), png.height()), (32, 32));
    let film = render::film::read_pfm(&pfm).unwrap();
    let scene = scene::load(&root().join("scenes/card.toml")).unwrap();
    assert_eq!(film.to_rgb8(&scene.film), png.into_raw());
    std::fs::remove_dir_all(&dir).ok();
}
