//! Model manifests: the TOML file next to each shipped model that says what it is, what goes in
//! and out, and how it was made.

use std::path::{Path, PathBuf};

use serde::Deserialize;

use super::LearnedError;

/// What a model is for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ModelKind {
    /// Scores grasp candidates.
    GraspQuality,
    /// Maps observations to actions.
    Policy,
}

/// A model's manifest (`NAME.toml` beside `NAME.pt`).
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct Manifest {
    /// The name requests use.
    pub name: String,
    /// What it is for.
    pub kind: ModelKind,
    /// The TorchScript file, relative to the manifest.
    pub file: PathBuf,
    /// Values per input row (observation or feature size).
    pub input_dim: usize,
    /// Values per output row.
    pub output_dim: usize,
    /// Action bounds of a policy, one per output.
    #[serde(default)]
    pub action_low: Vec<f32>,
    /// Action bounds of a policy, one per output.
    #[serde(default)]
    pub action_high: Vec<f32>,
    /// The feature layout a grasp-quality model takes (it must be the planner's,
    /// [`graspd_grasp::FEATURE_SPEC`]).
    #[serde(default)]
    pub feature_spec: String,
    /// Free-form description: training data, metrics, normalisation.
    #[serde(default)]
    pub description: String,
}

impl Manifest {
    /// Reads and checks a manifest; returns it with its raw text.
    pub fn read(path: &Path) -> Result<(Self, String), LearnedError> {
        let load = |reason: String| LearnedError::Load {
            path: path.to_owned(),
            reason,
        };
        let text = std::fs::read_to_string(path).map_err(|err| load(err.to_string()))?;
        let manifest: Manifest = toml::from_str(&text).map_err(|err| load(err.to_string()))?;
        if manifest.input_dim == 0 || manifest.output_dim == 0 {
            return Err(load(
                "input_dim and output_dim must be at least 1".to_owned(),
            ));
        }
        for (field, bounds) in [
            ("action_low", &manifest.action_low),
            ("action_high", &manifest.action_high),
        ] {
            if !bounds.is_empty() && bounds.len() != manifest.output_dim {
                return Err(load(format!(
                    "{field} has {} values, output_dim is {}",
                    bounds.len(),
                    manifest.output_dim
                )));
            }
        }
        if manifest.kind == ModelKind::GraspQuality {
            manifest.check_grasp_quality().map_err(load)?;
        }
        Ok((manifest, text))
    }

    /// A grasp-quality model must take the planner's features and give one score each.
    fn check_grasp_quality(&self) -> Result<(), String> {
        use graspd_grasp::{FEATURE_LEN, FEATURE_SPEC};
        if self.feature_spec != FEATURE_SPEC {
            return Err(format!(
                "feature_spec `{}` is not this server's `{FEATURE_SPEC}`: the model was trained \
                 on other features; retrain it",
                self.feature_spec
            ));
        }
        if self.input_dim != FEATURE_LEN {
            return Err(format!(
                "input_dim {} is not the {FEATURE_LEN} values of `{FEATURE_SPEC}`",
                self.input_dim
            ));
        }
        if self.output_dim != 1 {
            return Err(format!(
                "output_dim {}: a grasp-quality model gives 1 score a candidate",
                self.output_dim
            ));
        }
        Ok(())
    }
}
