//! Acting with a loaded policy: finding it by name among the loaded models, checking a batch of
//! observations against its manifest, one forward pass, and actions clamped to the manifest's
//! bounds.

use std::sync::Arc;
use std::time::{Duration, Instant};

use super::model::LoadedModel;
use super::{LearnedError, ModelKind, ModelRegistry};

/// Actions for a batch of observations.
#[derive(Debug, Clone, PartialEq)]
pub struct Actions {
    /// Row-major, `rows × dim`.
    pub values: Vec<f32>,
    /// Values per action.
    pub dim: usize,
    /// Time in the forward pass.
    pub inference: Duration,
}

impl ModelRegistry {
    /// The policy of this name.
    ///
    /// # Errors
    /// [`LearnedError::Invalid`] for an empty name, [`LearnedError::UnknownPolicy`] listing
    /// the loaded policies when no policy has this name.
    pub fn policy(&self, name: &str) -> Result<Arc<LoadedModel>, LearnedError> {
        if name.is_empty() {
            return Err(LearnedError::Invalid {
                field: "model",
                problem: "missing: name a policy (see ListModels)".to_owned(),
            });
        }
        self.get(name)
            .filter(|m| m.manifest.kind == ModelKind::Policy)
            .ok_or_else(|| LearnedError::UnknownPolicy {
                name: name.to_owned(),
                loaded: self
                    .iter()
                    .filter(|m| m.manifest.kind == ModelKind::Policy)
                    .map(|m| m.manifest.name.clone())
                    .collect(),
            })
    }
}

impl LoadedModel {
    /// Runs `rows` observations (row-major, from request field `field`) through the policy.
    ///
    /// # Errors
    /// [`LearnedError::Invalid`] for the wrong number of values or a non-finite one;
    /// [`LearnedError::Inference`] when libtorch fails; [`LearnedError::Output`] when the model
    /// answers with another width than its manifest says.
    pub fn act(
        &self,
        field: &'static str,
        observations: &[f32],
        rows: usize,
    ) -> Result<Actions, LearnedError> {
        self.check_observations(field, observations, rows)?;
        self.run(field, observations, rows)
    }

    /// [`LoadedModel::act`] on observations already checked by
    /// [`LoadedModel::check_observations`].
    pub(super) fn run(
        &self,
        field: &'static str,
        observations: &[f32],
        rows: usize,
    ) -> Result<Actions, LearnedError> {
        let manifest = &self.manifest;
        let cols = manifest.input_dim;
        let start = Instant::now();
        let (mut values, dim) = self.model.forward(field, observations, rows, cols)?;
        let inference = start.elapsed();
        if dim != manifest.output_dim {
            return Err(LearnedError::Output {
                model: manifest.name.clone(),
                got: dim,
                expected: manifest.output_dim,
            });
        }
        self.clamp(&mut values);
        Ok(Actions {
            values,
            dim,
            inference,
        })
    }

    /// Checks `rows` observations (row-major, from request field `field`) against the manifest.
    ///
    /// # Errors
    /// [`LearnedError::Invalid`] for the wrong number of values or a non-finite one.
    pub fn check_observations(
        &self,
        field: &'static str,
        observations: &[f32],
        rows: usize,
    ) -> Result<(), LearnedError> {
        let manifest = &self.manifest;
        let cols = manifest.input_dim;
        if observations.len() != rows * cols {
            return Err(LearnedError::Invalid {
                field,
                problem: format!(
                    "expected {rows} × {cols} = {} values (model `{}` takes {cols} per observation), got {}",
                    rows * cols,
                    manifest.name,
                    observations.len()
                ),
            });
        }
        if let Some((i, v)) = observations
            .iter()
            .enumerate()
            .find(|(_, v)| !v.is_finite())
        {
            return Err(LearnedError::Invalid {
                field,
                problem: format!("value {i} is {v}"),
            });
        }
        Ok(())
    }

    /// Clamps each action value to the manifest's bounds for its column, when it has bounds.
    fn clamp(&self, values: &mut [f32]) {
        let manifest = &self.manifest;
        let (low, high) = (&manifest.action_low, &manifest.action_high);
        if low.is_empty() || high.is_empty() || manifest.output_dim == 0 {
            return;
        }
        for (i, a) in values.iter_mut().enumerate() {
            let j = i % manifest.output_dim;
            if let (Some(lo), Some(hi)) = (low.get(j), high.get(j)) {
                *a = a.clamp(*lo, *hi);
            }
        }
    }
}
