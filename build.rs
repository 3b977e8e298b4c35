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

use std::path::PathBuf;

fn main() {
    println!("cargo:rerun-if-changed=build.rs");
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
