//! Variance allocation (`allocation = "variance"`, issue 16): `spp` samples
//! per pixel on average, shared by the noise a pilot pass measures.
//!
//! - the budget is spent exactly (primary rays = spp x pixels), every pixel
//!   gets at least the pilot, the noisy pixels more;
//! - at equal samples the card's error against a high-sample reference is
//!   well below uniform sampling's, and it falls with spp;
//! - the image does not depend on the thread count (box and splatting
//!   filters);
//! - what it cannot do is refused: a stratified sampler, shards, a pilot
//!   outside 2..=spp, a bad scene value (naming the file and line).

use std::path::Path;
use strahl::render::sampling::SamplerKind;
use strahl::render::{self, Film, RenderOptions, Shard};
use strahl::scene::settings::Allocation;
use strahl::scene::{self, Scene};
use strahl::trace::driver::with_threads;

fn card(side: u32) -> Scene {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/card.toml");
    let mut sc = scene::load(&p).unwrap();
    sc.settings.width = side;
    sc.settings.height = side;
    sc
}

fn opts(sc: &Scene, sampler: SamplerKind, spp: u32, allocation: Allocation) -> RenderOptions {
    let mut o = RenderOptions::of(sc);
    (o.spp, o.sampler, o.allocation) = (spp, sampler, allocation);
    o
}

fn rmse(a: &Film, b: &Film) -> f64 {
    let mut s = 0.0;
    for (p, q) in a.pixels.iter().zip(&b.pixels) {
        s += (*p - *q).as_dvec3().length_squared();
    }
    (s / (a.pixels.len() * 3) as f64).sqrt()
}

const CAMERA: &str = "[camera]\neye = [0, 0, 5]\nlook_at = [0, 0, 0]\n";

const VARIANCE: Allocation = Allocation::Variance { pilot: 0 };
const PILOT4: Allocation = Allocation::Variance { pilot: 4 };

#[test]
fn the_budget_is_spent_exactly_and_where_the_noise_is() {
    let sc = card(128);
    let reference = render::render(
        &sc,
        &opts(&sc, SamplerKind::Jitter, 512, Allocation::Uniform),
        &|_| {},
        &|_| {},
    )
    .unwrap()
    .film;
    let mut ratios = Vec::new();
    let mut errs = Vec::new();
    for spp in [8u32, 12, 16] {
        let uni = render::render(
            &sc,
            &opts(&sc, SamplerKind::Sobol, spp, Allocation::Uniform),
            &|_| {},
            &|_| {},
        )
        .unwrap();
        let var = render::render(
            &sc,
            &opts(&sc, SamplerKind::Sobol, spp, PILOT4),
            &|_| {},
            &|_| {},
        )
        .unwrap();
        // The budget, exactly.
        assert_eq!(var.stats.rays.primary, spp as u64 * 128 * 128, "spp {spp}");
        assert_eq!(uni.stats.rays.primary, spp as u64 * 128 * 128, "spp {spp}");
        let sp = var
            .stats
            .allocation
            .expect("the spread of a variance render");
        assert_eq!(sp.pilot, 4);
        assert_eq!(sp.min, sp.pilot, "spp {spp}: the sky keeps the pilot");
        assert!(sp.max >= 2 * spp && sp.max <= sp.cap, "spp {spp}: {sp:?}");
        assert!(uni.stats.allocation.is_none());
        let (eu, ev) = (rmse(&uni.film, &reference), rmse(&var.film, &reference));
        eprintln!("spp {spp}: RMSE uniform {eu:.5}, variance {ev:.5} ({sp:?})");
        ratios.push(ev / eu);
        errs.push(ev);
    }
    // Measured (128 x 128, pilot 4): 0.77-0.81 of uniform sampling's error
    // (0.61 at 512 x 512, 24 spp, against a 1024-spp reference).
    assert!(
        ratios.iter().all(|&r| r < 0.85),
        "variance allocation is not better: {ratios:?}"
    );
    assert!(
        errs[0] > errs[1] && errs[1] > errs[2],
        "the error does not fall with spp: {errs:?}"
    );
}

#[test]
fn the_image_does_not_depend_on_the_thread_count() {
    let sc = card(40);
    for (sampler, filter) in [
        (SamplerKind::Sobol, None),
        (SamplerKind::Random, None),
        (
            SamplerKind::Sobol,
            Some(strahl::render::filter::FilterKind::Gaussian),
        ),
    ] {
        let mut o = opts(&sc, sampler, 10, Allocation::Variance { pilot: 4 });
        if let Some(k) = filter {
            o.filter = strahl::render::filter::Filter::new(k, None).unwrap();
        }
        let run = |t| {
            with_threads(t, || {
                render::render(&sc, &o, &|_| {}, &|_| {}).unwrap().film
            })
            .unwrap()
        };
        let one = run(1);
        assert!(one == run(2) && one == run(3), "{sampler:?} {filter:?}");
        // ... and the allocation is not the uniform image under another name.
        let uniform = RenderOptions {
            allocation: Allocation::Uniform,
            ..o
        };
        let u = render::render(&sc, &uniform, &|_| {}, &|_| {})
            .unwrap()
            .film;
        assert!(u != one, "{sampler:?} {filter:?}");
    }
}

#[test]
fn what_variance_allocation_cannot_do_is_refused() {
    let sc = card(16);
    let err = |o: &RenderOptions| {
        render::render(&sc, o, &|_| {}, &|_| {})
            .err()
            .map(|e| e.to_string())
            .unwrap_or_default()
    };
    for k in [
        SamplerKind::Hammersley,
        SamplerKind::Jitter,
        SamplerKind::Adaptive,
    ] {
        let e = err(&opts(&sc, k, 8, VARIANCE));
        assert!(e.contains("progressive sampler"), "{k:?}: {e}");
    }
    let e = err(&opts(
        &sc,
        SamplerKind::Sobol,
        8,
        Allocation::Variance { pilot: 9 },
    ));
    assert!(e.contains("pilot"), "{e}");
    let e = err(&opts(
        &sc,
        SamplerKind::Sobol,
        8,
        Allocation::Variance { pilot: 1 },
    ));
    assert!(e.contains("pilot"), "{e}");
    let e = err(&opts(&sc, SamplerKind::Sobol, 1, VARIANCE));
    assert!(e.contains("at least 2"), "{e}");
    let o = opts(&sc, SamplerKind::Sobol, 8, VARIANCE);
    let shard = render::render_shard(&sc, &o, Shard { k: 0, n: 2 }, &|_| {}, &|_| {});
    let e = shard.err().map(|e| e.to_string()).unwrap_or_default();
    assert!(e.contains("shards"), "{e}");
    // Scene files: the file and line named.
    let bad = [
        ("allocation = \"most\"", "`allocation` is"),
        (
            "allocation = \"variance\"\npilot_spp = 99",
            "`pilot_spp` takes",
        ),
        ("pilot_spp = 4", "which is not set"),
        (
            "sampler = \"jitter\"\nallocation = \"variance\"",
            "progressive",
        ),
    ];
    for (body, want) in bad {
        let sampler = if body.starts_with("sampler") {
            ""
        } else {
            "sampler = \"sobol\"\n"
        };
        let text = format!("[render]\nwidth = 8\nheight = 8\nspp = 16\n{sampler}{body}\n{CAMERA}");
        let e = scene::parse(&text, Path::new("alloc.toml"))
            .err()
            .map(|e| e.to_string())
            .unwrap_or_default();
        assert!(e.contains(want) && e.contains("alloc.toml:"), "{body}: {e}");
    }
    // And a good one.
    let ok = format!(
        "[render]\nwidth = 8\nheight = 8\nspp = 16\nsampler = \"sobol\"\nallocation = \"variance\"\npilot_spp = 8\n{CAMERA}"
    );
    let sc = scene::parse(&ok, Path::new("alloc.toml")).unwrap();
    assert_eq!(sc.settings.allocation, Allocation::Variance { pilot: 8 });
}

#[test]
fn the_sample_map_is_written_and_refused_without_the_allocation() {
    let dir = std::env::temp_dir().join(format!("strahl-test-sppmap-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let (img, map) = (dir.join("card.png"), dir.join("map.png"));
    let run = |extra: &[&str]| {
        std::process::Command::new(env!("CARGO_BIN_EXE_strahl"))
            .args([
                "render",
                "builtin:card",
                "--width",
                "32",
                "--height",
                "32",
                "--spp",
                "8",
            ])
            .args(["--sampler", "sobol", "-o"])
            .arg(&img)
            .arg("--spp-map")
            .arg(&map)
            .args(extra)
            .output()
            .expect("run strahl")
    };
    let o = run(&[]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--allocation variance"));
    assert!(
        !img.exists() && !map.exists(),
        "a refused render wrote a file"
    );
    let o = run(&["--allocation", "variance"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let m = image::open(&map).unwrap().to_luma8();
    assert_eq!(m.dimensions(), (32, 32));
    // White where the most samples went, dark where the pilot's were all.
    let (lo, hi) = m
        .pixels()
        .fold((255u8, 0u8), |(a, b), p| (a.min(p[0]), b.max(p[0])));
    assert!(hi == 255 && lo < 64, "{lo} {hi}");
    let _ = std::fs::remove_dir_all(&dir);
}
