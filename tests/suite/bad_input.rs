//! Bad input: every file of the corpus in tests/data/bad/ gives the error its
//! sidecar `NAME.expect` describes (`contains:` fragments of the message,
//! and for text files `line:`, checked as `PATH:LINE:`), naming the file;
//! truncated and mutated OBJ, ray, answer, view and scene files give an
//! error or a value, never a panic, a hang or an allocation out of
//! proportion to the input; and the `strahl` binary leaves existing output
//! files byte-identical when it fails.
//!
//! Loaders by extension: `.obj`, `.gz` [`load_obj`]; `.rays` [`read_rays`];
//! `.hits`, `.occl` [`read_answer`]; `.view` [`read_view`]; `.toml`
//! [`strahl::scene::load`]; `.pfm`, `.exr`, `.png` [`read_image`] (what
//! `strahl imgdiff` and `strahl converge --reference` read); `.strahl`
//! (part files of sharded renders) `strahl::render::shard::merge`.

use crate::common;

use proptest::prelude::*;
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};
use strahl::geometry::procedural;
use strahl::io::image::{parse_pfm, read_image, write_pfm_bytes};
use strahl::io::obj::{load_obj, parse_obj, parse_view, read_view};
use strahl::io::rays::{
    RayKind, RaySet, hits_from_bytes, occl_from_bytes, rays_from_bytes, rays_to_bytes, read_answer,
    read_rays, write_rays,
};
use strahl::math::{Hit, Ray};

// ------------------------------------------------- allocation accounting

/// The global allocator, counting the bytes live on each thread and their
/// peak, so that a parse can be held to a bound in proportion to its input.
struct Counting;

thread_local! {
    static LIVE: Cell<isize> = const { Cell::new(0) };
    static PEAK: Cell<isize> = const { Cell::new(0) };
    /// Allocations and reallocations made on this thread.
    static CALLS: Cell<usize> = const { Cell::new(0) };
}

fn track(delta: isize) {
    let _ = CALLS.try_with(|c| c.set(c.get() + (delta > 0) as usize));
    let _ = LIVE.try_with(|l| {
        let v = l.get() + delta;
        l.set(v);
        let _ = PEAK.try_with(|p| {
            if v > p.get() {
                p.set(v)
            }
        });
    });
}

// SAFETY: every call is passed to `System` unchanged; the counters are
// thread-local cells without destructors, so touching them never allocates.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        // SAFETY: as `System.alloc`, with the caller's layout.
        let p = unsafe { System.alloc(l) };
        if !p.is_null() {
            track(l.size() as isize);
        }
        p
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        // SAFETY: `p` came from `alloc` with layout `l`.
        unsafe { System.dealloc(p, l) };
        track(-(l.size() as isize));
    }
    unsafe fn realloc(&self, p: *mut u8, l: Layout, new: usize) -> *mut u8 {
        // SAFETY: `p` came from `alloc` with layout `l`.
        let q = unsafe { System.realloc(p, l, new) };
        if !q.is_null() {
            track(new as isize - l.size() as isize);
        }
        q
    }
}

#[global_allocator]
static ALLOC: Counting = Counting;

/// What one parse cost, counted on this thread.
struct Cost {
    /// The peak of the bytes it had allocated at once.
    peak: usize,
    /// The allocations (and growing reallocations) it made.
    calls: usize,
    /// Its time: printed, never asserted (a machine's load is no promise;
    /// a hang shows as the suite's timeout).
    time: Duration,
}

/// Run `f`, returning its value and its [`Cost`].
fn measured<R>(f: impl FnOnce() -> R) -> (R, Cost) {
    let base = LIVE.with(|l| l.get());
    PEAK.with(|p| p.set(base));
    let calls = CALLS.with(|c| c.get());
    let t = Instant::now();
    let r = f();
    let time = t.elapsed();
    let peak = PEAK.with(|p| p.get()) - base;
    let calls = CALLS.with(|c| c.get()) - calls;
    (
        r,
        Cost {
            peak: peak.max(0) as usize,
            calls,
            time,
        },
    )
}

/// What a parse of `n` input bytes may allocate at its peak: the parsed
/// values grow by doubling (an OBJ face token of two bytes is a 12-byte
/// triangle), so a few dozen times the input, plus a fixed allowance.
fn alloc_bound(n: usize) -> usize {
    64 * n + (1 << 20)
}

/// How many allocations a parse of `n` input bytes may make: the work of a
/// parse in proportion to its input (at most a value or a message per
/// byte, and a fixed allowance), a count where a time bound would depend
/// on the machine's load.
fn calls_bound(n: usize) -> usize {
    2 * n + 4096
}

// ------------------------------------------------------------ the corpus

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn bad_dir() -> PathBuf {
    root().join("tests/data/bad")
}

/// Load a corpus file with the loader its extension calls for.
fn load(path: &Path) -> Result<String, strahl::Error> {
    let ext = path.extension().and_then(|e| e.to_str()).unwrap_or("");
    match ext {
        "obj" | "gz" => load_obj(path).map(|m| format!("{} triangles", m.len())),
        "rays" => read_rays(path).map(|s| format!("{} rays", s.len())),
        "hits" | "occl" => read_answer(path).map(|a| format!("{} answers", a.len())),
        "view" => read_view(path).map(|v| format!("{v:?}")),
        "toml" => strahl::scene::load(path).map(|s| format!("{} primitives", s.primitive_count())),
        // Images as `strahl imgdiff` and `strahl converge --reference` read them.
        "pfm" | "exr" | "png" => read_image(path).map(|i| format!("{:?} image", i.size())),
        // Part files as `strahl merge` reads them (one part alone: a render
        // of one shard, or a set with shards missing).
        "strahl" => strahl::render::shard::merge(&[path.to_path_buf()])
            .map(|m| format!("{} x {} merged", m.film.width, m.film.height)),
        _ => panic!("{}: no loader for `.{ext}`", path.display()),
    }
}

/// `NAME.expect`: `contains: TEXT` lines and an optional `line: N`.
fn expectation(path: &Path) -> (Vec<String>, Option<usize>) {
    let exp = PathBuf::from(format!("{}.expect", path.display()));
    let text = std::fs::read_to_string(&exp)
        .unwrap_or_else(|e| panic!("{}: every corpus file needs a sidecar: {e}", exp.display()));
    let mut contains = Vec::new();
    let mut line = None;
    for l in text.lines() {
        if let Some(c) = l.strip_prefix("contains: ") {
            contains.push(c.to_string());
        } else if let Some(n) = l.strip_prefix("line: ") {
            line = Some(n.trim().parse().expect("line: N"));
        } else if !l.trim().is_empty() && !l.starts_with('#') {
            panic!("{}: bad sidecar line `{l}`", exp.display());
        }
    }
    assert!(!contains.is_empty(), "{}: no `contains:`", exp.display());
    (contains, line)
}

#[test]
fn corpus_files_give_their_messages() {
    let mut files: Vec<PathBuf> = std::fs::read_dir(bad_dir())
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e != "expect"))
        .collect();
    files.sort();
    assert!(files.len() >= 48, "{} corpus files", files.len());
    let mut failures = Vec::new();
    for path in &files {
        let (contains, line) = expectation(path);
        let len = std::fs::metadata(path).unwrap().len() as usize;
        let (res, cost) = measured(|| load(path));
        let msg = match res {
            Ok(v) => {
                failures.push(format!(
                    "{}: loaded ({v}), expected an error",
                    path.display()
                ));
                continue;
            }
            Err(e) => e.to_string(),
        };
        println!("{}: {msg}", path.file_name().unwrap().to_string_lossy());
        let mut want: Vec<String> = contains.clone();
        // The message names the file, and for text files the line.
        want.push(match line {
            Some(n) => format!("{}:{n}:", path.display()),
            None => path.display().to_string(),
        });
        for w in &want {
            if !msg.contains(w.as_str()) {
                failures.push(format!("{}: `{msg}` lacks `{w}`", path.display()));
            }
        }
        // Bounded: the corpus's largest file is a few kB; the OBJ loader
        // reads through two 1 MiB buffers (the file's and a gzip stream's).
        if cost.peak > alloc_bound(len.max(4096)) + (2 << 20)
            || cost.calls > calls_bound(len.max(4096))
        {
            failures.push(format!(
                "{}: {} bytes allocated in {} allocations ({:?}) for {len} bytes",
                path.display(),
                cost.peak,
                cost.calls,
                cost.time
            ));
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

// ------------------------------------------------------- property tests

/// A valid OBJ file: a tessellated box with the statements a real file has
/// (comments, normals, texture coordinates, groups, polygons, negative and
/// slashed indices).
fn valid_obj() -> String {
    let m = procedural::box_mesh(glam::Vec3::splat(-1.0), glam::Vec3::ONE, 2);
    let mut s = String::from("# a box\nmtllib box.mtl\no box\n");
    for p in &m.positions {
        s.push_str(&format!("v {} {} {}\n", p.x, p.y, p.z));
    }
    s.push_str("vt 0 0\nvt 1 0\nvn 0 0 1\ng faces\nusemtl grey\ns off\n");
    for (i, t) in m.indices.iter().enumerate() {
        match i % 3 {
            0 => s.push_str(&format!("f {} {} {}\n", t[0] + 1, t[1] + 1, t[2] + 1)),
            1 => s.push_str(&format!(
                "f {}/1 {}/2 {}/1/1\n",
                t[0] + 1,
                t[1] + 1,
                t[2] + 1
            )),
            _ => s.push_str(&format!(
                "f {}//1 {}//1 {}//1 # c\n",
                t[0] + 1,
                t[1] + 1,
                t[2] + 1
            )),
        }
    }
    s.push_str("v 5 5 5\nv 6 5 5\nv 6 6 5\nv 5 6 5\nf -4 -3 -2 -1\n");
    s
}

fn valid_rays() -> Vec<u8> {
    let rays: Vec<Ray> = (0..16)
        .map(|i| {
            let f = i as f32;
            Ray::new(
                glam::Vec3::new(f, -f, 0.5),
                glam::Vec3::new(0.0, 1.0, f),
                0.0,
                f32::INFINITY,
            )
        })
        .collect();
    rays_to_bytes(&RaySet::new(RayKind::Closest, rays))
}

const VALID_SCENE: &str = include_str!("../data/scenes/bad-input-valid.toml");

/// The edits a case applies: `(position, what, byte)`; `what % 4` is
/// replace, insert, delete or truncate at `position % len`.
/// A small valid PFM (3 x 2), which parses back to its pixels.
fn valid_pfm() -> Vec<u8> {
    let px: Vec<glam::Vec3> = (0..6).map(|i| glam::Vec3::splat(i as f32 * 0.25)).collect();
    let mut out = Vec::new();
    write_pfm_bytes(3, 2, &px, &mut out);
    let back = parse_pfm(&out, Path::new("valid.pfm")).expect("the valid PFM parses");
    assert_eq!(back.pixels, px);
    out
}

fn mutate(base: &[u8], ops: &[(usize, u8, u8)]) -> Vec<u8> {
    // Half of the bytes are ones the formats care about.
    const ALPHABET: &[u8] = b"0123456789 -+.eE/#\n\r\tvfnaiNIF[]{}=\",";
    let mut v = base.to_vec();
    for &(pos, what, byte) in ops {
        let b = if byte < 128 {
            ALPHABET[byte as usize % ALPHABET.len()]
        } else {
            byte
        };
        let n = v.len();
        match what % 4 {
            0 if n > 0 => v[pos % n] = b,
            1 => v.insert(pos % (n + 1), b),
            2 if n > 0 => {
                v.remove(pos % n);
            }
            3 => v.truncate(pos % (n + 1)),
            _ => {}
        }
    }
    v
}

/// Check one parse of `input`: an error must have a message that names the
/// file; the allocation and time stay bounded.
fn bounded<T>(input: &[u8], name: &str, parse: impl FnOnce() -> Result<T, strahl::Error>) {
    bounded_with(input, name, 0, parse)
}

/// [`bounded`] with `extra` bytes allowed on top (the file loaders' buffers).
fn bounded_with<T>(
    input: &[u8],
    name: &str,
    extra: usize,
    parse: impl FnOnce() -> Result<T, strahl::Error>,
) {
    let (res, cost) = measured(parse);
    if let Err(e) = res {
        let msg = e.to_string();
        assert!(
            msg.contains(name) && msg.len() > name.len() + 2,
            "message `{msg}`"
        );
    }
    assert!(
        cost.peak <= alloc_bound(input.len()) + extra,
        "{} bytes allocated for {} input bytes ({:?})",
        cost.peak,
        input.len(),
        cost.time
    );
    assert!(
        cost.calls <= calls_bound(input.len()),
        "{} allocations for {} input bytes ({:?})",
        cost.calls,
        input.len(),
        cost.time
    );
}

fn ops() -> impl Strategy<Value = Vec<(usize, u8, u8)>> {
    proptest::collection::vec((any::<usize>(), any::<u8>(), any::<u8>()), 1..12)
}

proptest! {
    // Fixed seed, failures persisted under proptest-regressions/ and
    // replayed first (tests/common).
    #![proptest_config(common::proptest_config(2000))]

    #[test]
    fn mutated_obj_never_panics(ops in ops()) {
        let input = mutate(valid_obj().as_bytes(), &ops);
        bounded(&input, "mut.obj", || parse_obj(&input[..], Path::new("mut.obj")));
    }

    #[test]
    fn mutated_pfm_never_panics(ops in ops()) {
        let input = mutate(&valid_pfm(), &ops);
        bounded(&input, "mut.pfm", || parse_pfm(&input, Path::new("mut.pfm")));
    }

    #[test]
    fn truncated_pfm_never_panics(cut in any::<usize>()) {
        let base = valid_pfm();
        let input = &base[..cut % (base.len() + 1)];
        bounded(input, "cut.pfm", || parse_pfm(input, Path::new("cut.pfm")));
    }

    #[test]
    fn truncated_obj_never_panics(cut in any::<usize>()) {
        let base = valid_obj();
        let input = &base.as_bytes()[..cut % (base.len() + 1)];
        bounded(input, "cut.obj", || parse_obj(input, Path::new("cut.obj")));
    }

    #[test]
    fn mutated_ray_files_never_panic(
        ops in ops(),
        count in proptest::option::of(any::<u64>()),
        kind in proptest::option::of(any::<u32>()),
    ) {
        let mut input = valid_rays();
        if let Some(c) = count {
            input[8..16].copy_from_slice(&c.to_le_bytes());
        }
        if let Some(k) = kind {
            input[16..20].copy_from_slice(&k.to_le_bytes());
        }
        let input = mutate(&input, &ops);
        let p = Path::new("mut.rays");
        bounded(&input, "mut.rays", || rays_from_bytes(&input, p));
        // The same bytes as the answer files.
        bounded(&input, "mut.rays", || hits_from_bytes(&input, p));
        bounded(&input, "mut.rays", || occl_from_bytes(&input, p));
    }

    #[test]
    fn mutated_answer_files_never_panic(ops in ops(), count in any::<u64>(), occl in any::<bool>()) {
        let mut input = if occl {
            let mut v = b"RTOCCL01".to_vec();
            v.extend_from_slice(&5u64.to_le_bytes());
            v.extend_from_slice(&[0, 1, 1, 0, 1]);
            v
        } else {
            let mut v = b"RTHITS01".to_vec();
            v.extend_from_slice(&3u64.to_le_bytes());
            v.extend_from_slice(&[0u8; 48]);
            v
        };
        if count % 2 == 0 {
            input[8..16].copy_from_slice(&count.to_le_bytes());
        }
        let input = mutate(&input, &ops);
        let p = Path::new("mut.hits");
        bounded(&input, "mut.hits", || hits_from_bytes(&input, p));
        bounded(&input, "mut.hits", || occl_from_bytes(&input, p));
    }

    #[test]
    fn mutated_view_files_never_panic(ops in ops()) {
        let input = mutate(b"# view\neye 1 2 3\nlook_at 0 0.5 0\nlight 0 9 -1e3\n", &ops);
        let text = String::from_utf8_lossy(&input);
        bounded(&input, "mut.view", || parse_view(&text, Path::new("mut.view")));
    }

    #[test]
    fn mutated_scene_files_never_panic(ops in ops()) {
        let input = mutate(VALID_SCENE.as_bytes(), &ops);
        let text = String::from_utf8_lossy(&input);
        bounded(&input, "mut.toml", || strahl::scene::parse(&text, Path::new("mut.toml")));
    }

    #[test]
    fn truncated_scene_files_never_panic(cut in any::<usize>()) {
        let input = &VALID_SCENE.as_bytes()[..cut % (VALID_SCENE.len() + 1)];
        let text = String::from_utf8_lossy(input);
        bounded(input, "cut.toml", || strahl::scene::parse(&text, Path::new("cut.toml")));
    }
}

/// Truncated gzip files (a mesh compressed, cut anywhere) through the file
/// loader: an error naming the file, or (cut past the end of the stream's
/// last complete line) fewer triangles; never a panic.
#[test]
fn truncated_gzip_obj_never_panics() {
    use std::io::Write;
    let dir = temp_dir("gz");
    let mut enc = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::default());
    enc.write_all(valid_obj().as_bytes()).unwrap();
    let gz = enc.finish().unwrap();
    let path = dir.join("cut.obj.gz");
    for cut in (0..gz.len()).step_by(7).chain([gz.len() - 1]) {
        std::fs::write(&path, &gz[..cut]).unwrap();
        // Two 1 MiB read buffers (the file's and the decompressed stream's),
        // and the decompressed text, at most the whole mesh.
        let extra = (2 << 20) + 64 * valid_obj().len();
        bounded_with(&gz[..cut], "cut.obj.gz", extra, || load_obj(&path));
    }
    std::fs::remove_dir_all(&dir).ok();
}

/// The scene-file sanity checks are real: the valid base of the mutations
/// parses, and so does the OBJ base.
#[test]
fn property_bases_are_valid() {
    let s = strahl::scene::parse(VALID_SCENE, Path::new("base.toml")).unwrap();
    assert_eq!(s.primitive_count(), 3);
    let m = parse_obj(valid_obj().as_bytes(), Path::new("base.obj")).unwrap();
    assert_eq!(m.len(), 48 + 2);
    assert_eq!(
        rays_from_bytes(&valid_rays(), Path::new("b"))
            .unwrap()
            .len(),
        16
    );
}

// ------------------------------------------------- the binary's outputs

fn temp_dir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("strahl-bad-input-{tag}-{}", std::process::id()));
    std::fs::remove_dir_all(&d).ok();
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A reader that stops reading (`strahl ... | head -1`) ends the process
/// quietly, without a panic for the failed write.
#[test]
fn a_closed_output_pipe_is_not_a_panic() {
    let dir = temp_dir("closed-pipe");
    let out = dir.join("x.png");
    let mut child = Command::new(env!("CARGO_BIN_EXE_strahl"))
        .args(["render", "--width", "16", "--height", "16", "-o"])
        .arg(&out)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("run strahl");
    drop(child.stdout.take());
    let o = child.wait_with_output().expect("wait for strahl");
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!err.contains("panicked"), "{err}");
    assert_ne!(o.status.code(), Some(101), "{err}");
}

fn strahl(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_strahl"))
        .args(args)
        .output()
        .expect("run strahl")
}

/// Names in `dir` other than `keep` (left-over temporary files).
fn others(dir: &Path, keep: &[&str]) -> Vec<String> {
    std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| !keep.contains(&n.as_str()))
        .collect()
}

/// `strahl trace` with a bad ray file, a bad mesh, a kind mismatch or an
/// unwritable output exits with status 2 and a message naming the file, and
/// an existing output file is left byte-identical with nothing beside it; a
/// good run replaces the file with the whole answer.
#[test]
fn failed_runs_leave_existing_outputs_alone() {
    let dir = temp_dir("cli");
    let mesh = dir.join("ball.obj");
    let m = procedural::icosphere(2, 1.0);
    let mut obj = String::new();
    for p in &m.positions {
        obj.push_str(&format!("v {} {} {}\n", p.x, p.y, p.z));
    }
    for t in &m.indices {
        obj.push_str(&format!("f {} {} {}\n", t[0] + 1, t[1] + 1, t[2] + 1));
    }
    std::fs::write(&mesh, obj).unwrap();
    let rays: Vec<Ray> = (0..64)
        .map(|i| {
            let a = i as f32 * 0.1;
            Ray::new(
                glam::Vec3::new(a.cos() * 3.0, 0.2, a.sin() * 3.0),
                glam::Vec3::new(-a.cos(), 0.0, -a.sin()),
                0.0,
                f32::INFINITY,
            )
        })
        .collect();
    let good = dir.join("good.rays");
    write_rays(&good, &RaySet::new(RayKind::Closest, rays.clone())).unwrap();
    let occl = dir.join("occl.rays");
    write_rays(&occl, &RaySet::new(RayKind::Occlusion, rays.clone())).unwrap();
    let out = dir.join("out.hits");
    let keep = b"an existing answer file".to_vec();
    let bad = bad_dir();
    let s = |p: &Path| p.to_string_lossy().into_owned();
    let cases: Vec<(Vec<String>, String)> = vec![
        (
            vec![s(&mesh), s(&bad.join("count-too-big.rays"))],
            "count-too-big.rays".into(),
        ),
        (
            vec![s(&mesh), s(&bad.join("wrong-magic.rays"))],
            "wrong magic".into(),
        ),
        (
            vec![s(&mesh), s(&bad.join("truncated-header.rays"))],
            "truncated header".into(),
        ),
        (
            vec![s(&bad.join("index-past-end.obj")), s(&good)],
            format!("{}:5:", bad.join("index-past-end.obj").display()),
        ),
        (
            vec![s(&bad.join("truncated.obj.gz")), s(&good)],
            "truncated.obj.gz".into(),
        ),
        (
            vec![s(&mesh), s(&occl)],
            "the answer is a .occl file".into(),
        ),
        (
            vec![s(&mesh), s(&dir.join("missing.rays"))],
            "missing.rays".into(),
        ),
    ];
    for (args, want) in &cases {
        std::fs::write(&out, &keep).unwrap();
        let mut a: Vec<&str> = vec!["trace"];
        a.extend(args.iter().map(String::as_str));
        let o = s(&out);
        a.extend(["-o", o.as_str()]);
        let r = strahl(&a);
        let err = String::from_utf8_lossy(&r.stderr);
        assert_eq!(r.status.code(), Some(2), "{a:?}: {err}");
        assert!(
            err.contains("strahl: error:") && err.contains(want.as_str()),
            "{a:?}: {err}"
        );
        assert_eq!(
            std::fs::read(&out).unwrap(),
            keep,
            "{a:?} changed {}",
            out.display()
        );
        let left = others(&dir, &["ball.obj", "good.rays", "occl.rays", "out.hits"]);
        assert!(left.is_empty(), "{a:?} left {left:?}");
    }
    // An output in a directory that does not exist: an error naming it.
    let nowhere = dir.join("no/such/dir/out.hits");
    let r = strahl(&["trace", &s(&mesh), &s(&good), "-o", &s(&nowhere)]);
    let err = String::from_utf8_lossy(&r.stderr);
    assert_eq!(r.status.code(), Some(2), "{err}");
    assert!(err.contains("no/such/dir/out.hits"), "{err}");
    assert!(!dir.join("no").exists());
    // A good run replaces the file with the whole answer, atomically.
    std::fs::write(&out, &keep).unwrap();
    let r = strahl(&["trace", &s(&mesh), &s(&good), "-o", &s(&out)]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let hits = strahl::io::rays::read_hits(&out).unwrap();
    assert_eq!(hits.len(), rays.len());
    assert!(hits.iter().all(Hit::is_hit));
    let left = others(&dir, &["ball.obj", "good.rays", "occl.rays", "out.hits"]);
    assert!(left.is_empty(), "left {left:?}");
    // `compare` with a bad answer file, `rays` with a bad mesh.
    let r = strahl(&["compare", &s(&bad.join("truncated-body.hits")), &s(&out)]);
    let err = String::from_utf8_lossy(&r.stderr);
    assert_eq!(r.status.code(), Some(2), "{err}");
    assert!(
        err.contains("truncated-body.hits") && err.contains("size mismatch"),
        "{err}"
    );
    let sets = dir.join("sets");
    std::fs::create_dir_all(&sets).unwrap();
    let r = strahl(&["rays", &s(&bad.join("nan-mid-file.obj")), "-o", &s(&sets)]);
    assert_eq!(r.status.code(), Some(2));
    assert!(
        others(&sets, &[]).is_empty(),
        "rays wrote into {}",
        sets.display()
    );
    // `render` with a bad scene keeps an existing image.
    let png = dir.join("out.png");
    std::fs::write(&png, &keep).unwrap();
    for scene in ["bad-mesh.toml", "spp-over-limit.toml", "type-error.toml"] {
        let r = strahl(&["render", &s(&bad.join(scene)), "-o", &s(&png)]);
        let err = String::from_utf8_lossy(&r.stderr);
        assert_ne!(r.status.code(), Some(0), "{scene}: {err}");
        assert!(err.contains(scene), "{scene}: {err}");
        assert_eq!(
            std::fs::read(&png).unwrap(),
            keep,
            "{scene} changed the image"
        );
    }
    std::fs::remove_dir_all(&dir).ok();
}

/// An impossible spatial-split share is refused with a message before any
/// work, by `render` (no image written) and by `bench`.
#[test]
fn a_bad_spatial_split_share_is_refused() {
    let dir = temp_dir("spatial-share");
    let png = dir.join("x.png");
    let s = |p: &Path| p.display().to_string();
    for share in ["9", "-1", "nan"] {
        let arg = format!("--spatial-splits={share}");
        let r = strahl(&[
            "render",
            "builtin:card",
            "--width",
            "8",
            "--height",
            "8",
            &arg,
            "-o",
            &s(&png),
        ]);
        assert_eq!(r.status.code(), Some(2), "render {share}");
        let err = String::from_utf8_lossy(&r.stderr);
        assert!(err.contains("--spatial-splits"), "render {share}: {err}");
        assert!(!png.exists(), "render {share} wrote an image");
        let r = strahl(&[
            "bench",
            "builtin:icosphere",
            "--res",
            "8",
            "--passes",
            "1",
            &arg,
        ]);
        assert_eq!(r.status.code(), Some(2), "bench {share}");
        let err = String::from_utf8_lossy(&r.stderr);
        assert!(err.contains("spatial split"), "bench {share}: {err}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}
