//! With the `train` feature, give every binary of this package (tests, benches) an rpath to the
//! libtorch that torch-sys linked, so they run with no environment and never load a system
//! libtorch of another version (../shared/notes/libtorch.md).
fn main() {
    println!("cargo:rerun-if-env-changed=LIBTORCH");
    if std::env::var_os("CARGO_FEATURE_TRAIN").is_some()
        && let Some(libtorch) = std::env::var_os("LIBTORCH")
    {
        let lib = std::path::Path::new(&libtorch).join("lib");
        println!("cargo:rustc-link-arg=-Wl,-rpath,{}", lib.display());
    }
}
