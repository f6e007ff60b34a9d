//! Build script: with the `rpc` feature this package's test binaries link the service, and so
//! libtorch: its library folder goes on their rpath (they run without `LD_LIBRARY_PATH`), and
//! their debug sections, the whole service's, are compressed.

fn main() {
    println!("cargo:rerun-if-env-changed=DEP_TCH_LIBTORCH_LIB");
    if let Ok(lib_dir) = std::env::var("DEP_TCH_LIBTORCH_LIB") {
        println!("cargo:rustc-link-arg-tests=-Wl,-rpath,{lib_dir}");
    }
    if std::env::var("CARGO_CFG_TARGET_OS").as_deref() == Ok("linux") {
        println!("cargo:rustc-link-arg-tests=-Wl,--compress-debug-sections=zlib");
    }
}
