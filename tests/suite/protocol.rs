//! The benchmark protocol end to end: OBJ numbering and errors, view files,
//! the binary ray/hit/occlusion files, and the standard ray sets.

use crate::common;

use glam::{DVec3, Vec3};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use strahl::geometry::{Fast, TriangleMesh};
use strahl::io::atomic::write_file_atomic;
use strahl::io::compare::{compare_hits, compare_occl};
use strahl::io::obj::{load_obj, load_obj_with_view, read_view};
use strahl::io::rays::{
    Answer, RayKind, RaySet, read_answer, read_hits, read_occl, read_rays, write_hits, write_occl,
    write_rays,
};
use strahl::io::raysets::{
    Frame, ProtocolCamera, SET_NAMES, View, primary_rays, standard_sets, write_standard_sets,
};
use strahl::math::{Hit, Ray};
use strahl::trace::brute::Brute;
use strahl::{Error, Result};

fn data(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data/obj")
        .join(name)
}

/// A fresh, empty temporary directory unique to this process and call.
fn temp_dir(tag: &str) -> PathBuf {
    static N: AtomicUsize = AtomicUsize::new(0);
    let d = std::env::temp_dir().join(format!(
        "strahl-protocol-{}-{}-{tag}",
        std::process::id(),
        N.fetch_add(1, Ordering::Relaxed)
    ));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn err_string<T>(r: Result<T>) -> String {
    match r {
        Ok(_) => panic!("expected an error"),
        Err(e) => e.to_string(),
    }
}

// ------------------------------------------------------------------ OBJ

#[test]
fn obj_numbering_polygons_objects_tokens_negative() {
    let m = load_obj(&data("polygons.obj")).unwrap();
    assert_eq!(m.positions.len(), 12);
    let expected: Vec<[u32; 3]> = vec![
        [0, 1, 2],
        [0, 2, 3],
        [0, 1, 2],
        [4, 5, 6],
        [4, 6, 7],
        [4, 7, 8],
        [4, 5, 6],
        [9, 10, 11],
        [0, 1, 2],
        [0, 2, 3],
        [0, 3, 9],
        [0, 9, 10],
    ];
    assert_eq!(m.indices, expected);
    assert_eq!(m.positions[8], Vec3::new(1.5, 1.0, 0.0));
    assert_eq!(m.positions[9], Vec3::new(0.0, 0.0, 1.0));
    assert_eq!(m.positions[10], Vec3::new(1.0, 0.0, 1.0));
}

#[test]
fn obj_errors_name_file_and_line() {
    let cases = [
        ("bad-number.obj", 5, "0.5x"),
        (
            "index-out-of-range.obj",
            5,
            "vertex index 4 out of range: 3 vertices",
        ),
        ("index-zero.obj", 5, "index 0"),
        ("nan-coordinate.obj", 3, "NaN"),
        ("inf-coordinate.obj", 3, "infinite"),
        ("two-vertex-face.obj", 6, "2 vertices"),
        ("negative-out-of-range.obj", 4, "-4"),
    ];
    for (file, line, needle) in cases {
        let p = data(file);
        let e = load_obj(&p).unwrap_err();
        assert!(matches!(e, Error::Parse { .. }), "{file}: {e:?}");
        let s = e.to_string();
        assert!(s.contains(&p.display().to_string()), "{file}: {s}");
        assert!(s.contains(&format!(":{line}:")), "{file}: {s}");
        assert!(s.contains(needle), "{file}: {s}");
    }
}

#[test]
fn obj_no_triangles_and_missing_file() {
    let p = data("no-triangles.obj");
    let s = err_string(load_obj(&p));
    assert!(
        s.contains("no-triangles.obj") && s.contains("no triangles"),
        "{s}"
    );

    let p = data("does-not-exist.obj");
    let e = load_obj(&p).unwrap_err();
    assert!(matches!(e, Error::Io { .. }), "{e:?}");
    assert!(e.to_string().contains("does-not-exist.obj"), "{e}");
}

#[test]
fn obj_gz_matches_plain() {
    use flate2::{Compression, write::GzEncoder};
    let src = std::fs::read(data("polygons.obj")).unwrap();
    let plain = load_obj(&data("polygons.obj")).unwrap();
    let dir = temp_dir("gz");

    let gz = |bytes: &[u8]| {
        let mut e = GzEncoder::new(Vec::new(), Compression::default());
        e.write_all(bytes).unwrap();
        e.finish().unwrap()
    };
    // By extension.
    let p = dir.join("polygons.obj.gz");
    std::fs::write(&p, gz(&src)).unwrap();
    let m = load_obj(&p).unwrap();
    assert_eq!(m.positions, plain.positions);
    assert_eq!(m.indices, plain.indices);
    // By magic, under a name without .gz.
    let p = dir.join("compressed.obj");
    std::fs::write(&p, gz(&src)).unwrap();
    assert_eq!(load_obj(&p).unwrap().indices, plain.indices);
    // Two gzip members, split in the middle of a line.
    let mid = src.len() / 2 + 3;
    let mut two = gz(&src[..mid]);
    two.extend(gz(&src[mid..]));
    let p = dir.join("two-members.obj.gz");
    std::fs::write(&p, two).unwrap();
    assert_eq!(load_obj(&p).unwrap().indices, plain.indices);
    // A corrupt stream is an error, not a panic.
    let p = dir.join("corrupt.obj.gz");
    let mut bad = gz(&src);
    let n = bad.len();
    bad.truncate(n / 2);
    std::fs::write(&p, bad).unwrap();
    assert!(err_string(load_obj(&p)).contains("corrupt.obj.gz"));
    // A .gz error names the line too.
    let p = dir.join("bad.obj.gz");
    std::fs::write(&p, gz(b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n")).unwrap();
    let s = err_string(load_obj(&p));
    assert!(s.contains("bad.obj.gz:4:"), "{s}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn view_files() {
    let (m, v) = load_obj_with_view(&data("room.obj")).unwrap();
    assert_eq!(m.len(), 4);
    assert_eq!(v.eye, Some(Vec3::new(0.0, 1.0, 0.5)));
    assert_eq!(v.look_at, Some(Vec3::new(0.0, 1.0, -1.0)));
    assert_eq!(v.light, Some(Vec3::new(0.0, 1.9, 0.0)));
    assert_eq!(read_view(&data("room.view")).unwrap(), v);

    // No view file: the defaults.
    let (_, v) = load_obj_with_view(&data("polygons.obj")).unwrap();
    assert_eq!(v, View::default());

    // A bad line names the view file and the line.
    let e = load_obj_with_view(&data("bad-view.obj")).unwrap_err();
    let s = e.to_string();
    assert!(s.contains("bad-view.view:2:"), "{s}");

    // The view of a .obj.gz is NAME.view, and only some keys may be given.
    let dir = temp_dir("view");
    let src = std::fs::read(data("room.obj")).unwrap();
    let mut e = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::fast());
    e.write_all(&src).unwrap();
    std::fs::write(dir.join("r.obj.gz"), e.finish().unwrap()).unwrap();
    std::fs::write(dir.join("r.view"), "light 1 2 3\n").unwrap();
    let (_, v) = load_obj_with_view(&dir.join("r.obj.gz")).unwrap();
    assert_eq!(
        v,
        View {
            light: Some(Vec3::new(1.0, 2.0, 3.0)),
            ..View::default()
        }
    );
    // A view that makes no camera (looking straight down) is an error.
    std::fs::write(dir.join("r.view"), "eye 0 5 0\nlook_at 0 0 0\n").unwrap();
    let s = err_string(load_obj_with_view(&dir.join("r.obj.gz")));
    assert!(s.contains("r.view") && s.contains("parallel"), "{s}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn stanford_bunny_counts_and_bounds() {
    let Some(p) = common::shared_file("protocol", "meshes/stanford-bunny.obj") else {
        return;
    };
    let m = load_obj(&p).unwrap();
    assert_eq!(m.len(), 69_451);
    assert_eq!(m.positions.len(), 34_834);
    let b = m.bounds();
    let lo = Vec3::new(-0.09469, 0.032987, -0.061874);
    let hi = Vec3::new(0.061009, 0.187321, 0.0588);
    assert!((b.min - lo).abs().max_element() < 1e-6, "{:?}", b.min);
    assert!((b.max - hi).abs().max_element() < 1e-6, "{:?}", b.max);
    common::ran("protocol");
}

#[test]
fn shared_meshes_with_views_load() {
    let dir = common::shared_path("meshes");
    let mut loaded = 0;
    for (name, tris) in [
        ("dabrovic-sponza", 66_445),
        ("living-room", 143_163),
        ("wooden-staircase", 262_661),
        ("contemporary-bathroom", 592_186),
    ] {
        let p = dir.join(format!("{name}.obj"));
        if !p.exists() || !dir.join(format!("{name}.view")).exists() {
            common::skip(
                "protocol",
                &format!(
                    "{} or its view not found (../shared is absent)",
                    p.display()
                ),
            );
            continue;
        }
        loaded += 1;
        let (m, v) = load_obj_with_view(&p).unwrap();
        assert_eq!(m.len(), tris, "{name}");
        assert!(
            v.eye.is_some() && v.look_at.is_some() && v.light.is_some(),
            "{name}"
        );
    }
    if loaded > 0 {
        common::ran("protocol");
    }
}

/// The 3.5M-triangle crown should load in a few seconds (release/test
/// profile). Run with `cargo test --test protocol -- --ignored`.
#[test]
#[ignore]
fn crown_loads_fast() {
    let Some(p) = common::shared_file("protocol", "meshes/embree-crown.obj.gz") else {
        return;
    };
    let t = std::time::Instant::now();
    let m = load_obj(&p).unwrap();
    let s = t.elapsed().as_secs_f64();
    eprintln!("crown: {} triangles in {s:.2} s", m.len());
    assert_eq!(m.len(), 3_531_752);
    assert_eq!(m.positions.len(), 1_788_486);
    common::ran("protocol");
}

// ------------------------------------------------------------ ray files

fn some_rays(kind: RayKind, n: usize) -> RaySet {
    let rays = (0..n)
        .map(|i| {
            let f = i as f32;
            Ray::new(
                Vec3::new(f, 2.0 * f, -f),
                Vec3::new(f.cos(), f.sin(), 0.25),
                1e-4 * f,
                if i % 2 == 0 {
                    f32::INFINITY
                } else {
                    1.0 - 1e-4
                },
            )
        })
        .collect();
    RaySet { kind, rays }
}

fn some_hits(n: usize) -> Vec<Hit> {
    (0..n)
        .map(|i| {
            if i % 3 == 0 {
                Hit::MISS
            } else {
                Hit {
                    t: i as f32 * 0.5,
                    prim: i as u32 * 7,
                    u: 0.125,
                    v: 0.25,
                }
            }
        })
        .collect()
}

#[test]
fn round_trip_every_file_kind() {
    let dir = temp_dir("roundtrip");
    for kind in [RayKind::Closest, RayKind::Occlusion] {
        for n in [0, 1, 1000] {
            let set = some_rays(kind, n);
            let p = dir.join(format!("a-{n}.rays"));
            write_rays(&p, &set).unwrap();
            assert_eq!(std::fs::metadata(&p).unwrap().len(), 24 + 32 * n as u64);
            assert_eq!(read_rays(&p).unwrap(), set);
        }
    }
    let hits = some_hits(1001);
    let p = dir.join("a.hits");
    write_hits(&p, &hits).unwrap();
    assert_eq!(std::fs::metadata(&p).unwrap().len(), 16 + 16 * 1001);
    assert_eq!(read_hits(&p).unwrap(), hits);
    assert_eq!(read_answer(&p).unwrap(), Answer::Hits(hits));

    let occl: Vec<bool> = (0..999).map(|i| i % 5 == 1).collect();
    let p = dir.join("a.occl");
    write_occl(&p, &occl).unwrap();
    assert_eq!(std::fs::metadata(&p).unwrap().len(), 16 + 999);
    assert_eq!(read_occl(&p).unwrap(), occl);
    assert_eq!(read_answer(&p).unwrap(), Answer::Occl(occl));

    // A ray file is not an answer.
    let s = err_string(read_answer(&dir.join("a-1.rays")));
    assert!(s.contains("a-1.rays") && s.contains("ray file"), "{s}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn malformed_files_are_errors_naming_the_file() {
    let dir = temp_dir("malformed");
    let rays = strahl::io::rays::rays_to_bytes(&some_rays(RayKind::Closest, 4));
    let hits = strahl::io::rays::hits_to_bytes(&some_hits(4));
    let occl = strahl::io::rays::occl_to_bytes(&[true, false, true, true]);

    let write = |name: &str, bytes: &[u8]| {
        let p = dir.join(name);
        std::fs::write(&p, bytes).unwrap();
        p
    };
    let check = |r: String, p: &Path, needles: &[&str]| {
        assert!(r.contains(&p.display().to_string()), "{r}");
        for n in needles {
            assert!(r.contains(n), "{r} lacks {n}");
        }
    };

    // Wrong magic: each reader on each other kind.
    let p = write("hits-as-rays.rays", &hits);
    check(
        err_string(read_rays(&p)),
        &p,
        &["wrong magic", "RTHITS01", "RTRAYS01"],
    );
    let p = write("rays-as-hits.hits", &rays);
    check(
        err_string(read_hits(&p)),
        &p,
        &["wrong magic", "RTRAYS01", "RTHITS01"],
    );
    let p = write("hits-as-occl.occl", &hits);
    check(
        err_string(read_occl(&p)),
        &p,
        &["wrong magic", "RTHITS01", "RTOCCL01"],
    );
    let p = write("garbage.hits", b"GARBAGE!\0\0\0\0\0\0\0\0");
    check(
        err_string(read_answer(&p)),
        &p,
        &["wrong magic", "GARBAGE!"],
    );

    // Truncated headers.
    for (name, bytes, cut) in [
        ("t.rays", &rays, 23),
        ("t.hits", &hits, 15),
        ("t.occl", &occl, 12),
        ("t0.rays", &rays, 0),
    ] {
        let p = write(name, &bytes[..cut]);
        let r = match name {
            n if n.ends_with(".rays") => read_rays(&p).map(|_| ()),
            n if n.ends_with(".hits") => read_hits(&p).map(|_| ()),
            _ => read_occl(&p).map(|_| ()),
        };
        check(err_string(r), &p, &["truncated header"]);
    }

    // Count and size disagree: one byte short, one byte long, huge count.
    let p = write("short.rays", &rays[..rays.len() - 1]);
    check(
        err_string(read_rays(&p)),
        &p,
        &["size mismatch", "152 bytes", "151 bytes"],
    );
    let mut long = hits.clone();
    long.push(0);
    let p = write("long.hits", &long);
    check(
        err_string(read_hits(&p)),
        &p,
        &["size mismatch", "80 bytes", "81 bytes"],
    );
    let mut big = occl.clone();
    big[8..16].copy_from_slice(&(1u64 << 62).to_le_bytes());
    let p = write("big.occl", &big);
    check(err_string(read_occl(&p)), &p, &["size mismatch"]);

    // Unknown kind; a nonzero reserved word is fine.
    let mut k = rays.clone();
    k[16..20].copy_from_slice(&2u32.to_le_bytes());
    let p = write("kind.rays", &k);
    check(err_string(read_rays(&p)), &p, &["unknown ray kind 2"]);
    let mut r = rays.clone();
    r[20..24].copy_from_slice(&0xdeadu32.to_le_bytes());
    let p = write("reserved.rays", &r);
    assert_eq!(read_rays(&p).unwrap().len(), 4);

    // Missing file.
    let p = dir.join("missing.rays");
    let e = read_rays(&p).unwrap_err();
    assert!(matches!(e, Error::Io { .. }));
    check(e.to_string(), &p, &[]);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn failed_write_keeps_existing_file() {
    let dir = temp_dir("atomic");
    let p = dir.join("keep.hits");
    let hits = some_hits(10);
    write_hits(&p, &hits).unwrap();
    let before = std::fs::read(&p).unwrap();

    // A writer that fails half-way.
    let e = write_file_atomic(&p, |w| {
        w.write_all(&before[..20])?;
        Err(std::io::Error::other("disk full (simulated)"))
    })
    .unwrap_err();
    assert!(e.to_string().contains("keep.hits"), "{e}");
    assert_eq!(std::fs::read(&p).unwrap(), before);
    assert_eq!(read_hits(&p).unwrap(), hits);
    // No temporary file is left behind.
    let names: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(names.len(), 1, "{names:?}");

    // A write into a missing directory fails and names the file.
    let q = dir.join("no/such/dir/x.rays");
    let s = err_string(write_rays(&q, &some_rays(RayKind::Closest, 3)));
    assert!(s.contains("x.rays"), "{s}");
    // Writing over a directory fails and leaves it.
    let sub = dir.join("sub.occl");
    std::fs::create_dir(&sub).unwrap();
    assert!(write_occl(&sub, &[true]).is_err());
    assert!(sub.is_dir());
    // A successful write replaces the file.
    write_hits(&p, &hits[..2]).unwrap();
    assert_eq!(read_hits(&p).unwrap(), &hits[..2]);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn comparisons() {
    let a = some_hits(50);
    let mut b = a.clone();
    b[1] = Hit::MISS; // hit vs miss
    b[2].prim += 1; // other triangle, same t
    b[4].prim += 1;
    b[4].t += 0.5; // other triangle, t differs
    let c = compare_hits(&a, &b).unwrap();
    assert_eq!(c.rays, 50);
    assert_eq!(c.agree(), 48);
    assert_eq!(c.only_a, 1);
    assert_eq!(c.different_t, 1);
    assert_eq!(c.close_t, 1);
    assert_eq!(
        c.worst.iter().map(|d| d.index).collect::<Vec<_>>(),
        vec![1, 4]
    );
    let text = c.to_string();
    assert!(text.contains("48 agree"), "{text}");
    assert!(compare_hits(&a, &b[..49]).is_err());

    let x = [false, true, true, false];
    let y = [true, true, false, false];
    let c = compare_occl(&x, &y).unwrap();
    assert_eq!(
        (c.agree, c.only_a, c.only_b, c.first.clone()),
        (2, 1, 1, vec![0, 2])
    );
    assert!((c.share() - 0.5).abs() < 1e-12);
    assert!(compare_occl(&x, &y[..1]).is_err());
}

// -------------------------------------------------------- standard sets

/// The unit cube [0,1]^3 shifted to [1,2] x [0,1] x [-1,0] (12 triangles).
fn cube() -> TriangleMesh {
    let mut p = Vec::new();
    for i in 0..8 {
        p.push(Vec3::new(
            1.0 + (i & 1) as f32,
            ((i >> 1) & 1) as f32,
            -1.0 + ((i >> 2) & 1) as f32,
        ));
    }
    let quads = [
        [0, 2, 3, 1],
        [4, 5, 7, 6],
        [0, 1, 5, 4],
        [2, 6, 7, 3],
        [0, 4, 6, 2],
        [1, 3, 7, 5],
    ];
    let mut idx = Vec::new();
    for q in quads {
        idx.push([q[0], q[1], q[2]]);
        idx.push([q[0], q[2], q[3]]);
    }
    TriangleMesh::new(p, idx)
}

fn f32_close(a: Vec3, b: DVec3, rel: f64) -> bool {
    (a.as_dvec3() - b).length() <= rel * b.length().max(1.0)
}

#[test]
fn standard_sets_on_a_cube() {
    let mesh = cube();
    let view = View::default();
    let (w, h) = (33, 25);
    let brute = Brute::<Fast>::new(&mesh);
    let sets = standard_sets(&mesh, &view, &brute, w, h);

    // The frame, computed independently.
    let lo = DVec3::new(1.0, 0.0, -1.0);
    let hi = DVec3::new(2.0, 1.0, 0.0);
    let c = (lo + hi) / 2.0;
    let dd = 3f64.sqrt();
    let eye = c + dd * DVec3::new(0.35, 0.25, 0.9);
    let light = c + dd * DVec3::new(0.6, 1.2, 0.4);
    let fr = Frame::new(&mesh, &view);
    assert!((fr.diag - dd).abs() < 1e-12 && (fr.center - c).length() < 1e-12);

    // Primary: unit directions, pixel formula at (0,0) and at the centre.
    let prim = &sets.primary;
    assert_eq!(prim.kind, RayKind::Closest);
    assert_eq!(prim.len(), w * h);
    let f = (c - eye).normalize();
    let r = f.cross(DVec3::Y).normalize();
    let u = r.cross(f);
    let t = (22.5f64).to_radians().tan();
    let pix = |x: usize, y: usize| {
        let sx = (2.0 * (x as f64 + 0.5) / w as f64 - 1.0) * t * w as f64 / h as f64;
        let sy = (1.0 - 2.0 * (y as f64 + 0.5) / h as f64) * t;
        (f + sx * r + sy * u).normalize()
    };
    for ray in &prim.rays {
        assert!((ray.dir.length() - 1.0).abs() < 1e-6);
        assert_eq!(ray.org, eye.as_vec3());
        assert_eq!((ray.tmin, ray.tmax), (0.0, f32::INFINITY));
    }
    assert!(f32_close(prim.rays[0].dir, pix(0, 0), 2e-7));
    // Pixel (0, 0) is top-left: up and to the left of the centre.
    assert!(prim.rays[0].dir.as_dvec3().dot(u) > 0.0);
    assert!(prim.rays[0].dir.as_dvec3().dot(r) < 0.0);
    let centre = prim.rays[(h / 2) * w + w / 2];
    assert!(f32_close(centre.dir, f, 2e-7));
    assert!(f32_close(prim.rays[w * h - 1].dir, pix(w - 1, h - 1), 2e-7));
    let cam = ProtocolCamera::new(&fr);
    assert_eq!(primary_rays(&mesh, &view, w, h), *prim);
    assert!((cam.direction(5, 7, w, h) - pix(5, 7)).length() < 1e-12);

    // The primary hits (the cube is in view, the corners of the image miss).
    let hits: Vec<Hit> = prim
        .rays
        .iter()
        .map(|r| strahl::trace::Intersector::first_hit(&brute, r))
        .collect();
    let nhit = hits.iter().filter(|h| h.is_hit()).count();
    assert!(nhit > 0 && nhit < w * h, "{nhit}");
    assert!(hits[(h / 2) * w + w / 2].is_hit());
    let points: Vec<(DVec3, &Hit, &Ray)> = prim
        .rays
        .iter()
        .zip(&hits)
        .filter(|(_, h)| h.is_hit())
        .map(|(r, h)| (r.org.as_dvec3() + h.t as f64 * r.dir.as_dvec3(), h, r))
        .collect();

    // Shadow: one per hit, from p, ending at the light.
    let sh = &sets.shadow;
    assert_eq!(sh.kind, RayKind::Occlusion);
    assert_eq!(sh.len(), nhit);
    for (s, (p, _, _)) in sh.rays.iter().zip(&points) {
        assert!(f32_close(s.org, *p, 2e-7));
        let end = (s.org + s.dir).as_dvec3();
        let tol = 2.0 * f32::EPSILON as f64 * (p.length() + light.length());
        assert!((end - light).length() <= tol, "{end} vs {light}");
        let want = 1e-4 * dd / (light - *p).length();
        assert!(((s.tmin as f64) - want).abs() <= 1e-6 * want);
        assert_eq!(s.tmax, (1.0f64 - 1e-4) as f32);
    }

    // Diffuse: one per hit, from p, unit, in the hemisphere facing the eye.
    let df = &sets.diffuse;
    assert_eq!(df.kind, RayKind::Closest);
    assert_eq!(df.len(), nhit);
    let mut mean_cos = 0.0;
    for (d, (p, hit, pr)) in df.rays.iter().zip(&points) {
        assert!(f32_close(d.org, *p, 2e-7));
        assert!((d.dir.length() - 1.0).abs() < 1e-6);
        let [a, b, cc] = mesh.triangle(hit.prim as usize).map(|v| v.as_dvec3());
        let mut n = (b - a).cross(cc - a).normalize();
        if n.dot(pr.dir.as_dvec3()) > 0.0 {
            n = -n;
        }
        assert!(n.dot(eye - *p) > 0.0);
        let cos = d.dir.as_dvec3().dot(n);
        assert!(cos > 0.0, "{cos}");
        mean_cos += cos;
        assert_eq!(d.tmin, (1e-4 * dd) as f32);
        assert_eq!(d.tmax, f32::INFINITY);
    }
    // Cosine-distributed: E[cos] = 2/3.
    mean_cos /= nhit as f64;
    assert!((mean_cos - 2.0 / 3.0).abs() < 0.05, "{mean_cos}");

    // Random: W*H rays, origins in the box, unit directions, roughly isotropic.
    let rn = &sets.random;
    assert_eq!(rn.kind, RayKind::Closest);
    assert_eq!(rn.len(), w * h);
    let mut mean = DVec3::ZERO;
    for ray in &rn.rays {
        assert!(mesh.bounds().contains_point(ray.org), "{}", ray.org);
        assert!((ray.dir.length() - 1.0).abs() < 1e-6);
        assert_eq!((ray.tmin, ray.tmax), (0.0, f32::INFINITY));
        mean += ray.dir.as_dvec3();
    }
    assert!((mean / (w * h) as f64).length() < 0.1);

    // Determinism: the same sets again, and the same files.
    let again = standard_sets(&mesh, &view, &brute, w, h);
    assert_eq!(again, sets);
    let d1 = temp_dir("sets1");
    let d2 = temp_dir("sets2").join("nested");
    write_standard_sets(&d1, "cube", &sets).unwrap();
    write_standard_sets(&d2, "cube", &again).unwrap();
    for name in SET_NAMES {
        let f = format!("cube.{name}.rays");
        let b1 = std::fs::read(d1.join(&f)).unwrap();
        assert_eq!(b1, std::fs::read(d2.join(&f)).unwrap(), "{f}");
        assert_eq!(read_rays(&d1.join(&f)).unwrap(), *sets.get(name).unwrap());
    }
    std::fs::remove_dir_all(&d1).unwrap();
    std::fs::remove_dir_all(d2.parent().unwrap()).unwrap();
}

#[test]
fn standard_sets_follow_the_view() {
    let (mesh, view) = load_obj_with_view(&data("room.obj")).unwrap();
    let brute = Brute::<Fast>::new(&mesh);
    let sets = standard_sets(&mesh, &view, &brute, 9, 7);
    let eye = Vec3::new(0.0, 1.0, 0.5);
    assert!(sets.primary.rays.iter().all(|r| r.org == eye));
    // The centre pixel looks at look_at, and hits the wall at z = -1.
    let c = sets.primary.rays[3 * 9 + 4];
    assert!((c.dir - Vec3::new(0.0, 0.0, -1.0)).length() < 1e-6);
    let light = Vec3::new(0.0, 1.9, 0.0);
    assert!(!sets.shadow.is_empty());
    for s in &sets.shadow.rays {
        assert!((s.org + s.dir - light).length() < 1e-5);
    }
}
