//! Learned models through libtorch (tch): the only module that touches tch. It owns device
//! choice, loading TorchScript files and their manifests, and running batched forward passes on
//! row-major `f32` data.

mod manifest;
pub mod model;

pub use manifest::{Manifest, ModelKind};
pub use model::{ModelRegistry, TorchModel};

use crate::config::DeviceChoice;

/// What can go wrong loading or running a model.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum LearnedError {
    /// CUDA was asked for and libtorch sees no GPU.
    #[error("device `cuda` requested but libtorch sees no CUDA device")]
    NoCuda,
    /// A model or manifest file could not be read or parsed.
    #[error("model file {path}: {reason}")]
    Load {
        /// The file.
        path: std::path::PathBuf,
        /// Why.
        reason: String,
    },
    /// Input of the wrong shape.
    #[error("{field}: expected {expected} values ({rows} rows of {cols}), got {got}")]
    Shape {
        /// The request field the data came from.
        field: &'static str,
        /// Values expected.
        expected: usize,
        /// Values received.
        got: usize,
        /// Rows expected.
        rows: usize,
        /// Values per row expected.
        cols: usize,
    },
    /// libtorch failed while running the model.
    #[error("model `{model}` failed: {reason}")]
    Inference {
        /// The model's name.
        model: String,
        /// libtorch's message.
        reason: String,
    },
}

/// The libtorch version the binary was built against (from libtorch's `version.h`).
pub const LIBTORCH_VERSION: &str = env!("GRASPD_LIBTORCH_VERSION");

/// Whether libtorch can use a CUDA device on this machine.
pub fn cuda_available() -> bool {
    tch::Cuda::is_available()
}

/// Sets libtorch's intra-op thread count for CPU inference.
pub fn set_cpu_threads(threads: usize) {
    tch::set_num_threads(i32::try_from(threads).unwrap_or(i32::MAX));
}

/// Resolves the configured device: `auto` picks CUDA when available.
pub fn resolve_device(choice: DeviceChoice) -> Result<tch::Device, LearnedError> {
    match choice {
        DeviceChoice::Cpu => Ok(tch::Device::Cpu),
        DeviceChoice::Cuda if cuda_available() => Ok(tch::Device::Cuda(0)),
        DeviceChoice::Cuda => Err(LearnedError::NoCuda),
        DeviceChoice::Auto => Ok(tch::Device::cuda_if_available()),
    }
}

/// The device's name as the API reports it.
pub fn device_name(device: tch::Device) -> &'static str {
    match device {
        tch::Device::Cpu => "cpu",
        tch::Device::Cuda(_) => "cuda",
        tch::Device::Mps => "mps",
        tch::Device::Vulkan => "vulkan",
    }
}
