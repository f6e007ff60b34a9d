//! Build script: compiles the gRPC contract in `proto/` (without a system `protoc`) and puts
//! libtorch's library folder on the binary's rpath so `graspd` starts without `LD_LIBRARY_PATH`.

use std::path::PathBuf;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let proto_root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../proto");
    let files = [
        "graspd/v1/geometry.proto",
        "graspd/v1/kinematics.proto",
        "graspd/v1/grasps.proto",
        "graspd/v1/policy.proto",
        "graspd/v1/service.proto",
    ];
    for file in &files {
        println!("cargo:rerun-if-changed={}", proto_root.join(file).display());
    }
    let descriptors = protox::compile(files, [&proto_root])?;
    let out_dir = PathBuf::from(std::env::var("OUT_DIR")?);
    std::fs::write(
        out_dir.join("graspd_descriptor.bin"),
        prost::Message::encode_to_vec(&descriptors),
    )?;
    tonic_prost_build::configure()
        .bytes(".graspd.v1.PointCloud")
        .bytes(".graspd.v1.DepthImage")
        .bytes(".graspd.v1.ImageMask")
        .compile_fds(descriptors)?;

    // torch-sys reports where libtorch lives (DEP_TCH_LIBTORCH_LIB, from its `links = "tch"`).
    // The runtime image keeps the same libraries in ../lib next to the binary.
    println!("cargo:rerun-if-env-changed=DEP_TCH_LIBTORCH_LIB");
    if let Ok(lib_dir) = std::env::var("DEP_TCH_LIBTORCH_LIB") {
        println!("cargo:rustc-link-arg=-Wl,-rpath,{lib_dir}");
    }
    println!("cargo:rustc-link-arg=-Wl,-rpath,$ORIGIN/../lib/graspd");
    let version = std::env::var("DEP_TCH_LIBTORCH_LIB")
        .ok()
        .and_then(|lib_dir| libtorch_version(&PathBuf::from(lib_dir)))
        .unwrap_or_else(|| "unknown".to_owned());
    println!("cargo:rustc-env=GRASPD_LIBTORCH_VERSION={version}");
    Ok(())
}

/// Reads MAJOR.MINOR.PATCH from libtorch's `version.h` (beside `lib/`, under `include/`).
fn libtorch_version(lib_dir: &std::path::Path) -> Option<String> {
    let header = lib_dir.parent()?.join("include/torch/headeronly/version.h");
    let text = std::fs::read_to_string(header).ok()?;
    let part = |name: &str| {
        text.lines().find_map(|line| {
            let rest = line.trim().strip_prefix("#define ")?.strip_prefix(name)?;
            rest.trim().parse::<u32>().ok()
        })
    };
    Some(format!(
        "{}.{}.{}",
        part("TORCH_VERSION_MAJOR ")?,
        part("TORCH_VERSION_MINOR ")?,
        part("TORCH_VERSION_PATCH ")?
    ))
}
