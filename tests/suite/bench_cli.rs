//! `strahl bench` as a user runs it: the sets read from ray files
//! (`--rays DIR`, the protocol's files, written by strahl or by another
//! program) give the same table as the sets strahl makes itself, and with
//! Embree both accuracy pairs are measured, each against its own Embree
//! scene.

use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::Command;

fn strahl(args: &[&str]) -> (i32, String, String) {
    let o = Command::new(env!("CARGO_BIN_EXE_strahl"))
        .args(args)
        .output()
        .expect("run strahl");
    (
        o.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&o.stdout).into_owned(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

fn temp_dir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("strahl-bench-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn json_lines(out: &str) -> Vec<Value> {
    out.lines()
        .map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("{e}: {l}")))
        .collect()
}

/// A timed row: (set, engine, triangle, mode, rays).
type Row = (String, String, String, String, u64);
/// A summary row: (set, strahl's triangle test, agreement with Embree).
type Agreement = (String, String, f64);

/// The timed rows and the summaries' agreement.
fn table(lines: &[Value]) -> (Vec<Row>, Vec<Agreement>) {
    let mut rows = Vec::new();
    let mut agree = Vec::new();
    for l in lines {
        if l.get("summary").is_some() {
            agree.push((
                l["set"].as_str().unwrap().to_string(),
                l["triangle"].as_str().unwrap().to_string(),
                l["agreement"].as_f64().unwrap(),
            ));
        } else if l.get("set").is_some() {
            rows.push((
                l["set"].as_str().unwrap().to_string(),
                l["engine"].as_str().unwrap().to_string(),
                l["triangle"].as_str().unwrap().to_string(),
                l["mode"].as_str().unwrap().to_string(),
                l["rays"].as_u64().unwrap(),
            ));
        }
    }
    (rows, agree)
}

fn bench_args<'a>(extra: &[&'a str]) -> Vec<&'a str> {
    let mut v = vec![
        "bench",
        "builtin:icosphere:2",
        "--res",
        "24",
        "--passes",
        "1",
        "--json",
    ];
    if cfg!(embree) {
        v.extend(["--vs", "embree"]);
    }
    v.extend_from_slice(extra);
    v
}

#[test]
fn ray_files_give_the_same_table_as_made_sets() {
    let dir = temp_dir("same");
    let d = dir.to_str().unwrap();
    let (rc, _, err) = strahl(&["rays", "builtin:icosphere:2", "--res", "24", "-o", d]);
    assert_eq!(rc, 0, "{err}");
    let (rc, made, err) = strahl(&bench_args(&[]));
    assert_eq!(rc, 0, "{err}");
    let (rc, read, err) = strahl(&bench_args(&["--rays", d]));
    assert_eq!(rc, 0, "{err}");
    let (made_rows, made_agree) = table(&json_lines(&made));
    let (read_rows, read_agree) = table(&json_lines(&read));
    assert!(!made_rows.is_empty());
    assert_eq!(
        made_rows, read_rows,
        "the same engines, modes and ray counts"
    );
    assert_eq!(made_agree, read_agree, "the same agreement with Embree");
    if cfg!(embree) {
        // both accuracy pairs, each against its own Embree scene
        for (tri, flags) in [("fast", "default"), ("watertight", "robust")] {
            assert!(made_rows.iter().any(|r| r.1 == "strahl" && r.2 == tri));
            assert!(made_rows.iter().any(|r| r.1 == "embree" && r.2 == flags));
            assert_eq!(made_agree.iter().filter(|a| a.1 == tri).count(), 4);
        }
        assert!(made_agree.iter().all(|a| a.2 >= 0.999), "{made_agree:?}");
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

/// The protocol's ray file, encoded here from bench-protocol.md (header,
/// then the eight f32 columns), independently of strahl's writer.
fn write_foreign(path: &Path, kind: u32, rays: &[[f32; 8]]) {
    let mut b = Vec::new();
    b.extend_from_slice(b"RTRAYS01");
    b.extend_from_slice(&(rays.len() as u64).to_le_bytes());
    b.extend_from_slice(&kind.to_le_bytes());
    b.extend_from_slice(&0u32.to_le_bytes());
    for c in 0..8 {
        for r in rays {
            b.extend_from_slice(&r[c].to_le_bytes());
        }
    }
    std::fs::write(path, b).unwrap();
}

#[test]
fn foreign_ray_files_are_traced_as_given() {
    let dir = temp_dir("foreign");
    // rays from a ring around the sphere towards points near its centre
    let ray = |i: usize, tmax: f32| {
        let a = i as f32 * 0.37;
        let (x, y, z) = (3.0 * a.cos(), 0.4 * (i % 7) as f32 - 1.2, 3.0 * a.sin());
        let (tx, ty) = (0.1 * (i % 5) as f32, -0.05 * (i % 3) as f32);
        [x, y, z, tx - x, ty - y, -z, 0.0, tmax]
    };
    let closest: Vec<[f32; 8]> = (0..300).map(|i| ray(i, f32::INFINITY)).collect();
    let shadow: Vec<[f32; 8]> = (0..77).map(|i| ray(i, 0.999)).collect();
    for (set, kind, rays) in [
        ("primary", 0, &closest),
        ("shadow", 1, &shadow),
        ("diffuse", 0, &closest[..123].to_vec()),
        ("random", 0, &closest),
    ] {
        write_foreign(&dir.join(format!("icosphere:2.{set}.rays")), kind, rays);
    }
    let (rc, out, err) = strahl(&bench_args(&["--rays", dir.to_str().unwrap()]));
    assert_eq!(rc, 0, "{err}");
    let (rows, agree) = table(&json_lines(&out));
    for (set, n) in [
        ("primary", 300),
        ("shadow", 77),
        ("diffuse", 123),
        ("random", 300),
    ] {
        let of_set: Vec<_> = rows.iter().filter(|r| r.0 == set).collect();
        assert!(!of_set.is_empty(), "{set} was traced");
        assert!(of_set.iter().all(|r| r.4 == n), "{set}: {of_set:?}");
    }
    if cfg!(embree) {
        assert_eq!(agree.len(), 8);
        assert!(agree.iter().all(|a| a.2 >= 0.99), "{agree:?}");
    }
    // a shadow set of closest-hit rays is refused, naming the file
    write_foreign(&dir.join("icosphere:2.shadow.rays"), 0, &shadow);
    let (rc, _, err) = strahl(&bench_args(&["--rays", dir.to_str().unwrap()]));
    assert_eq!(rc, 2, "{err}");
    assert!(
        err.contains("icosphere:2.shadow.rays") && err.contains("occlusion"),
        "{err}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}
