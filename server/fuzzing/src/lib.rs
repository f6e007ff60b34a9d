//! Fuzz harnesses of graspd, one function per target over raw bytes: [`rpc_requests`] (every
//! RPC's request decoded and sent to its handler; feature `rpc`), [`urdf`] (the URDF and DH
//! chain builders), [`perception`] (frames decoded and perceived), [`sampler`] (grasp planning
//! and the analytic metrics on arbitrary scenes) and [`ik`] (inverse kinematics on arbitrary
//! chains and poses). A target panics only when the code under test panics or breaks a
//! documented property; each caps what it reads, so no input allocates without bound by design.
//!
//! The same functions serve the libFuzzer targets in `fuzz/` (nightly, `make fuzz`) and the
//! stable test over the committed corpora (`tests/corpus.rs`). [`seeds`] writes the seed
//! inputs, in the byte formats of [`input`].

pub mod ik;
pub mod input;
pub mod perception;
#[cfg(feature = "rpc")]
pub mod rpc;
pub mod sampler;
pub mod seeds;
pub mod urdf;

use std::path::PathBuf;

/// How far an input got: the last stage it passed (`refused: …` where it was turned away) and
/// a count there (objects, grasps, solutions, results). The tests check the seeds reach deep.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Reached {
    /// The stage.
    pub stage: &'static str,
    /// What it counted there.
    pub count: usize,
}

impl Reached {
    /// At `stage` with `count`.
    #[must_use]
    pub const fn at(stage: &'static str, count: usize) -> Self {
        Self { stage, count }
    }
}

/// The targets, by name (the names of `fuzz/fuzz_targets/*.rs` and `fuzz/corpus/*`).
pub const TARGETS: [&str; 5] = ["rpc_requests", "urdf", "perception", "sampler", "ik"];

/// The repository this crate was built in.
#[must_use]
pub fn repo_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// The shipped robots' folder.
#[must_use]
pub fn robots_dir() -> PathBuf {
    repo_dir().join("robots")
}

/// The `rpc_requests` target: a selector byte picks the RPC, the rest is its request.
#[cfg(feature = "rpc")]
pub fn rpc_requests(data: &[u8]) {
    let _ = rpc::run(data);
}

/// The `urdf` target: a document (and link names) into the chain builders.
pub fn urdf(data: &[u8]) {
    let _ = urdf::run(data);
}

/// The `perception` target: a frame decoded, viewed and perceived, a target selected.
pub fn perception(data: &[u8]) {
    let _ = perception::run(data);
}

/// The `sampler` target: grasp planning on a scene, or the metrics of a contact pair.
pub fn sampler(data: &[u8]) {
    let _ = sampler::run(data);
}

/// The `ik` target: IK of a pose on a chain.
pub fn ik(data: &[u8]) {
    let _ = ik::run(data);
}

/// The target of this name, if built (`rpc_requests` needs the `rpc` feature), saying how far
/// each input got.
#[must_use]
pub fn target(name: &str) -> Option<fn(&[u8]) -> Reached> {
    match name {
        #[cfg(feature = "rpc")]
        "rpc_requests" => Some(rpc::run),
        "urdf" => Some(urdf::run),
        "perception" => Some(perception::run),
        "sampler" => Some(sampler::run),
        "ik" => Some(ik::run),
        _ => None,
    }
}
