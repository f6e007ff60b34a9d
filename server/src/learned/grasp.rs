//! Scoring grasp candidates with a loaded grasp-quality model: the planner's
//! [`Scorer`](graspd_grasp::Scorer) over batched forward passes of the candidates' features (a
//! large batch in two halves on two cores), with every score checked to be a probability
//! before it ranks anything.

use std::collections::BTreeMap;
use std::sync::Arc;

use graspd_grasp::{FEATURE_LEN, Scorer};
use graspd_pipeline::Scorers;

use super::model::LoadedModel;
use super::{ModelKind, ModelRegistry};

/// A grasp-quality model as the planner's scorer.
#[derive(Debug, Clone)]
pub struct GraspModel(pub Arc<LoadedModel>);

/// Candidates from which a CPU scoring pass is split in two halves run at once.
const SPLIT_ROWS: usize = 128;

impl GraspModel {
    /// One forward pass of the model over `rows` candidates.
    fn pass(&self, features: &[f32], rows: usize) -> Result<(Vec<f32>, usize), String> {
        self.0
            .model
            .forward("features", features, rows, FEATURE_LEN)
            .map_err(|err| err.to_string())
    }

    /// [`Self::pass`], split into two passes of half the candidates at once from
    /// [`SPLIT_ROWS`] up on a CPU model: one on the calling thread, one on the rayon pool the
    /// planner's other stages use (when it has two threads or more). libtorch then computes on
    /// two cores without a thread team of its own, whose start and spin cost more than they
    /// gain at these sizes.
    fn passes(&self, features: &[f32], rows: usize) -> Result<(Vec<f32>, usize), String> {
        // A wrong length goes to the unsplit pass, which names it (and `split_at` needs it).
        if rows < SPLIT_ROWS
            || self.0.model.device() != tch::Device::Cpu
            || rayon::current_num_threads() < 2
            || features.len() != rows * FEATURE_LEN
        {
            return self.pass(features, rows);
        }
        let half = rows.div_ceil(2);
        let (first, second) = features.split_at(half * FEATURE_LEN);
        let mut other = None;
        let mine = rayon::in_place_scope(|scope| {
            scope.spawn(|_| other = Some(self.pass(second, rows - half)));
            self.pass(first, half)
        });
        // The scope returns once the spawned half has run (or re-raises its panic).
        let (mut scores, cols) = mine?;
        let (rest, _) = other
            .unwrap_or_else(|| Err("the second half of a split pass did not run".to_owned()))?;
        // A half of another width gives a score count the planner refuses.
        scores.extend_from_slice(&rest);
        Ok((scores, cols))
    }
}

impl Scorer for GraspModel {
    fn score(&self, features: &[f32], rows: usize) -> Result<Vec<f32>, String> {
        let name = &self.0.manifest.name;
        let (scores, cols) = self.passes(features, rows)?;
        if cols != 1 {
            return Err(format!(
                "model `{name}` returned {cols} values per candidate, expected 1"
            ));
        }
        // A NaN or a value outside [0, 1] is a broken model, never a rank.
        if let Some((i, bad)) = scores
            .iter()
            .enumerate()
            .find(|(_, s)| !(0.0..=1.0).contains(*s))
        {
            return Err(format!(
                "model `{name}` scored candidate {i} {bad}, not a probability in [0, 1]"
            ));
        }
        Ok(scores)
    }
}

impl ModelRegistry {
    /// The grasp-quality models as the pipeline's scorers; `default` (if loaded) ranks requests
    /// that name none, else the first by name.
    #[must_use]
    pub fn scorers(&self, default: Option<&str>) -> Scorers {
        let by_name: BTreeMap<String, Arc<dyn Scorer>> = self
            .iter()
            .filter(|m| m.manifest.kind == ModelKind::GraspQuality)
            .map(|m| {
                let scorer: Arc<dyn Scorer> = Arc::new(GraspModel(Arc::clone(m)));
                (m.manifest.name.clone(), scorer)
            })
            .collect();
        Scorers::new(by_name, default)
    }
}

#[cfg(test)]
mod tests {
    use std::path::PathBuf;

    use super::*;
    use crate::learned::{Manifest, TorchModel};

    /// `models/testdata/make_testdata.py`'s grasp models, in `target/testdata/grasp_models`.
    fn dir() -> PathBuf {
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../target/testdata/grasp_models")
    }

    fn reason(registry: &ModelRegistry, file: &str) -> String {
        registry
            .refused()
            .iter()
            .find(|r| r.path.ends_with(file))
            .map(|r| r.reason.clone())
            .unwrap_or_else(|| panic!("{file} not refused: {:?}", registry.refused()))
    }

    #[test]
    fn broken_models_are_refused_by_name_and_the_good_one_served() {
        let registry = ModelRegistry::load_dir(&dir(), tch::Device::Cpu);
        assert_eq!(registry.names(), ["width_logistic"]);
        assert_eq!(registry.refused().len(), 5, "{:?}", registry.refused());
        assert!(reason(&registry, "nan.toml").contains("non-finite"));
        assert!(reason(&registry, "throws.toml").contains("always fails"));
        assert!(reason(&registry, "corrupt.toml").contains("corrupt.pt"));
        assert!(reason(&registry, "missing.toml").contains("missing.pt"));
        let old = reason(&registry, "old_spec.toml");
        assert!(
            old.contains("feature_spec `graspd-grasp-features/0`") && old.contains("retrain"),
            "{old}"
        );
        let scorers = registry.scorers(None);
        assert_eq!(scorers.names(), ["width_logistic"]);
        assert_eq!(scorers.default_name(), Some("width_logistic"));
    }

    #[test]
    fn scores_are_the_models_probabilities_in_one_batch() {
        let registry = ModelRegistry::load_dir(&dir(), tch::Device::Cpu);
        let (_, scorer) = registry.scorers(None).pick(None).unwrap().unwrap();
        let mut features = vec![0.0_f32; 3 * FEATURE_LEN];
        for (row, width) in [0.0_f32, 0.5, 1.0].iter().enumerate() {
            features[row * FEATURE_LEN + graspd_grasp::features::GRID_LEN] = *width;
        }
        let scores = scorer.score(&features, 3).unwrap();
        for (score, width) in scores.iter().zip([0.0_f32, 0.5, 1.0]) {
            let want = 1.0 / (1.0 + (-4.0 * (0.5 - width)).exp());
            assert!((score - want).abs() < 1e-6, "{scores:?}");
        }
        let err = scorer.score(&features[1..], 3).unwrap_err();
        assert!(err.starts_with("features: expected 7824 values"), "{err}");
    }

    #[test]
    fn a_split_pass_scores_every_candidate_as_alone() {
        let registry = ModelRegistry::load_dir(&dir(), tch::Device::Cpu);
        let (_, scorer) = registry.scorers(None).pick(None).unwrap().unwrap();
        let rows = SPLIT_ROWS + 37; // halves of 83 and 82 candidates
        let mut features = vec![0.0_f32; rows * FEATURE_LEN];
        for row in 0..rows {
            features[row * FEATURE_LEN + graspd_grasp::features::GRID_LEN] = row as f32 / 200.0;
        }
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(2)
            .build()
            .unwrap();
        let scores = pool.install(|| scorer.score(&features, rows)).unwrap();
        assert_eq!(scores.len(), rows);
        for (row, score) in scores.iter().enumerate() {
            let width = row as f32 / 200.0;
            let want = 1.0 / (1.0 + (-4.0 * (0.5 - width)).exp());
            assert!(
                (score - want).abs() < 1e-6,
                "candidate {row}: {score} vs {want}"
            );
        }
    }

    #[test]
    fn a_nan_score_is_an_error_not_a_rank() {
        let (manifest, manifest_text) = Manifest::read(&dir().join("nan.toml")).unwrap();
        let model = TorchModel::load("nan", &dir().join("nan.pt"), tch::Device::Cpu).unwrap();
        let scorer = GraspModel(Arc::new(LoadedModel {
            manifest,
            manifest_text,
            manifest_path: dir().join("nan.toml"),
            model,
            batcher: crate::learned::batch::Batcher::default(),
        }));
        let err = scorer.score(&vec![1.0; FEATURE_LEN], 1).unwrap_err();
        assert!(err.contains("not a probability"), "{err}");
    }
}
