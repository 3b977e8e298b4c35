//! The performance regression suite (`strahl perf`): the quick suite runs in
//! process and writes well-formed results, a report and a plot; a run
//! compared with itself has no regression; the verdict rule flags a drop
//! beyond the noise band and only such a drop. Nothing here depends on how
//! fast the machine is.

use clap::Parser;
use std::path::{Path, PathBuf};
use strahl::measure::perf::{self, Figure, Output, PerfOptions, Results, Status, Suite};

/// A fresh scratch folder for one test.
fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("strahl-perf-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn quick_suite() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(perf::QUICK_SUITE)
}

fn fig(median: f64, min: f64, max: f64) -> Figure {
    Figure {
        median,
        min,
        max,
        iqr: None,
    }
}

fn check_figure(v: &serde_json::Value, what: &str) {
    for k in ["median", "min", "max"] {
        let x = v[k]
            .as_f64()
            .unwrap_or_else(|| panic!("{what}.{k} missing in {v}"));
        assert!(x.is_finite() && x > 0.0, "{what}.{k} = {x}");
    }
    assert!(
        v["min"].as_f64() <= v["median"].as_f64() && v["median"].as_f64() <= v["max"].as_f64(),
        "{what}: {v}"
    );
}

/// Every line parses, has its kind's fields, and the kinds are all there.
fn check_jsonl(path: &Path) -> Vec<serde_json::Value> {
    let text = std::fs::read_to_string(path).unwrap();
    let lines: Vec<serde_json::Value> = text
        .lines()
        .map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("{l}: {e}")))
        .collect();
    assert_eq!(lines[0]["kind"], "machine", "the machine line comes first");
    let m = &lines[0];
    for k in ["cpu", "isa", "commit", "date", "suite", "reference"] {
        assert!(
            m[k].as_str().is_some_and(|s| !s.is_empty()),
            "machine.{k}: {m}"
        );
    }
    assert!(m["cores"].as_u64().unwrap() >= 1);
    assert_eq!(m["embree"].as_bool(), Some(cfg!(embree)));
    for l in &lines {
        let kind = l["kind"].as_str().expect("every line has a kind");
        match kind {
            "machine" => {}
            "case" | "growth" => {
                for k in ["case", "mesh", "set", "engine", "accel", "triangle", "mode"] {
                    assert!(
                        l[k].as_str().is_some_and(|s| !s.is_empty()),
                        "{kind}.{k}: {l}"
                    );
                }
                for k in ["triangles", "threads", "rays", "passes"] {
                    assert!(l[k].as_u64().is_some_and(|n| n >= 1), "{kind}.{k}: {l}");
                }
                check_figure(&l["mrays_per_s"], "mrays_per_s");
                check_figure(&l["ratio"], "ratio");
                check_figure(&l["reference"]["mrays_per_s"], "reference.mrays_per_s");
                let re = l["reference"]["engine"].as_str().unwrap();
                assert_eq!(re, if cfg!(embree) { "embree" } else { "strahl" }, "{l}");
                assert!(l["reference"]["mode"].as_str().is_some());
                assert_eq!(
                    l["pass_ratios"].as_array().unwrap().len() as u64,
                    l["passes"].as_u64().unwrap()
                );
                if kind == "growth" {
                    assert!(l["build_ms"].as_f64().is_some_and(|x| x > 0.0), "{l}");
                    assert!(l["bytes_per_tri"].as_f64().is_some_and(|x| x > 0.0), "{l}");
                    assert!(l["family"].as_str().is_some(), "{l}");
                }
            }
            "fit" => {
                assert!(l["family"].as_str().is_some() && l["engine"].as_str().is_some());
                assert!(
                    l["build_exponent"].as_f64().is_some_and(f64::is_finite),
                    "{l}"
                );
                assert!(!l["slopes"].as_array().unwrap().is_empty());
            }
            "skipped" => assert!(l["reason"].as_str().is_some()),
            other => panic!("unknown kind {other}"),
        }
    }
    lines
}

#[test]
fn quick_suite_writes_results_report_and_plot() {
    let dir = scratch("quick");
    let out = dir.to_string_lossy().into_owned();
    let suite = quick_suite().to_string_lossy().into_owned();
    let cli = strahl::cli::Cli::try_parse_from([
        "strahl", "perf", "--suite", &suite, "--save", "base", "--out", &out,
    ])
    .unwrap();
    let t = std::time::Instant::now();
    assert_eq!(strahl::cli::run(cli).unwrap(), 0);
    eprintln!("quick suite: {:.1} s", t.elapsed().as_secs_f64());

    let o = Output::new(&dir);
    let base = o.result("base");
    let latest = o.result(perf::LATEST);
    assert_eq!(
        std::fs::read(&base).unwrap(),
        std::fs::read(&latest).unwrap()
    );
    let lines = check_jsonl(&base);
    let s = Suite::load(&quick_suite()).unwrap();
    let count = |k: &str| lines.iter().filter(|l| l["kind"] == k).count();
    assert_eq!(count("case"), s.cases.len(), "every quick case runs");
    let g = s.growth.as_ref().unwrap();
    let engines = if cfg!(embree) { 3 } else { 2 };
    assert_eq!(count("growth"), g.meshes.len() * g.sets.len() * engines);
    assert_eq!(count("fit"), 2 * engines, "two families");
    let report = std::fs::read_to_string(o.report()).unwrap();
    for want in [
        "## Cases",
        "## Growth",
        "### Fits",
        "growth.png",
        "terrain64-primary-bvh4",
    ] {
        assert!(report.contains(want), "REPORT.md lacks {want}");
    }
    let png = std::fs::read(o.plot()).unwrap();
    assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
    let img = image::load_from_memory(&png).unwrap();
    assert!(img.width() >= 800 && img.height() >= 600);

    // The same results against the just-saved baseline: no regression.
    let r = perf::load_results(&base).unwrap();
    let vs = perf::compare(&r, &r);
    assert_eq!(vs.len(), s.cases.len());
    assert!(
        vs.iter()
            .all(|v| v.status == Status::Same && v.change == Some(0.0)),
        "{vs:?}"
    );
    let cli = strahl::cli::Cli::try_parse_from([
        "strahl",
        "perf",
        "--from",
        "base",
        "--against",
        "base",
        "--out",
        &out,
    ])
    .unwrap();
    assert_eq!(strahl::cli::run(cli).unwrap(), 0);
    assert!(
        std::fs::read_to_string(o.report())
            .unwrap()
            .contains("No regression beyond the noise band")
    );

    // A synthetic 30% drop of one case fails the command and names it. The
    // figures are set, not measured, so the band is known (2%).
    // Both the ratio and the absolute Mrays/s drop: the verdict reads the
    // ratio with Embree as the reference, the Mrays/s without.
    let m = r.cases[0].ratio.median;
    let a = r.cases[0].mrays_per_s.median;
    let mut tight: Results = r.clone();
    tight.cases[0].ratio = fig(m, 0.995 * m, 1.005 * m);
    tight.cases[0].mrays_per_s = fig(a, 0.995 * a, 1.005 * a);
    let mut slow: Results = r.clone();
    slow.cases[0].ratio = fig(0.7 * m, 0.7 * 0.995 * m, 0.7 * 1.005 * m);
    slow.cases[0].mrays_per_s = fig(0.7 * a, 0.7 * 0.995 * a, 0.7 * 1.005 * a);
    let name = slow.cases[0].case.clone();
    perf::save_results(&o.result("tight"), &tight).unwrap();
    perf::save_results(&o.result("slow"), &slow).unwrap();
    let mut args = PerfOptions::new(&dir);
    args.from = Some("slow".into());
    args.against = Some("tight".into());
    assert_eq!(perf::run(args).unwrap(), 1);
    let report = std::fs::read_to_string(o.report()).unwrap();
    assert!(
        report.contains("REGRESSION") && report.contains(&name),
        "{report}"
    );
    // A drop inside the band passes.
    let mut near = tight.clone();
    near.cases[0].ratio = fig(0.99 * m, 0.99 * 0.995 * m, 0.99 * 1.005 * m);
    near.cases[0].mrays_per_s = fig(0.99 * a, 0.99 * 0.995 * a, 0.99 * 1.005 * a);
    perf::save_results(&o.result("near"), &near).unwrap();
    let mut args = PerfOptions::new(&dir);
    args.from = Some("near".into());
    args.against = Some("tight".into());
    assert_eq!(perf::run(args).unwrap(), 0);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn verdicts_follow_the_noise_band() {
    // Baseline ratio 1.0 with a 6% spread.
    let base = fig(1.0, 0.97, 1.03);
    // A 30% drop is a regression.
    let (s, change, band) = perf::judge(&base, &fig(0.7, 0.69, 0.71), 0.02);
    assert_eq!(s, Status::Regression);
    assert!((change + 0.3).abs() < 1e-12 && (band - 0.06).abs() < 1e-12);
    // A 4% drop inside the 6% band is not.
    assert_eq!(
        perf::judge(&base, &fig(0.96, 0.95, 0.97), 0.02).0,
        Status::Same
    );
    // The wider spread of the two counts: a quiet baseline, a noisy run.
    let quiet = fig(1.0, 0.995, 1.005);
    assert_eq!(
        perf::judge(&quiet, &fig(0.9, 0.8, 1.0), 0.02).0,
        Status::Same
    );
    assert_eq!(
        perf::judge(&quiet, &fig(0.9, 0.89, 0.91), 0.02).0,
        Status::Regression
    );
    // Never narrower than the smallest band.
    assert_eq!(
        perf::judge(&quiet, &fig(0.985, 0.985, 0.985), 0.02).0,
        Status::Same
    );
    assert_eq!(
        perf::judge(&quiet, &fig(0.97, 0.97, 0.97), 0.02).0,
        Status::Regression
    );
    // A rise beyond the band is reported as faster, never as a failure.
    assert_eq!(
        perf::judge(&base, &fig(1.3, 1.29, 1.31), 0.02).0,
        Status::Faster
    );
    assert_eq!(perf::noise_band(&base, &quiet, 0.1), 0.1);
}

#[test]
fn suite_errors_name_the_file() {
    let p = Path::new("perf/bad.toml");
    let bad = |text: &str| perf::Suite::parse(text, p).unwrap_err().to_string();
    let ok = "[[case]]\nname = \"a\"\nmesh = \"builtin:terrain:8\"\nset = \"primary\"\n";
    assert!(perf::Suite::parse(ok, p).is_ok());
    for (text, want) in [
        (format!("{ok}colour = 1\n"), "colour"),
        ("[settings]\npasess = 3\n".to_string(), "pasess"),
        (ok.replace("primary", "secondary"), "secondary"),
        (ok.replace("terrain:8", "teapot"), "teapot"),
        (format!("{ok}mode = \"warp\"\n"), "warp"),
        (format!("{ok}accel = \"kd\"\n"), "kd"),
        (
            format!("{ok}[[case]]\nname = \"a\"\nmesh = \"builtin:box\"\nset = \"random\"\n"),
            "twice",
        ),
        (
            "[settings]\npasses = 0\n[growth]\nmeshes = [\"builtin:icosphere:2\"]\n".to_string(),
            "passes",
        ),
        (
            "[growth]\nmeshes = [\"builtin:icosphere:99\"]\n".to_string(),
            "icosphere:99",
        ),
        ("".to_string(), "no [[case]]"),
        ("[[case]]\nname = \"a\"\n".to_string(), "mesh"),
    ] {
        let e = bad(&text);
        assert!(
            e.contains("perf/bad.toml") && e.contains(want),
            "{want}: {e}"
        );
    }
    let e = perf::Suite::load(Path::new("perf/none.toml"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("perf/none.toml"), "{e}");
    let e = perf::load_results(Path::new("perf/results/none.jsonl"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("none.jsonl"), "{e}");
}

#[test]
fn missing_meshes_are_skipped_and_results_round_trip() {
    let text = "[settings]\npasses = 2\nres = 16\nthreads = 1\n\
        [[case]]\nname = \"tiny\"\nmesh = \"builtin:icosphere:1\"\nset = \"primary\"\n\
        [[case]]\nname = \"gone\"\nmesh = \"no/such/mesh.obj\"\nset = \"primary\"\n";
    let suite = perf::Suite::parse(text, Path::new("inline.toml")).unwrap();
    let r = perf::run_suite(&suite, &perf::RunOptions::default()).unwrap();
    assert_eq!(r.cases.len(), 1);
    assert_eq!(r.skipped.len(), 1);
    assert!(r.skipped[0].reason.contains("no/such/mesh.obj"));
    let back = Results::from_jsonl(&r.to_jsonl(), Path::new("x.jsonl")).unwrap();
    assert_eq!(back.machine, r.machine);
    assert_eq!(back.skipped, r.skipped);
    assert_eq!(back.cases.len(), r.cases.len());
    let close = |a: f64, b: f64| (a - b).abs() <= 1e-12 * a.abs().max(b.abs());
    for (b, c) in back.cases.iter().zip(&r.cases) {
        assert_eq!(
            (&b.case, &b.mesh, &b.set, b.rays, &b.reference.engine),
            (&c.case, &c.mesh, &c.set, c.rays, &c.reference.engine)
        );
        assert!(
            close(b.ratio.median, c.ratio.median) && close(b.mrays_per_s.max, c.mrays_per_s.max)
        );
    }
    // Against a baseline that lacks a case, and one that has a case this run skipped.
    let vs = perf::compare(&r, &r);
    assert_eq!(vs.len(), 1);
    let mut base = r.clone();
    let mut gone = base.cases[0].clone();
    gone.case = "gone".into();
    base.cases.push(gone);
    base.cases[0].case = "renamed".into();
    let vs = perf::compare(&r, &base);
    let status = |n: &str| vs.iter().find(|v| v.case == n).unwrap().status;
    assert_eq!(status("tiny"), Status::New);
    assert_eq!(status("gone"), Status::Skipped);
    assert_eq!(status("renamed"), Status::Missing);
    // A differently measured case is not judged.
    let mut other = r.clone();
    other.cases[0].rays += 1;
    assert_eq!(perf::compare(&r, &other)[0].status, Status::Changed);
    // A malformed line is an error naming the file and line.
    let e = Results::from_jsonl(
        &format!("{}{{\"kind\": \"case\"}}\n", r.to_jsonl()),
        Path::new("x.jsonl"),
    )
    .unwrap_err()
    .to_string();
    assert!(e.starts_with("x.jsonl:"), "{e}");
}

/// A tiny run (one case, two passes), as a template for synthetic runs.
fn tiny_run() -> Results {
    let text = "[settings]\npasses = 2\nres = 16\nthreads = 1\n\
        [[case]]\nname = \"tiny\"\nmesh = \"builtin:icosphere:1\"\nset = \"primary\"\n";
    let suite = perf::Suite::parse(text, Path::new("inline.toml")).unwrap();
    perf::run_suite(&suite, &perf::RunOptions::default()).unwrap()
}

/// `r` as a run timed against strahl's own bvh2 kernel, with the case at
/// `case` Mrays/s and the reference at `reference` Mrays/s (tight figures).
fn own_reference(r: &Results, case: f64, reference: f64) -> Results {
    let mut r = r.clone();
    r.machine.embree = false;
    r.machine.reference = "strahl bvh2 single (same triangle test)".into();
    let c = &mut r.cases[0];
    c.reference.engine = "strahl".into();
    c.reference.accel = "bvh2".into();
    c.reference.mode = "single".into();
    c.mrays_per_s = fig(case, 0.99 * case, 1.01 * case);
    c.reference.mrays_per_s = fig(reference, 0.99 * reference, 1.01 * reference);
    let ratio = case / reference;
    c.ratio = fig(ratio, 0.99 * ratio, 1.01 * ratio);
    r
}

#[test]
fn a_moved_yardstick_does_not_move_the_verdict() {
    let r = tiny_run();
    // Unchanged case, reference slowed by half: the ratio doubles, but the
    // case is judged on its Mrays/s: same, with the reference's change shown.
    let before = own_reference(&r, 3.0, 6.0);
    let after = own_reference(&r, 3.0, 3.0);
    let v = &perf::compare(&after, &before)[0];
    assert_eq!(v.judged, perf::Judged::Absolute);
    assert_eq!(v.status, Status::Same, "{v:?}");
    assert!((v.reference_change.unwrap() + 0.5).abs() < 1e-12, "{v:?}");
    let table = perf::verdict_table(std::slice::from_ref(v)).markdown();
    assert!(
        table.contains("-50.0%") && table.contains("Mrays/s"),
        "{table}"
    );
    let note = perf::reference_note(&before, &after).unwrap();
    assert!(
        note.contains("strahl's own code") && note.contains("--baseline-bin"),
        "{note}"
    );
    // The case slowed as much as its reference: the ratio is unchanged, the
    // Mrays/s say regression.
    let slowed = own_reference(&r, 2.1, 4.2);
    let v = &perf::compare(&slowed, &before)[0];
    assert_eq!(v.status, Status::Regression, "{v:?}");
    // Absolute figures of another CPU are not comparable.
    let mut elsewhere = after.clone();
    elsewhere.machine.cpu = "another CPU".into();
    assert_eq!(
        perf::compare(&elsewhere, &before)[0].status,
        Status::NotComparable
    );
    assert!(
        perf::reference_note(&before, &elsewhere)
            .unwrap()
            .contains("not comparable")
    );
    // With Embree on both sides the ratio is judged, as before.
    let mut eb = r.clone();
    eb.machine.embree = true;
    eb.cases[0].reference.engine = "embree".into();
    let v = &perf::compare(&eb, &eb)[0];
    assert_eq!((v.judged, v.status), (perf::Judged::Ratio, Status::Same));
    assert!(perf::reference_note(&eb, &eb).is_none());
}

#[test]
fn ab_judges_new_over_old_per_pass() {
    // A case slowed by 30% while its (former) reference slowed equally: the
    // A/B verdict reads only new/old of the case itself, pass by pass.
    let old = [10.0, 10.4, 9.7, 10.1, 9.9];
    let drift = [1.0, 0.8, 1.1, 0.9, 1.0]; // the machine's load, the same for both sides of a pass
    let ratios: Vec<f64> = old
        .iter()
        .zip(drift)
        .map(|(o, d)| (0.7 * o * d) / (o * d))
        .collect();
    let (s, change, band) = perf::judge_ab(&ratios, 0.02);
    assert_eq!(s, Status::Regression);
    assert!(
        (change + 0.3).abs() < 1e-9 && (band.0 + 0.3).abs() < 1e-9 && (band.1 + 0.3).abs() < 1e-9
    );
    // Unchanged under the same drift: same.
    let same: Vec<f64> = [1.01, 0.99, 1.0, 1.005, 0.995].to_vec();
    assert_eq!(perf::judge_ab(&same, 0.02).0, Status::Same);
    // A noisy series widens the band: a 10% drop whose band reaches 0 is same.
    let noisy = [0.9, 0.6, 1.2, 0.9, 1.0];
    assert_eq!(perf::judge_ab(&noisy, 0.02).0, Status::Same);
    // A rise is faster only when the whole band clears the smallest band.
    assert_eq!(
        perf::judge_ab(&[1.3, 1.25, 1.35, 1.3], 0.02).0,
        Status::Faster
    );
    assert_eq!(
        perf::judge_ab(&[1.3, 1.01, 1.35, 1.0], 0.02).0,
        Status::Same
    );
}

#[test]
fn ab_runs_the_binary_against_itself() {
    let dir = scratch("ab");
    let suite = dir.join("tiny.toml");
    std::fs::write(
        &suite,
        "[settings]\npasses = 5\nres = 32\nthreads = 1\nmin_band = 0.3\n\
         [[case]]\nname = \"ico-primary\"\nmesh = \"builtin:icosphere:2\"\nset = \"primary\"\n\
         [[case]]\nname = \"ico-shadow-packet\"\nmesh = \"builtin:icosphere:2\"\nset = \"shadow\"\nmode = \"packet\"\n\
         [[case]]\nname = \"gone\"\nmesh = \"no/such/mesh.obj\"\nset = \"primary\"\n",
    )
    .unwrap();
    let bin = PathBuf::from(env!("CARGO_BIN_EXE_strahl"));
    let mut a = PerfOptions::new(&dir);
    a.suite = suite.clone();
    a.baseline = Some(perf::Baseline::Bin(bin.clone()));
    a.new_bin = Some(bin.clone());
    // Against itself: every verdict same (the test's smallest band is wide:
    // a tiny case on a shared machine), bands reported.
    assert_eq!(perf::run(a.clone()).unwrap(), 0);
    let text = std::fs::read_to_string(dir.join("ab.jsonl")).unwrap();
    let lines: Vec<serde_json::Value> = text
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(lines[0]["kind"], "ab");
    assert_eq!(lines[0]["old"], lines[0]["new"], "one build on both sides");
    assert_eq!(lines[0]["old"]["protocol"], 1);
    assert_eq!(lines.len(), 4);
    for l in &lines[1..3] {
        assert_eq!(l["kind"], "abcase");
        assert_eq!(l["status"], "same", "{l}");
        let (lo, hi, ch) = (
            l["band"][0].as_f64().unwrap(),
            l["band"][1].as_f64().unwrap(),
            l["change"].as_f64().unwrap(),
        );
        assert!(lo <= ch && ch <= hi, "the band holds the median: {l}");
        assert_eq!(l["pass_ratios"].as_array().unwrap().len(), 5);
        assert!(l["old"]["median"].as_f64().unwrap() > 0.0, "{l}");
        assert_eq!(l["note"], "", "same rays, same answers: {l}");
    }
    assert_eq!(lines[3]["status"], "skipped");
    let md = std::fs::read_to_string(dir.join("AB.md")).unwrap();
    assert!(
        md.contains("No regression") && md.contains("ico-shadow-packet") && md.contains(" .. "),
        "{md}"
    );
    // A binary that does not speak the protocol is named as such.
    if Path::new("/bin/echo").exists() {
        let mut b = a.clone();
        b.baseline = Some(perf::Baseline::Bin("/bin/echo".into()));
        let e = perf::run(b).unwrap_err().to_string();
        assert!(e.contains("does not speak the A/B protocol"), "{e}");
    }
    // An unknown revision is an error before anything is built.
    let e = perf::resolve_rev(
        Path::new(env!("CARGO_MANIFEST_DIR")),
        "no-such-rev-of-strahl",
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("unknown revision"), "{e}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn history_plots_and_tables_saved_runs() {
    let dir = scratch("history");
    let runs = dir.join("runs");
    std::fs::create_dir_all(&runs).unwrap();
    let r = tiny_run();
    // Five runs of commits unknown to git (ordered by date), the fourth slower.
    for (i, speed) in [3.0, 3.02, 2.98, 2.0, 2.01].iter().enumerate() {
        let mut x = own_reference(&r, *speed, 6.0);
        x.machine.commit = format!("c0ffee{i}");
        x.machine.date = format!("2026-01-0{}T00:00:00Z", i + 1);
        perf::save_results(&runs.join(format!("c0ffee{i}.jsonl")), &x).unwrap();
    }
    std::fs::write(runs.join("ab.jsonl"), "{\"kind\":\"ab\"}\n").unwrap();
    let mut a = PerfOptions::new(dir.join("out"));
    a.history = Some(runs.clone());
    a.last = 4;
    assert_eq!(perf::run(a).unwrap(), 0);
    let png = std::fs::read(dir.join("out/history.png")).unwrap();
    assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
    let md = std::fs::read_to_string(dir.join("out/HISTORY.md")).unwrap();
    assert!(!md.contains("| c0ffee0 "), "only the last 4 rows: {md}");
    for want in [
        "c0ffee1",
        "c0ffee4",
        "REGRESSION -32.9%",
        "same",
        "history.png",
    ] {
        assert!(md.contains(want), "{want}: {md}");
    }
    let pts = perf::load_history(&runs).unwrap();
    assert_eq!(pts.len(), 5, "the A/B file is not a saved run");
    assert_eq!(pts[3].commit(), "c0ffee3");
    let _ = std::fs::remove_dir_all(&dir);
}
