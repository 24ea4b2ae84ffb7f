//! Model files: safetensors (readable by JAX/PyTorch peers) with the architecture, algorithm,
//! α, feature spec and seed in the metadata. A file whose architecture or feature spec does
//! not match is refused with a message saying what differs.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use safetensors::tensor::{Dtype, TensorView};
use safetensors::SafeTensors;
use thiserror::Error;

use crate::mlp::Mlp;

/// The feature spec this learner reads (spec/mpl.md section 2).
pub const FEATURE_SPEC: &str = "mpl-features-v1: 20 floats in [-1,1] (spec/mpl.md section 2); outputs H normalised (inner, height, speed, safety)";
/// Activations of the network.
pub const ACTIVATION: &str = "tanh-hidden,sigmoid-out";

/// Why a model file cannot be used.
#[derive(Debug, Error)]
pub enum WeightsError {
    /// The file cannot be read or written.
    #[error("{path}: {cause}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The OS error.
        cause: std::io::Error,
    },
    /// Not a valid model file.
    #[error("{path}: not a valid model file: {reason}")]
    Format {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// A valid file for another model.
    #[error("{path}: {what} is {found:?}, this learner needs {expected:?}")]
    Mismatch {
        /// The file.
        path: PathBuf,
        /// Which property differs.
        what: &'static str,
        /// The file's value.
        found: String,
        /// The value needed.
        expected: String,
    },
}

/// A trained model: architecture, parameters and how they were made.
#[derive(Debug, Clone, PartialEq)]
pub struct Model {
    /// The architecture.
    pub mlp: Mlp,
    /// Flat parameters.
    pub params: Vec<f64>,
    /// Metadata (algorithm, alpha, seed, steps, data, ...).
    pub meta: HashMap<String, String>,
    /// Learned per-parameter step sizes (Meta-SGD), laid out as `params`; saved as the
    /// tensors `step_sizes.layers.{i}.weight` and `.bias`.
    pub step_sizes: Option<Vec<f64>>,
}

impl Model {
    /// The α the model was trained with (test-time step), if recorded.
    pub fn alpha(&self) -> Option<f64> {
        self.meta.get("alpha").and_then(|a| a.parse().ok())
    }

    /// Writes the model atomically.
    pub fn save(&self, path: &Path) -> Result<(), WeightsError> {
        let io = |cause| WeightsError::Io {
            path: path.to_path_buf(),
            cause,
        };
        let sizes = self.mlp.sizes();
        let mut bytes: Vec<(String, Vec<u8>, Vec<usize>)> = Vec::new();
        let vectors = std::iter::once(("", &self.params))
            .chain(self.step_sizes.iter().map(|s| (STEP_SIZES, s)));
        for (prefix, values) in vectors {
            let mut off = 0;
            for (i, w) in sizes.windows(2).enumerate() {
                let (din, dout) = (w[0], w[1]);
                let take = |from: usize, n: usize| {
                    values[from..from + n]
                        .iter()
                        .flat_map(|v| v.to_le_bytes())
                        .collect::<Vec<u8>>()
                };
                bytes.push((
                    format!("{prefix}layers.{i}.weight"),
                    take(off, din * dout),
                    vec![din, dout],
                ));
                off += din * dout;
                bytes.push((
                    format!("{prefix}layers.{i}.bias"),
                    take(off, dout),
                    vec![dout],
                ));
                off += dout;
            }
        }
        let views: Vec<(String, TensorView)> = bytes
            .iter()
            .map(|(n, b, s)| TensorView::new(Dtype::F64, s.clone(), b).map(|v| (n.clone(), v)))
            .collect::<Result<_, _>>()
            .map_err(|e| WeightsError::Format {
                path: path.to_path_buf(),
                reason: e.to_string(),
            })?;
        let mut meta = self.meta.clone();
        meta.insert("architecture".into(), arch_text(sizes));
        meta.insert("activation".into(), ACTIVATION.into());
        meta.insert("feature_spec".into(), FEATURE_SPEC.into());
        meta.insert(
            "layout".into(),
            "W[fan_in, fan_out] row-major, then b, layer by layer".into(),
        );
        let data = safetensors::serialize(views, Some(meta)).map_err(|e| WeightsError::Format {
            path: path.to_path_buf(),
            reason: e.to_string(),
        })?;
        mpl_files::write_atomic(path, &data).map_err(io)
    }

    /// Reads a model and checks it against the architecture `expected`.
    pub fn load(path: &Path, expected: &Mlp) -> Result<Self, WeightsError> {
        let bytes =
            mpl_files::read_limited(path, mpl_files::MODEL_FILE_LIMIT).map_err(|cause| {
                WeightsError::Io {
                    path: path.to_path_buf(),
                    cause,
                }
            })?;
        let bad = |reason: String| WeightsError::Format {
            path: path.to_path_buf(),
            reason,
        };
        let (_, header) = SafeTensors::read_metadata(&bytes).map_err(|e| bad(e.to_string()))?;
        let meta: HashMap<String, String> = header
            .metadata()
            .clone()
            .unwrap_or_default()
            .into_iter()
            .collect();
        let mismatch =
            |what: &'static str, found: String, expected: String| WeightsError::Mismatch {
                path: path.to_path_buf(),
                what,
                found,
                expected,
            };
        let arch = meta.get("architecture").cloned().unwrap_or_default();
        if arch != arch_text(expected.sizes()) {
            return Err(mismatch("architecture", arch, arch_text(expected.sizes())));
        }
        for (key, want) in [("feature_spec", FEATURE_SPEC), ("activation", ACTIVATION)] {
            let found = meta.get(key).cloned().unwrap_or_default();
            if found != want {
                return Err(mismatch(
                    if key == "feature_spec" {
                        "the feature spec"
                    } else {
                        "the activation"
                    },
                    found,
                    want.into(),
                ));
            }
        }
        let tensors = SafeTensors::deserialize(&bytes).map_err(|e| bad(e.to_string()))?;
        let params = read_vector(&tensors, expected, "", &bad)?;
        let step_sizes = if tensors.names().iter().any(|n| n.starts_with(STEP_SIZES)) {
            Some(read_vector(&tensors, expected, STEP_SIZES, &bad)?)
        } else {
            None
        };
        Ok(Self {
            mlp: expected.clone(),
            params,
            meta,
            step_sizes,
        })
    }
}

/// Prefix of the step-size tensors' names.
const STEP_SIZES: &str = "step_sizes.";

/// The flat vector of the tensors `{prefix}layers.{i}.weight` and `.bias`, checked finite.
fn read_vector(
    tensors: &SafeTensors,
    expected: &Mlp,
    prefix: &str,
    bad: &dyn Fn(String) -> WeightsError,
) -> Result<Vec<f64>, WeightsError> {
    {
        let mut params = Vec::with_capacity(expected.n_params());
        for (i, w) in expected.sizes().windows(2).enumerate() {
            for (name, shape) in [
                (format!("{prefix}layers.{i}.weight"), vec![w[0], w[1]]),
                (format!("{prefix}layers.{i}.bias"), vec![w[1]]),
            ] {
                let t = tensors
                    .tensor(&name)
                    .map_err(|e| bad(format!("{name}: {e}")))?;
                if t.dtype() != Dtype::F64 || t.shape() != shape.as_slice() {
                    return Err(bad(format!(
                        "{name} is {:?} {:?}, expected F64 {shape:?}",
                        t.dtype(),
                        t.shape()
                    )));
                }
                params.extend(
                    t.data()
                        .chunks_exact(8)
                        .map(|c| f64::from_le_bytes(c.try_into().unwrap_or([0; 8]))),
                );
            }
        }
        if let Some(i) = params.iter().position(|p| !p.is_finite()) {
            return Err(bad(format!("{prefix}parameter {i} is not finite")));
        }
        Ok(params)
    }
}

fn arch_text(sizes: &[usize]) -> String {
    sizes
        .iter()
        .map(|s| s.to_string())
        .collect::<Vec<_>>()
        .join("-")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trips_and_refuses_another_architecture() {
        let m = Mlp::new(&[20, 8, 4]);
        let model = Model {
            mlp: m.clone(),
            params: m.glorot(3),
            meta: HashMap::from([
                ("algorithm".into(), "maml".into()),
                ("alpha".into(), "0.5".into()),
            ]),
            step_sizes: None,
        };
        let path =
            std::env::temp_dir().join(format!("mpl-weights-{}.safetensors", std::process::id()));
        model.save(&path).unwrap();
        let back = Model::load(&path, &m).unwrap();
        assert_eq!(back.params, model.params);
        assert_eq!(back.alpha(), Some(0.5));
        assert_eq!(back.meta["algorithm"], "maml");
        assert_eq!(back.step_sizes, None);
        let with_steps = Model {
            step_sizes: Some((0..m.n_params()).map(|i| 0.01 * i as f64).collect()),
            ..model.clone()
        };
        with_steps.save(&path).unwrap();
        let back = Model::load(&path, &m).unwrap();
        assert_eq!(
            (&back.params, &back.step_sizes),
            (&with_steps.params, &with_steps.step_sizes)
        );
        let err = Model::load(&path, &Mlp::new(&[20, 16, 4]))
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("architecture is \"20-8-4\"") && err.contains("\"20-16-4\""),
            "{err}"
        );
        std::fs::write(&path, b"not a model").unwrap();
        assert!(matches!(
            Model::load(&path, &m),
            Err(WeightsError::Format { .. })
        ));
        std::fs::remove_file(&path).ok();
    }

    #[test]
    fn a_missing_file_is_named_once_with_its_os_error_once() {
        let path = std::path::Path::new("/nonexistent/mpl/maml.safetensors");
        let e = Model::load(path, &Mlp::paper()).unwrap_err();
        // How a binary prints it (anyhow's `{:#}`): the message, then each source after ": ".
        let mut shown = e.to_string();
        let mut cause = std::error::Error::source(&e);
        while let Some(c) = cause {
            shown = format!("{shown}: {c}");
            cause = c.source();
        }
        assert!(
            shown.starts_with("/nonexistent/mpl/maml.safetensors: "),
            "{shown}"
        );
        assert_eq!(shown.matches("maml.safetensors").count(), 1, "{shown}");
        assert_eq!(
            shown.matches("No such file or directory").count(),
            1,
            "{shown}"
        );
    }
}
