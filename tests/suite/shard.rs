//! Sharded renders (issue 17): the merge of a render's shards is the
//! render in one process, bit for bit, for every sampler, filter (box,
//! tent, Gaussian splatting across tiles), adaptive sampling, and N in
//! {1, 2, 3, 7, the tile count}; the same through the binary (PNG and PFM
//! bytes); mismatched, missing, duplicated, truncated and corrupt parts
//! give a clear error and write nothing; a sharded `strahl converge`
//! merges into the files one run writes.

use std::path::{Path, PathBuf};
use std::process::Command;
use strahl::io::part::Shard;
use strahl::render::filter::{Filter, FilterKind};
use strahl::render::sampling::SamplerKind;
use strahl::render::tracer::SceneAccel;
use strahl::render::{RenderOptions, render_shard_with, render_with, shard, tile_count};
use strahl::scene::{self, Scene};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn tmp(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("strahl-test-shard-{}-{tag}", std::process::id()));
    std::fs::remove_dir_all(&d).ok();
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn bits(film: &strahl::render::Film) -> Vec<u32> {
    film.pixels
        .iter()
        .flat_map(|p| [p.x.to_bits(), p.y.to_bits(), p.z.to_bits()])
        .collect()
}

/// Render `opts` in one process and in `n` shards (each written as a part
/// file and merged): the films' bits must be equal.
fn check(scene: &Scene, hash: u64, accel: &SceneAccel, opts: &RenderOptions, n: u32, dir: &Path) {
    let whole = render_with(scene, accel, opts, &|_| {}, &|_| {})
        .unwrap()
        .film;
    let mut paths = Vec::new();
    for k in (0..n).rev() {
        let s = Shard { k, n };
        let part = render_shard_with(scene, accel, opts, s, &|_| {}, &|_| {}).unwrap();
        let p = dir.join(format!("part-{k}.strahl"));
        shard::write(
            &p,
            &shard::header(&scene.path, hash, &scene.film, opts, s),
            &part.tiles,
        )
        .unwrap();
        paths.push(p);
    }
    let merged = shard::merge(&paths).unwrap();
    let what = format!(
        "{} {:?} {} r={} in {n} shards",
        opts.sampler.name(),
        opts.filter.kind,
        opts.spp,
        opts.filter.radius
    );
    assert_eq!(merged.shards, n, "{what}");
    assert_eq!(
        (merged.film.width, merged.film.height),
        (opts.width, opts.height)
    );
    assert!(
        bits(&merged.film) == bits(&whole),
        "{what}: the merged image differs"
    );
}

#[test]
fn merged_images_equal_one_process_renders_bit_for_bit() {
    let dir = tmp("lib");
    // 72 x 40: 5 x 3 tiles, the last column and row partial.
    let (w, h) = (72, 40);
    let tiles = tile_count(w, h) as u32;
    assert_eq!(tiles, 15);
    let mut runs = 0;
    for name in ["distribution", "card"] {
        let path = root().join(format!("scenes/{name}.toml"));
        let (scene, hash) = scene::load_hashed(&path).unwrap();
        let accel = SceneAccel::build(&scene).unwrap();
        let mut base = RenderOptions::of(&scene);
        (base.width, base.height, base.spp, base.max_depth) = (w, h, 2, 3);
        let filters = [
            Filter::default(),
            Filter::new(FilterKind::Box, Some(1.0)).unwrap(),
            Filter::new(FilterKind::Tent, None).unwrap(),
            Filter::new(FilterKind::Gaussian, None).unwrap(),
            Filter::new(FilterKind::Gaussian, Some(4.0)).unwrap(),
        ];
        for sampler in SamplerKind::ALL.iter().copied() {
            for filter in filters {
                if sampler == SamplerKind::Adaptive && !filter.is_pixel_box() {
                    continue;
                }
                // Every N on one scene; 3 and the tile count on the other.
                let ns: &[u32] = if name == "distribution" {
                    &[1, 2, 3, 7, tiles]
                } else {
                    &[3, tiles]
                };
                for &n in ns {
                    let mut o = base;
                    o.sampler = sampler;
                    o.filter = filter;
                    o.seed = 7;
                    check(&scene, hash, &accel, &o, n, &dir);
                    runs += 1;
                }
            }
        }
    }
    assert!(runs >= 60, "{runs} cases");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn more_shards_than_tiles_is_an_error() {
    let scene = scene::load(Path::new("builtin:card")).unwrap();
    let accel = SceneAccel::build(&scene).unwrap();
    let mut o = RenderOptions::of(&scene);
    (o.width, o.height, o.spp) = (20, 20, 1);
    let e = render_shard_with(&scene, &accel, &o, Shard { k: 0, n: 5 }, &|_| {}, &|_| {})
        .unwrap_err()
        .to_string();
    assert!(e.contains("4 tiles") && e.contains("at most 4"), "{e}");
}

fn strahl(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_strahl"))
        .args(args)
        .output()
        .expect("run strahl")
}

fn ok(args: &[&str]) -> String {
    let o = strahl(args);
    assert!(
        o.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn names(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

/// Through the binary: `render --shard` and `merge` give the PNG and PFM
/// bytes of `render`; bad sets of parts fail with a clear message and
/// write nothing (an existing output stays as it was).
#[test]
fn the_binary_merges_and_refuses_bad_parts() {
    let dir = tmp("cli");
    let d = |n: &str| dir.join(n).to_string_lossy().into_owned();
    let common = [
        "--width",
        "40",
        "--height",
        "24",
        "--spp",
        "2",
        "--filter",
        "gaussian",
        "--threads",
        "2",
    ];
    let mut a = vec!["render", "builtin:card", "-o"];
    let (one_png, one_pfm) = (d("one.png"), d("one.pfm"));
    a.extend([one_png.as_str(), "--hdr", one_pfm.as_str()]);
    a.extend(common);
    ok(&a);
    let parts: Vec<String> = (0..3).map(|k| d(&format!("part-{k}.strahl"))).collect();
    for (k, p) in parts.iter().enumerate() {
        let s = format!("{k}/3");
        let mut a = vec![
            "render",
            "builtin:card",
            "--shard",
            s.as_str(),
            "-o",
            p.as_str(),
        ];
        a.extend(common);
        let out = ok(&a);
        assert!(out.contains(&format!("shard {k}/3")), "{out}");
    }
    let (m_png, m_pfm) = (d("merged.png"), d("merged.pfm"));
    let mut a = vec!["merge"];
    a.extend(parts.iter().map(String::as_str));
    a.extend(["-o", m_png.as_str(), "--hdr", m_pfm.as_str()]);
    let out = ok(&a);
    assert!(out.contains("merged from 3 shards (6 tiles)"), "{out}");
    assert!(std::fs::read(&m_png).unwrap() == std::fs::read(&one_png).unwrap());
    assert!(std::fs::read(&m_pfm).unwrap() == std::fs::read(&one_pfm).unwrap());

    // Bad sets: another spp (mismatched), shard 2 of 3 absent, shard 1
    // twice, a truncated part, a corrupt part, and parts of another split.
    let other = d("other-spp.strahl");
    let mut a = vec![
        "render",
        "builtin:card",
        "--shard",
        "2/3",
        "-o",
        other.as_str(),
    ];
    let mut spp3 = common;
    spp3[5] = "3";
    assert_eq!(spp3[4], "--spp");
    a.extend(spp3);
    ok(&a);
    let bytes = std::fs::read(&parts[2]).unwrap();
    let cut = d("cut.strahl");
    std::fs::write(&cut, &bytes[..bytes.len() - 100]).unwrap();
    let mut flipped = bytes.clone();
    let i = bytes.len() / 2;
    flipped[i] ^= 1;
    let bad = d("flipped.strahl");
    std::fs::write(&bad, &flipped).unwrap();
    let split = d("split.strahl");
    let mut a = vec![
        "render",
        "builtin:card",
        "--shard",
        "1/2",
        "-o",
        split.as_str(),
    ];
    a.extend(common);
    ok(&a);
    let (p0, p1) = (parts[0].as_str(), parts[1].as_str());
    let cases: Vec<(Vec<&str>, &str)> = vec![
        (vec![p0, p1, other.as_str()], "spp is '2' there, '3' here"),
        (vec![p0, p1], "1 of 3 shards missing: 2/3"),
        (vec![p0, p1, p1, parts[2].as_str()], "shard 1/3 given twice"),
        (vec![p0, p1, cut.as_str()], "truncated part file"),
        (vec![p0, p1, bad.as_str()], "corrupt part file"),
        (vec![p0, split.as_str()], "different splits"),
    ];
    let out = d("out.png");
    let keep = b"an existing image".to_vec();
    let before = names(&dir);
    for (set, want) in &cases {
        std::fs::write(&out, &keep).unwrap();
        let mut a = vec!["merge"];
        a.extend(set.iter().copied());
        a.extend(["-o", out.as_str(), "--hdr", m_pfm.as_str()]);
        let mpfm = std::fs::read(&m_pfm).unwrap();
        let r = strahl(&a);
        let err = String::from_utf8_lossy(&r.stderr);
        assert_eq!(r.status.code(), Some(2), "{set:?}: {err}");
        assert!(err.contains(want), "{set:?}: `{err}` lacks `{want}`");
        assert_eq!(std::fs::read(&out).unwrap(), keep, "{set:?} wrote {out}");
        assert_eq!(
            std::fs::read(&m_pfm).unwrap(),
            mpfm,
            "{set:?} wrote the PFM"
        );
        let mut now = names(&dir);
        now.retain(|n| n != "out.png");
        let mut was = before.clone();
        was.retain(|n| n != "out.png");
        assert_eq!(now, was, "{set:?} left files behind");
    }
    // A shard's output must be a part file.
    let r = strahl(&[
        "render",
        "builtin:card",
        "--shard",
        "0/2",
        "-o",
        out.as_str(),
    ]);
    assert_eq!(r.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&r.stderr).contains(".strahl"));
    std::fs::remove_dir_all(&dir).ok();
}

fn csv_without_times(p: &Path) -> Vec<String> {
    std::fs::read_to_string(p)
        .unwrap()
        .lines()
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            // render_secs is the fourth column: measured per render.
            f.iter()
                .enumerate()
                .filter(|(i, _)| *i != 3)
                .map(|(_, v)| *v)
                .collect::<Vec<_>>()
                .join(",")
        })
        .collect()
}

/// `strahl converge --shard K/N` in 2 shards and `--merge`: the same files
/// as one run, the same rows but the times, the same reference bits; a
/// missing part is an error that writes nothing.
#[test]
fn sharded_converge_merges_into_one_runs_files() {
    let dir = tmp("converge");
    let scene = dir.join("ball.toml");
    std::fs::write(&scene, include_str!("../data/scenes/converge-ball.toml")).unwrap();
    let sc = scene.to_string_lossy().into_owned();
    let args = [
        "--samplers",
        "jitter,adaptive",
        "--spp-series",
        "1,2",
        "--thresholds",
        "0.1",
        "--reference-spp",
        "8",
        "--width",
        "24",
        "--threads",
        "2",
    ];
    let one = dir.join("one");
    let one_s = one.to_string_lossy().into_owned();
    let mut a = vec!["converge", sc.as_str(), "-o", one_s.as_str()];
    a.extend(args);
    ok(&a);
    let sh = dir.join("sharded");
    let sh_s = sh.to_string_lossy().into_owned();
    for k in 0..2 {
        let s = format!("{k}/2");
        let mut a = vec![
            "converge",
            sc.as_str(),
            "-o",
            sh_s.as_str(),
            "--shard",
            s.as_str(),
        ];
        a.extend(args);
        ok(&a);
    }
    assert_eq!(
        names(&sh),
        ["converge-part-0-of-2.strahl", "converge-part-1-of-2.strahl"]
    );
    // A missing part: an error, nothing written.
    let part1 = sh.join("converge-part-1-of-2.strahl");
    let saved = std::fs::read(&part1).unwrap();
    std::fs::remove_file(&part1).unwrap();
    let r = strahl(&["converge", "--merge", sh_s.as_str()]);
    let err = String::from_utf8_lossy(&r.stderr);
    assert_eq!(r.status.code(), Some(2), "{err}");
    assert!(err.contains("1 of 2 shards missing: 1/2"), "{err}");
    assert_eq!(names(&sh), ["converge-part-0-of-2.strahl"]);
    std::fs::write(&part1, saved).unwrap();
    ok(&["converge", "--merge", sh_s.as_str()]);
    let mut want = names(&one);
    want.extend([
        "converge-part-0-of-2.strahl".into(),
        "converge-part-1-of-2.strahl".into(),
    ]);
    want.sort();
    assert_eq!(names(&sh), want);
    assert_eq!(
        csv_without_times(&one.join("converge.csv")),
        csv_without_times(&sh.join("converge.csv"))
    );
    assert!(
        std::fs::read(one.join("reference.pfm")).unwrap()
            == std::fs::read(sh.join("reference.pfm")).unwrap()
    );
    std::fs::remove_dir_all(&dir).ok();
}
