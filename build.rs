//! Links Embree 3 (`libembree3.so`) when the `embree` feature is on.

fn main() {
    println!("cargo:rerun-if-changed=build.rs");
    if std::env::var_os("CARGO_FEATURE_EMBREE").is_some() {
        println!("cargo:rustc-link-lib=dylib=embree3");
    }
}
