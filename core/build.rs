//! With the `train` feature, give every binary of this package (tests, benches) an rpath to the
//! libtorch that torch-sys linked, so they run with no environment and never load a system
//! libtorch of another version (scripts/install-libtorch.sh).

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "a build script reports a failure by panicking with its message"
)]
fn main() {
    println!("cargo:rerun-if-env-changed=LIBTORCH");
    if std::env::var_os("CARGO_FEATURE_TRAIN").is_some()
        && let Some(libtorch) = std::env::var_os("LIBTORCH")
    {
        let lib = std::path::Path::new(&libtorch).join("lib");
        println!("cargo:rustc-link-arg=-Wl,-rpath,{}", lib.display());
    }
}
