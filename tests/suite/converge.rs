//! `strahl converge`, `strahl imgdiff` and `strahl bench --tradeoffs`: the
//! files they write, their error values, and that a failed run writes nothing.

use clap::Parser;
use glam::Vec3;
use std::path::{Path, PathBuf};
use strahl::cli::{Cli, run};
use strahl::measure::converge::{self, ConvergeOptions};
use strahl::render::film::Film;

/// A fresh, empty directory path under the system's temp dir (not made).
fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!(
        "strahl-test-converge-{}-{name}",
        std::process::id()
    ));
    let _ = std::fs::remove_dir_all(&d);
    d
}

/// A sphere over a checkered plane with a point light: an edge and a shadow.
const SCENE: &str = include_str!("../data/scenes/converge-ball.toml");

fn scene_file(dir: &Path) -> PathBuf {
    std::fs::create_dir_all(dir).unwrap();
    let p = dir.join("ball.toml");
    std::fs::write(&p, SCENE).unwrap();
    p
}

fn small_args(scene: &Path, out: &Path) -> ConvergeOptions {
    let mut a = ConvergeOptions::new(scene, out);
    a.samplers = "jitter,random".into();
    a.spp_series = "1,2,4".into();
    a.reference_spp = 64;
    a.width = Some(32);
    a.threads = 2;
    a
}

fn files_in(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .map(|r| {
            r.map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
                .collect()
        })
        .unwrap_or_default();
    v.sort();
    v
}

#[test]
fn converge_writes_its_files() {
    let base = tmp("files");
    let scene = scene_file(&base.join("scene"));
    let out = base.join("out");
    // Through the command line, as a user runs it.
    let cli = Cli::try_parse_from([
        "strahl",
        "converge",
        scene.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "--samplers",
        "jitter,random",
        "--spp-series",
        "1,2,4",
        "--reference-spp",
        "64",
        "--width",
        "32",
        "--threads",
        "2",
    ])
    .unwrap();
    assert_eq!(run(cli).unwrap(), 0);
    assert_eq!(
        files_in(&out),
        [
            "converge.csv",
            "converge.json",
            "converge.png",
            "equal_time.png",
            "reference.pfm"
        ]
    );
    let csv = std::fs::read_to_string(out.join("converge.csv")).unwrap();
    let lines: Vec<&str> = csv.lines().collect();
    assert_eq!(lines.len(), 1 + 2 * 3, "{csv}");
    assert!(lines[0].starts_with("sampler,spp,threshold,render_secs,rays"));
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("converge.json")).unwrap()).unwrap();
    let rows = json["rows"].as_array().unwrap();
    assert_eq!(rows.len(), 6);
    for r in rows {
        let rmse = r["rmse"].as_f64().unwrap();
        let rel = r["rel_mse"].as_f64().unwrap();
        assert!(rmse.is_finite() && rmse > 0.0, "{r}");
        assert!(rel.is_finite() && rel > 0.0, "{r}");
        assert!(r["rays"].as_u64().unwrap() >= 32 * 32);
    }
    assert_eq!(
        (json["width"].as_u64(), json["height"].as_u64()),
        (Some(32), Some(32))
    );
    let fits = json["fits"].as_array().unwrap();
    assert_eq!(fits.len(), 2);
    for f in fits {
        assert!(f["slope_rays"].as_f64().unwrap().is_finite(), "{f}");
    }
    assert_eq!(json["equal_time"]["picks"].as_array().unwrap().len(), 2);
    for png in ["converge.png", "equal_time.png"] {
        let img = image::open(out.join(png)).unwrap();
        assert!(img.width() > 100 && img.height() > 50, "{png}");
    }
    let reference = strahl::render::film::read_pfm(&out.join("reference.pfm")).unwrap();
    assert_eq!((reference.width, reference.height), (32, 32));

    // The reference read back: the same series against it, no reference.pfm written.
    let out2 = base.join("out2");
    let mut a = small_args(&scene, &out2);
    a.width = None;
    a.samplers = "jitter,adaptive".into();
    a.thresholds = "0.2,0.05,0.01".into();
    a.reference = Some(out.join("reference.pfm"));
    let rep = converge::converge(&a).unwrap();
    assert_eq!((rep.width, rep.height), (32, 32));
    assert_eq!(rep.rows.len(), 6);
    assert_eq!(rep.adaptive_vs_jitter.len(), 3);
    let jitter: Vec<_> = rep.rows.iter().filter(|r| r.sampler == "jitter").collect();
    // Same seed, same reference: the jitter rows are the first run's.
    for (r, j) in jitter.iter().zip(&rows[..3]) {
        assert!((r.rmse - j["rmse"].as_f64().unwrap()).abs() < 1e-5);
    }
    let thresholds: Vec<f32> = rep.rows.iter().filter_map(|r| r.threshold).collect();
    assert_eq!(thresholds, [0.2, 0.05, 0.01]);
    assert!(!files_in(&out2).contains(&"reference.pfm".to_string()));
    let _ = std::fs::remove_dir_all(&base);
}

/// Variance allocation in the study: `NAME+variance` rows with the series'
/// spp on average (the primary rays exactly the budget), beside the
/// uniform sampler's; a stratified pattern under it is refused.
#[test]
fn converge_runs_variance_allocation() {
    let base = tmp("variance");
    let scene = scene_file(&base.join("scene"));
    let out = base.join("out");
    let mut a = small_args(&scene, &out);
    a.samplers = "sobol,sobol+variance".into();
    a.spp_series = "4,8,16".into();
    let rep = converge::converge(&a).unwrap();
    assert_eq!(rep.rows.len(), 6);
    let names: Vec<&str> = rep.rows.iter().map(|r| r.sampler.as_str()).collect();
    assert_eq!(
        names,
        [
            "sobol",
            "sobol",
            "sobol",
            "sobol+variance",
            "sobol+variance",
            "sobol+variance"
        ]
    );
    let pixels = rep.width as u64 * rep.height as u64;
    for r in &rep.rows {
        assert_eq!(r.primary_rays, r.spp as u64 * pixels, "{r:?}");
    }
    // Past the pilot (4) the samples go elsewhere: another image.
    assert!((rep.rows[2].rmse - rep.rows[5].rmse).abs() > 1e-6);
    assert_eq!(rep.fits.len(), 2);
    a.samplers = "jitter+variance".into();
    let e = converge::converge(&a).unwrap_err().to_string();
    assert!(e.contains("progressive"), "{e}");
    let _ = std::fs::remove_dir_all(&base);
}

#[test]
fn failed_runs_write_nothing() {
    let base = tmp("failed");
    let scene = scene_file(&base.join("scene"));
    let out = base.join("out");
    // A scene that is not there.
    let a = small_args(&base.join("missing.toml"), &out);
    assert!(converge::converge(&a).is_err());
    assert!(!out.exists());
    // A reference that is not there, one that is not a float image, one of another size.
    let mut a = small_args(&scene, &out);
    a.reference = Some(base.join("missing.pfm"));
    assert!(converge::converge(&a).is_err());
    let png = base.join("ref.png");
    image::RgbImage::new(32, 32).save(&png).unwrap();
    a.reference = Some(png);
    let e = converge::converge(&a).unwrap_err().to_string();
    assert!(e.contains(".pfm or .exr"), "{e}");
    let bad = base.join("bad.pfm");
    std::fs::write(&bad, b"PF\n32 32\n-1.0\nshort").unwrap();
    a.reference = Some(bad);
    assert!(converge::converge(&a).is_err());
    let small = base.join("small.pfm");
    Film::new(16, 16).write_pfm(&small).unwrap();
    a.reference = Some(small);
    let e = converge::converge(&a).unwrap_err().to_string();
    assert!(e.contains("32 x 32") && e.contains("16 x 16"), "{e}");
    // Bad lists.
    let mut a = small_args(&scene, &out);
    a.samplers = "jitter,blue-noise".into();
    assert!(converge::converge(&a).is_err());
    let mut a = small_args(&scene, &out);
    a.spp_series = "0,1".into();
    assert!(converge::converge(&a).is_err());
    assert!(!out.exists(), "a failed run made {}", out.display());
    // An output path that is a file.
    let file = base.join("file");
    std::fs::write(&file, b"x").unwrap();
    assert!(converge::converge(&small_args(&scene, &file)).is_err());
    assert_eq!(std::fs::read(&file).unwrap(), b"x");
    let _ = std::fs::remove_dir_all(&base);
}

fn film(w: u32, h: u32, f: impl Fn(u32, u32) -> Vec3) -> Film {
    let mut m = Film::new(w, h);
    for y in 0..h {
        for x in 0..w {
            m.pixels[(y * w + x) as usize] = f(x, y);
        }
    }
    m
}

#[test]
fn imgdiff_of_images() {
    let base = tmp("imgdiff");
    std::fs::create_dir_all(&base).unwrap();
    // 8-bit: PNG and a hand-written binary PPM of the same pixels.
    let a = image::RgbImage::from_fn(8, 6, |x, y| image::Rgb([x as u8 * 30, y as u8 * 40, 7]));
    let mut b = a.clone();
    b.put_pixel(3, 2, image::Rgb([0, 0, 0]));
    b.put_pixel(0, 0, image::Rgb([255, 0, 7]));
    let (pa, pb) = (base.join("a.png"), base.join("b.png"));
    a.save(&pa).unwrap();
    b.save(&pb).unwrap();
    let ppm = base.join("a.ppm");
    let mut bytes = b"P6\n8 6\n255\n".to_vec();
    bytes.extend_from_slice(a.as_raw());
    std::fs::write(&ppm, bytes).unwrap();

    let same = converge::imgdiff(&pa, &pa, 0).unwrap();
    assert_eq!(
        (same.rmse, same.max_diff, same.differing_pixels),
        (0.0, 0.0, 0)
    );
    let same = converge::imgdiff(&pa, &ppm, 0).unwrap();
    assert_eq!(same.rmse, 0.0);
    assert_eq!(same.kind, "8-bit");
    let d = converge::imgdiff(&pa, &pb, 0).unwrap();
    assert!(d.rmse > 0.0);
    assert_eq!(d.max_diff, 255.0);
    assert_eq!(d.max_at, (0, 0));
    assert_eq!(d.differing_pixels, 2);
    assert!((d.differing_share - 2.0 / 48.0).abs() < 1e-12);
    // The border hides the corner pixel.
    let d = converge::imgdiff(&pa, &pb, 1).unwrap();
    assert_eq!((d.differing_pixels, d.pixels), (1, 6 * 4));
    assert!(converge::imgdiff(&pa, &pb, 3).is_err());

    // Float: PFM.
    let fa = film(5, 4, |x, y| Vec3::new(x as f32, y as f32, 0.5));
    let fb = film(5, 4, |x, y| {
        Vec3::new(x as f32, y as f32, 0.5 + 0.25 * (x == 4) as u8 as f32)
    });
    let (qa, qb) = (base.join("a.pfm"), base.join("b.pfm"));
    fa.write_pfm(&qa).unwrap();
    fb.write_pfm(&qb).unwrap();
    assert_eq!(converge::imgdiff(&qa, &qa, 0).unwrap().rmse, 0.0);
    let d = converge::imgdiff(&qa, &qb, 0).unwrap();
    assert_eq!(d.kind, "float");
    assert!((d.max_diff - 0.25).abs() < 1e-6);
    assert_eq!(d.differing_pixels, 4);
    let want = (4.0 * 0.0625 / 60.0f64).sqrt();
    assert!((d.rmse - want).abs() < 1e-6, "{} {want}", d.rmse);

    // EXR: the same pixels as the PFM.
    let exr = base.join("a.exr");
    let raw: Vec<f32> = fa.pixels.iter().flat_map(|p| p.to_array()).collect();
    image::Rgb32FImage::from_raw(5, 4, raw)
        .unwrap()
        .save(&exr)
        .unwrap();
    let d = converge::imgdiff(&qa, &exr, 0).unwrap();
    assert_eq!((d.kind.as_str(), d.rmse), ("float", 0.0));
    assert_eq!(converge::read_float_image(&exr).unwrap(), fa);

    // Mismatches are errors.
    let e = converge::imgdiff(&pa, &qa, 0).unwrap_err().to_string();
    assert!(e.contains("size"), "{e}");
    let wide = base.join("wide.pfm");
    film(8, 6, |_, _| Vec3::ONE).write_pfm(&wide).unwrap();
    let e = converge::imgdiff(&pa, &wide, 0).unwrap_err().to_string();
    assert!(e.contains("8-bit") && e.contains("float"), "{e}");
    assert!(converge::imgdiff(&pa, &base.join("none.png"), 0).is_err());
    assert!(converge::imgdiff(&pa, &base.join("x.jpg"), 0).is_err());
    // Through the command line, with --json.
    let cli = Cli::try_parse_from([
        "strahl",
        "imgdiff",
        pa.to_str().unwrap(),
        pb.to_str().unwrap(),
        "--ignore-border",
        "1",
        "--json",
    ])
    .unwrap();
    assert_eq!(run(cli).unwrap(), 0);
    let _ = std::fs::remove_dir_all(&base);
}

#[test]
fn tradeoffs_on_a_small_mesh() {
    let out = tmp("tradeoffs");
    let spec = strahl::measure::mesh::MeshSpec {
        name: "icosphere2".into(),
        mesh: strahl::geometry::procedural::icosphere(2, 1.0),
        view: Default::default(),
        load_secs: 0.0,
    };
    let o = strahl::measure::tradeoff::TradeoffOptions {
        res: 16,
        passes: 1,
        threads: 2,
        icosphere_levels: vec![0, 2],
        offsets: vec![0.0, 1e5],
        bunny: None,
        builders: vec![
            "binned8".into(),
            "sweep".into(),
            "median-space".into(),
            "sbvh".into(),
        ],
        ..Default::default()
    };
    let rep = strahl::measure::tradeoff::run(&spec, &out, &o).unwrap();
    assert_eq!(
        files_in(&out),
        [
            "builders.csv",
            "builders.json",
            "builders.png",
            "triangle_holes.csv",
            "triangle_tests.csv",
            "triangle_tests.json",
            "triangle_tests.png"
        ]
    );
    // 2 tests x 3 modes (4 with packet16 in an AVX-512 build); 4 cases of each.
    let modes = if strahl::measure::bench::packet16_by_default() {
        4
    } else {
        3
    };
    assert_eq!(rep.triangle_tests.len(), 2 * modes);
    assert_eq!(rep.holes.len(), 4 * 2 * modes);
    for r in &rep.triangle_tests {
        assert!(r.mrays_per_s > 0.0 && r.rays > 0);
        if r.triangle == "watertight" {
            assert_eq!(r.misses, 0, "{r:?}");
        }
    }
    assert_eq!(rep.builders.len(), 4);
    assert_eq!(rep.builders[3].builder, "sbvh");
    for b in &rep.builders {
        assert!(
            b.build_ms > 0.0 && b.sah_cost > 0.0 && b.mrays_per_s > 0.0,
            "{b:?}"
        );
    }
    let csv = std::fs::read_to_string(out.join("builders.csv")).unwrap();
    assert_eq!(csv.lines().count(), 5);
    let csv = std::fs::read_to_string(out.join("triangle_tests.csv")).unwrap();
    // a header and a row per (test, mode)
    assert_eq!(csv.lines().count(), 1 + 2 * modes);
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("builders.json")).unwrap()).unwrap();
    assert_eq!(json["builders"].as_array().unwrap().len(), 4);
    // A bad builder fails before anything is written.
    let out2 = tmp("tradeoffs-bad");
    let bad = strahl::measure::tradeoff::TradeoffOptions {
        builders: vec!["binned1".into()],
        ..o
    };
    assert!(strahl::measure::tradeoff::run(&spec, &out2, &bad).is_err());
    assert!(!out2.exists());
    let _ = std::fs::remove_dir_all(&out);
}
