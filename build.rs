//! Links Embree 3 (`libembree3.so`) as the reference tracer where it is
//! installed, and sets `cfg(embree)` for the code that uses it.
//!
//! - The default: Embree is used when `libembree3.so` is found (in
//!   `$EMBREE_DIR/lib`, the directories of `$LIBRARY_PATH`, or the system
//!   library directories). So `cargo test --release` runs the Embree oracle
//!   wherever Embree is installed (`apt-get install -y libembree-dev`), and
//!   builds without it elsewhere.
//! - `STRAHL_EMBREE=0`: build without Embree even where it is installed (CI
//!   uses this to compile and lint the build that has no Embree).
//! - `--features embree`: require Embree; the build fails with a message
//!   saying how to install it when the library is not found.
//!
//! It also records the commit the binary is built from as `STRAHL_COMMIT`
//! (`git rev-parse --short HEAD`, `+dirty` when tracked files differ from
//! it; absent without git), so that a binary names its own build wherever it
//! runs (`strahl perf`'s A/B runs compare two binaries in one directory).

use std::path::{Path, PathBuf};
use std::process::Command;

fn main() {
    println!("cargo:rerun-if-changed=build.rs");
    commit();
    println!("cargo:rerun-if-env-changed=STRAHL_EMBREE");
    println!("cargo:rerun-if-env-changed=EMBREE_DIR");
    println!("cargo:rerun-if-env-changed=LIBRARY_PATH");
    println!("cargo:rustc-check-cfg=cfg(embree)");
    let required = std::env::var_os("CARGO_FEATURE_EMBREE").is_some();
    let off = std::env::var("STRAHL_EMBREE").is_ok_and(|v| v == "0");
    if off && !required {
        return;
    }
    match find_embree() {
        Some(dir) => {
            println!("cargo:rustc-link-search=native={}", dir.display());
            println!("cargo:rustc-link-lib=dylib=embree3");
            println!("cargo:rustc-cfg=embree");
        }
        None if required => panic!(
            "the `embree` feature needs Embree 3 (libembree3.so): \
             `apt-get install -y libembree-dev`, or set EMBREE_DIR to its prefix"
        ),
        None => {}
    }
}

/// The directory that holds `libembree3.so`, if any.
fn find_embree() -> Option<PathBuf> {
    let mut dirs: Vec<PathBuf> = Vec::new();
    if let Some(d) = std::env::var_os("EMBREE_DIR") {
        dirs.push(PathBuf::from(d).join("lib"));
    }
    if let Some(p) = std::env::var_os("LIBRARY_PATH") {
        dirs.extend(std::env::split_paths(&p));
    }
    let arch = std::env::var("CARGO_CFG_TARGET_ARCH").unwrap_or_default();
    let os = std::env::var("CARGO_CFG_TARGET_OS").unwrap_or_default();
    for base in ["/usr/lib", "/usr/local/lib", "/lib"] {
        dirs.push(PathBuf::from(format!("{base}/{arch}-{os}-gnu")));
        dirs.push(PathBuf::from(base));
    }
    dirs.into_iter()
        .find(|d| d.join("libembree3.so").exists() || d.join("libembree3.so.3").exists())
}

/// `git ARGS` in the crate's directory: its trimmed output, if it succeeded.
fn git(args: &[&str]) -> Option<String> {
    let dir = std::env::var_os("CARGO_MANIFEST_DIR")?;
    let o = Command::new("git")
        .args(args)
        .current_dir(dir)
        .output()
        .ok()?;
    o.status
        .success()
        .then(|| String::from_utf8_lossy(&o.stdout).trim().to_string())
}

/// Set `STRAHL_COMMIT` and rerun when HEAD, its branch or the sources move.
fn commit() {
    let Some(head) = git(&["rev-parse", "--short", "HEAD"]).filter(|s| !s.is_empty()) else {
        return;
    };
    let dirty =
        git(&["status", "--porcelain", "--untracked-files=no"]).is_some_and(|s| !s.is_empty());
    println!(
        "cargo:rustc-env=STRAHL_COMMIT={head}{}",
        if dirty { "+dirty" } else { "" }
    );
    // HEAD itself, the branch it names (loose or packed), and the sources
    // (a change there may make the tree dirty). Not the index: `git status`
    // rewrites it (the tests run git), and every rewrite reran this script
    // and recompiled the crate (measured in CI: 106 s before the card
    // render).
    let mut watch: Vec<PathBuf> = Vec::new();
    if let Some(d) = git(&["rev-parse", "--absolute-git-dir"]) {
        watch.push(Path::new(&d).join("HEAD"));
    }
    if let (Some(common), Some(r)) = (
        git(&["rev-parse", "--path-format=absolute", "--git-common-dir"]),
        git(&["symbolic-ref", "-q", "HEAD"]),
    ) {
        watch.push(Path::new(&common).join(&r));
        watch.push(Path::new(&common).join("packed-refs"));
    }
    for p in ["src", "Cargo.toml", "Cargo.lock"] {
        watch.push(PathBuf::from(p));
    }
    for p in watch.iter().filter(|p| p.exists()) {
        println!("cargo:rerun-if-changed={}", p.display());
    }
}
