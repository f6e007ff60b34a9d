//! The models a running server serves, and reloading them: a new load of the models folder
//! replaces what it loaded well, and where a file is now refused (corrupt, a wrong manifest, a
//! model that throws or answers NaN) the model loaded from it before keeps serving. The
//! PlanGrasps pipeline's scorers follow every reload.

use std::path::PathBuf;
use std::sync::{Arc, RwLock};

use graspd_pipeline::Pipeline;

use super::ModelRegistry;

/// What a reload did.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct Reload {
    /// Models served now, by name.
    pub loaded: Vec<String>,
    /// Models whose new file was refused and whose previous load keeps serving.
    pub kept: Vec<String>,
    /// Files refused (with why), kept models' included.
    pub refused: Vec<(PathBuf, String)>,
}

/// The served registry, swapped whole on reload.
#[derive(Debug)]
pub struct ServedModels {
    current: RwLock<Arc<ModelRegistry>>,
    dir: PathBuf,
    device: tch::Device,
    grasp_model: Option<String>,
}

impl ServedModels {
    /// Serves `registry`, loaded from `dir` onto `device`; `grasp_model` is the configured
    /// default grasp-quality model.
    pub fn new(
        registry: ModelRegistry,
        dir: PathBuf,
        device: tch::Device,
        grasp_model: Option<String>,
    ) -> Self {
        Self {
            current: RwLock::new(Arc::new(registry)),
            dir,
            device,
            grasp_model,
        }
    }

    /// The registry served now (a call keeps the one it started with).
    pub fn current(&self) -> Arc<ModelRegistry> {
        Arc::clone(
            &self
                .current
                .read()
                .unwrap_or_else(std::sync::PoisonError::into_inner),
        )
    }

    /// Loads the folder again and serves the result, keeping each model whose file is refused
    /// now but loaded before; `pipeline` gets the new grasp-quality scorers.
    pub fn reload(&self, pipeline: &Pipeline) -> Reload {
        let old = self.current();
        let mut fresh = ModelRegistry::load_dir(&self.dir, self.device);
        let mut kept = Vec::new();
        let refused_paths: Vec<PathBuf> = fresh.refused().iter().map(|r| r.path.clone()).collect();
        for model in old.iter() {
            let refused_now = refused_paths.iter().any(|p| p == &model.manifest_path);
            if refused_now && fresh.get(&model.manifest.name).is_none() {
                fresh.keep(Arc::clone(model));
                kept.push(model.manifest.name.clone());
            }
        }
        let report = Reload {
            loaded: fresh.names().iter().map(|n| (*n).to_owned()).collect(),
            kept,
            refused: fresh
                .refused()
                .iter()
                .map(|r| (r.path.clone(), r.reason.clone()))
                .collect(),
        };
        pipeline.set_scorers(fresh.scorers(self.grasp_model.as_deref()));
        *self
            .current
            .write()
            .unwrap_or_else(std::sync::PoisonError::into_inner) = Arc::new(fresh);
        report
    }

    /// Reloads and logs what happened.
    pub fn reload_logged(&self, pipeline: &Pipeline) {
        let report = self.reload(pipeline);
        for (path, reason) in &report.refused {
            tracing::error!(path = %path.display(), %reason, "model refused on reload");
        }
        tracing::info!(loaded = ?report.loaded, kept_previous = ?report.kept, "models reloaded");
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use graspd_pipeline::{RobotRegistry, Scorers, Unobserved};

    /// `make_testdata.py`'s grasp models.
    fn testdata() -> PathBuf {
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../target/testdata/grasp_models")
    }

    fn folder() -> PathBuf {
        let dir = std::env::temp_dir().join(format!("graspd-served-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        for file in ["width_logistic.pt", "width_logistic.toml"] {
            std::fs::copy(testdata().join(file), dir.join(file)).unwrap();
        }
        dir
    }

    #[test]
    fn a_reload_keeps_a_model_whose_new_file_is_refused_and_follows_the_rest() {
        let dir = folder();
        let cpu = tch::Device::Cpu;
        let served = ServedModels::new(ModelRegistry::load_dir(&dir, cpu), dir.clone(), cpu, None);
        let pipeline = Pipeline::new(
            Arc::new(RobotRegistry::default()),
            Scorers::none(),
            Arc::new(Unobserved),
        );
        assert!(pipeline.scorers().names().is_empty());
        // A reload hands the pipeline the scorers.
        let report = served.reload(&pipeline);
        assert_eq!(report.loaded, ["width_logistic"]);
        assert_eq!(pipeline.scorers().names(), ["width_logistic"]);
        // The file goes corrupt, and a NaN model appears: the old model keeps serving, the NaN
        // one is refused.
        std::fs::write(dir.join("width_logistic.pt"), b"not a model").unwrap();
        for file in ["nan.pt", "nan.toml"] {
            std::fs::copy(testdata().join(file), dir.join(file)).unwrap();
        }
        let report = served.reload(&pipeline);
        assert_eq!(report.loaded, ["width_logistic"]);
        assert_eq!(report.kept, ["width_logistic"]);
        assert_eq!(report.refused.len(), 2, "{report:?}");
        assert_eq!(served.current().names(), ["width_logistic"]);
        assert_eq!(pipeline.scorers().names(), ["width_logistic"]);
        // A manifest removed: the model goes.
        std::fs::remove_file(dir.join("width_logistic.toml")).unwrap();
        let report = served.reload(&pipeline);
        assert!(
            report.loaded.is_empty() && report.kept.is_empty(),
            "{report:?}"
        );
        assert!(pipeline.scorers().names().is_empty());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
