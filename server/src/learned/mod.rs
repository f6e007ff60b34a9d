//! Learned models through libtorch (tch): the only module that touches tch. It owns device
//! choice, loading TorchScript files and their manifests, and running batched forward passes on
//! row-major `f32` data.

pub mod batch;
pub mod grasp;
mod manifest;
pub mod model;
pub mod policy;
pub mod served;

pub use grasp::GraspModel;
pub use manifest::{Manifest, ModelKind};
pub use model::{LoadedModel, ModelRegistry, RefusedModel, TorchModel};
pub use policy::Actions;
pub use served::{Reload, ServedModels};

use std::cell::Cell;
use std::sync::atomic::{AtomicI32, Ordering};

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
        /// libtorch's or the manifest parser's message.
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
    /// A request field the policy cannot take: no model named, or observations that do not
    /// fit it.
    #[error("{field}: {problem}")]
    Invalid {
        /// The request field.
        field: &'static str,
        /// What is wrong.
        problem: String,
    },
    /// No loaded policy has this name.
    #[error("model `{name}` is not a loaded policy; loaded policies: [{}]", loaded.join(", "))]
    UnknownPolicy {
        /// The name asked for.
        name: String,
        /// The loaded policies.
        loaded: Vec<String>,
    },
    /// The model answered with another width than its manifest says.
    #[error("model `{model}` returned {got} values per row, its manifest says {expected}")]
    Output {
        /// The model's name.
        model: String,
        /// Values per row returned.
        got: usize,
        /// Values per row in the manifest.
        expected: usize,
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

/// libtorch's intra-op thread count for CPU inference, as configured (0: not yet configured).
static CPU_THREADS: AtomicI32 = AtomicI32::new(0);

thread_local! {
    /// The count this thread last applied: libtorch keeps it per calling thread, so a runtime
    /// worker that was never told runs small models on every core, several times slower.
    static APPLIED_THREADS: Cell<i32> = const { Cell::new(0) };
}

/// Sets libtorch's intra-op thread count for CPU inference, on this thread now and on every
/// other thread at its next forward pass.
pub fn set_cpu_threads(threads: usize) {
    CPU_THREADS.store(
        i32::try_from(threads).unwrap_or(i32::MAX),
        Ordering::Relaxed,
    );
    apply_cpu_threads();
}

/// Applies the configured count on the calling thread if it has not been yet (a thread-local
/// read when it has).
fn apply_cpu_threads() {
    let threads = CPU_THREADS.load(Ordering::Relaxed);
    if threads > 0 && APPLIED_THREADS.get() != threads {
        tch::set_num_threads(threads);
        APPLIED_THREADS.set(threads);
    }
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
