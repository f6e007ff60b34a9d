//! TorchScript modules loaded through tch, and the registry of the models a server serves.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use super::{LearnedError, Manifest};

/// The row count a forward pass of `rows` rows runs at: `rows` itself up to 4, then the next
/// multiple of a quarter of the largest power of two not above `rows` (5, 6, 7, 8, 10, 12, 14,
/// 16, 20, …). At most 25 % padding, and a bounded set of shapes: 28 up to 256 rows, four more
/// per doubling.
#[must_use]
fn padded_rows(rows: usize) -> usize {
    if rows <= 4 {
        return rows;
    }
    let step = (1_usize << rows.ilog2()) / 4;
    rows.div_ceil(step) * step
}

/// A TorchScript module on a device, evaluated on 2-D `f32` batches.
pub struct TorchModel {
    name: String,
    module: tch::CModule,
    device: tch::Device,
}

impl std::fmt::Debug for TorchModel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("TorchModel")
            .field("name", &self.name)
            .field("device", &self.device)
            .finish_non_exhaustive()
    }
}

impl TorchModel {
    /// Loads a TorchScript file onto a device, in evaluation mode.
    pub fn load(name: &str, path: &Path, device: tch::Device) -> Result<Self, LearnedError> {
        let mut module =
            tch::CModule::load_on_device(path, device).map_err(|err| LearnedError::Load {
                path: path.to_owned(),
                reason: err.to_string(),
            })?;
        module.set_eval();
        Ok(Self {
            name: name.to_owned(),
            module,
            device,
        })
    }

    /// Runs the module on `rows` rows of `cols` values (row-major) and returns its output
    /// flattened row-major, with the number of values per output row.
    ///
    /// The pass runs at [`padded_rows`]`(rows)` rows, the last row repeated into the padding,
    /// whose outputs are dropped: libtorch prepares and keeps kernels for each input shape it
    /// meets (oneDNN's convolutions), so a pass at a row count it has not seen is slower, and
    /// every new count keeps about a megabyte more. Rows must be independent of each other, as
    /// in a model in evaluation mode without cross-row operations.
    pub fn forward(
        &self,
        field: &'static str,
        input: &[f32],
        rows: usize,
        cols: usize,
    ) -> Result<(Vec<f32>, usize), LearnedError> {
        let expected = rows.saturating_mul(cols);
        if input.len() != expected || rows == 0 {
            return Err(LearnedError::Shape {
                field,
                expected,
                got: input.len(),
                rows,
                cols,
            });
        }
        let failed = |err: tch::TchError| LearnedError::Inference {
            model: self.name.clone(),
            reason: err.to_string(),
        };
        let padded = padded_rows(rows);
        let shape = [
            i64::try_from(padded).unwrap_or(i64::MAX),
            i64::try_from(cols).unwrap_or(i64::MAX),
        ];
        super::apply_cpu_threads();
        let output = tch::no_grad(|| -> Result<tch::Tensor, tch::TchError> {
            let batch = if padded == rows {
                tch::Tensor::f_from_slice(input)?
            } else {
                let last = input.get(input.len() - cols..).unwrap_or_default();
                let mut values = Vec::with_capacity(padded * cols);
                values.extend_from_slice(input);
                for _ in rows..padded {
                    values.extend_from_slice(last);
                }
                tch::Tensor::f_from_slice(&values)?
            };
            let batch = batch.f_reshape(shape)?.f_to_device(self.device)?;
            self.module.forward_ts(&[batch])
        })
        .map_err(failed)?;
        let output = output
            .f_to_device(tch::Device::Cpu)
            .and_then(|t| t.f_to_kind(tch::Kind::Float))
            .and_then(|t| t.f_contiguous())
            .map_err(failed)?;
        let values = output.numel();
        let out_cols = values / padded;
        if out_cols * padded != values {
            return Err(LearnedError::Inference {
                model: self.name.clone(),
                reason: format!("output of {values} values does not split into {padded} rows"),
            });
        }
        let mut flat: Vec<f32> =
            Vec::<f32>::try_from(output.f_flatten(0, -1).map_err(failed)?).map_err(failed)?;
        flat.truncate(rows * out_cols);
        Ok((flat, out_cols))
    }

    /// The device it runs on.
    pub fn device(&self) -> tch::Device {
        self.device
    }
}

/// A loaded model with its manifest.
#[derive(Debug)]
pub struct LoadedModel {
    /// What the manifest says.
    pub manifest: Manifest,
    /// The manifest's text, as ListModels returns it.
    pub manifest_text: String,
    /// The manifest's file.
    pub manifest_path: PathBuf,
    /// The module.
    pub model: TorchModel,
    /// Calls waiting for the forward pass in progress ([`LoadedModel::act_batched`]).
    pub batcher: super::batch::Batcher,
}

/// A model the registry found and did not load, and why.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RefusedModel {
    /// Its manifest.
    pub path: PathBuf,
    /// What was wrong (names the file and the problem).
    pub reason: String,
}

/// Every model found in the models folder, by name, and the ones refused.
#[derive(Debug, Default)]
pub struct ModelRegistry {
    models: BTreeMap<String, Arc<LoadedModel>>,
    refused: Vec<RefusedModel>,
}

impl ModelRegistry {
    /// Loads every `*.toml` manifest in `dir` and the TorchScript file it names, and checks
    /// each model on one row of zeros: it must run, answer its manifest's width, and answer
    /// finite values. A missing folder is an empty registry. A model that fails any of this —
    /// an unreadable or wrong manifest, a missing or corrupt file, a forward pass that throws
    /// or answers NaN, a name already taken — is refused ([`ModelRegistry::refused`]) and the
    /// others are served.
    pub fn load_dir(dir: &Path, device: tch::Device) -> Self {
        let mut registry = Self::default();
        let Ok(entries) = std::fs::read_dir(dir) else {
            return registry;
        };
        let mut manifests: Vec<PathBuf> = entries
            .filter_map(Result::ok)
            .map(|entry| entry.path())
            .filter(|path| path.extension().is_some_and(|ext| ext == "toml"))
            .collect();
        manifests.sort();
        for path in manifests {
            match registry.load_one(dir, &path, device) {
                Ok(loaded) => {
                    registry
                        .models
                        .insert(loaded.manifest.name.clone(), Arc::new(loaded));
                }
                Err(err) => registry.refused.push(RefusedModel {
                    path,
                    reason: err.to_string(),
                }),
            }
        }
        registry
    }

    /// One manifest and its model, checked.
    fn load_one(
        &self,
        dir: &Path,
        path: &Path,
        device: tch::Device,
    ) -> Result<LoadedModel, LearnedError> {
        let (manifest, manifest_text) = Manifest::read(path)?;
        if self.models.contains_key(&manifest.name) {
            return Err(LearnedError::Load {
                path: path.to_owned(),
                reason: format!("a second model is named `{}`", manifest.name),
            });
        }
        let file = path.parent().unwrap_or(dir).join(&manifest.file);
        let model = TorchModel::load(&manifest.name, &file, device)?;
        let probe = vec![0.0_f32; manifest.input_dim];
        let (output, cols) = model.forward("probe", &probe, 1, manifest.input_dim)?;
        let refuse = |reason: String| LearnedError::Load {
            path: file.clone(),
            reason,
        };
        if cols != manifest.output_dim {
            return Err(refuse(format!(
                "answers {cols} values a row, its manifest says output_dim {}",
                manifest.output_dim
            )));
        }
        if output.iter().any(|v| !v.is_finite()) {
            return Err(refuse(format!(
                "answers non-finite values on a row of zeros: {output:?}"
            )));
        }
        Ok(LoadedModel {
            manifest,
            manifest_text,
            manifest_path: path.to_owned(),
            model,
            batcher: super::batch::Batcher::default(),
        })
    }

    /// Serves `model` (loaded earlier) under its name, unless the name is taken.
    pub(super) fn keep(&mut self, model: Arc<LoadedModel>) {
        self.models
            .entry(model.manifest.name.clone())
            .or_insert(model);
    }

    /// The models found and not loaded, with why.
    pub fn refused(&self) -> &[RefusedModel] {
        &self.refused
    }

    /// The model of this name.
    pub fn get(&self, name: &str) -> Option<Arc<LoadedModel>> {
        self.models.get(name).cloned()
    }

    /// All models, by name.
    pub fn iter(&self) -> impl Iterator<Item = &Arc<LoadedModel>> {
        self.models.values()
    }

    /// The names, for error messages.
    pub fn names(&self) -> Vec<&str> {
        self.models.keys().map(String::as_str).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn testdata(name: &str) -> PathBuf {
        PathBuf::from(env!("CARGO_MANIFEST_DIR"))
            .join("../target/testdata")
            .join(name)
    }

    /// The smoke module `models/testdata/make_testdata.py` makes into `target/testdata`:
    /// y = x·Wᵀ + b with
    /// W = [[1, 2, 3], [-1, 0, 1]] and b = [0.5, -0.5], then tanh on the second output.
    #[test]
    fn torchscript_smoke_module_gives_known_output() {
        let model = TorchModel::load("affine", &testdata("affine.pt"), tch::Device::Cpu).unwrap();
        let input = [1.0_f32, 2.0, 3.0, 0.0, -1.0, 0.5];
        let (output, cols) = model.forward("input", &input, 2, 3).unwrap();
        assert_eq!(cols, 2);
        let expected = [
            1.0 + 4.0 + 9.0 + 0.5,
            (-1.0_f32 + 3.0 - 0.5).tanh(),
            -2.0 + 1.5 + 0.5,
            (0.5_f32 - 0.5).tanh(),
        ];
        for (got, want) in output.iter().zip(expected) {
            assert!((got - want).abs() < 1e-6, "{output:?} vs {expected:?}");
        }
    }

    #[test]
    fn padded_rows_is_a_bounded_set_of_shapes_within_a_quarter() {
        let mut shapes = std::collections::BTreeSet::new();
        for rows in 1..=4096 {
            let padded = padded_rows(rows);
            assert!(
                padded >= rows && padded * 4 <= rows * 5,
                "{rows} → {padded}"
            );
            assert_eq!(
                padded_rows(padded),
                padded,
                "{rows} → {padded} is not a fixed point"
            );
            shapes.insert(padded);
            if rows == 256 {
                assert_eq!(shapes.len(), 28);
            }
        }
        assert_eq!(shapes.len(), 28 + 4 * 4);
        assert_eq!(
            (1..=17).map(padded_rows).collect::<Vec<_>>(),
            [1, 2, 3, 4, 5, 6, 7, 8, 10, 10, 12, 12, 14, 14, 16, 16, 20]
        );
    }

    /// A pass padded to its bucket answers each row as a pass of that row alone would.
    #[test]
    fn padding_rows_changes_no_answer() {
        let model = TorchModel::load("affine", &testdata("affine.pt"), tch::Device::Cpu).unwrap();
        let rows = 9; // runs at 10
        assert_eq!(padded_rows(rows), 10);
        let input: Vec<f32> = (0..rows * 3).map(|i| i as f32 * 0.1 - 1.0).collect();
        let (output, cols) = model.forward("input", &input, rows, 3).unwrap();
        assert_eq!((output.len(), cols), (rows * 2, 2));
        for (row, got) in input.chunks(3).zip(output.chunks(2)) {
            let (alone, _) = model.forward("input", row, 1, 3).unwrap();
            assert!(
                got.iter().zip(&alone).all(|(g, a)| (g - a).abs() < 1e-6),
                "{got:?} vs {alone:?}"
            );
        }
    }

    #[test]
    fn wrong_shape_names_the_field() {
        let model = TorchModel::load("affine", &testdata("affine.pt"), tch::Device::Cpu).unwrap();
        let err = model
            .forward("observations", &[1.0, 2.0], 1, 3)
            .unwrap_err();
        assert_eq!(
            err.to_string(),
            "observations: expected 3 values (1 rows of 3), got 2"
        );
    }

    #[test]
    fn missing_model_file_is_a_load_error() {
        let err = TorchModel::load("x", &testdata("nope.pt"), tch::Device::Cpu).unwrap_err();
        assert!(matches!(err, LearnedError::Load { .. }), "{err}");
    }
}
