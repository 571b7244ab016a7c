//! Reading and checking a weights file (`training/export.py`): safetensors with string metadata
//! `format`, `format_version`, `config` and `stats`. The model builder asks the [`Tensors`] store
//! for each tensor it needs by name and shape (so the expected list follows from the config,
//! ablations included); whatever is left unasked at the end is an unexpected tensor.

use std::collections::{BTreeMap, HashMap};

use safetensors::{Dtype, SafeTensors};

use crate::frame::Stats;
use crate::{Config, Error};

pub const FORMAT: &str = "stpotr";
pub const FORMAT_VERSION: &str = "1";

/// No value of a trained model comes near this (the bundled one's largest is under 10); a
/// tensor beyond it is corrupt, and would drive predictions to overflow.
pub const MAX_VALUE: f32 = 1e5;

/// The parsed, not yet checked content of a weights file.
pub struct WeightsFile<'a> {
    pub metadata: BTreeMap<String, String>,
    pub config: Config,
    pub stats: Stats,
    pub tensors: Tensors<'a>,
}

impl<'a> WeightsFile<'a> {
    pub fn parse(bytes: &'a [u8]) -> Result<WeightsFile<'a>, Error> {
        let st = SafeTensors::deserialize(bytes).map_err(|e| Error::SafeTensors(e.to_string()))?;
        // The metadata again, which `SafeTensors` parsed but does not hand out.
        let (_, header) =
            SafeTensors::read_metadata(bytes).map_err(|e| Error::SafeTensors(e.to_string()))?;
        let metadata: BTreeMap<String, String> = header
            .metadata()
            .as_ref()
            .map(|m| m.iter().map(|(k, v)| (k.clone(), v.clone())).collect())
            .unwrap_or_default();
        let get = |key: &str| {
            metadata
                .get(key)
                .ok_or_else(|| Error::MissingMetadata(key.to_string()))
        };
        for (key, expected) in [("format", FORMAT), ("format_version", FORMAT_VERSION)] {
            let found = get(key)?;
            if found != expected {
                return Err(Error::BadMetadata {
                    key: key.to_string(),
                    expected: expected.to_string(),
                    found: found.clone(),
                });
            }
        }
        let config = Config::from_json(get("config")?)?;
        let stats = Stats::from_json(get("stats")?)?;
        let tensors = Tensors {
            views: st
                .iter()
                .map(|(name, view)| (name.to_string(), view))
                .collect(),
            release: None,
        };
        Ok(WeightsFile {
            metadata,
            config,
            stats,
            tensors,
        })
    }
}

/// See [`Tensors::release`].
pub type Release<'a> = &'a dyn Fn(&[u8]);

/// The file's tensors, handed out once each after their dtype, shape and values are checked.
pub struct Tensors<'a> {
    views: HashMap<String, safetensors::tensor::TensorView<'a>>,
    /// Called with each tensor's bytes once they are copied out (lets a memory-mapped file drop
    /// its pages as the model is built, so loading peaks near the model's own size).
    pub release: Option<Release<'a>>,
}

impl Tensors<'_> {
    /// The f32 values of tensor `name`, which must have exactly `shape` and be finite.
    pub fn take(&mut self, name: &str, shape: &[usize]) -> Result<Vec<f32>, Error> {
        let view = self
            .views
            .remove(name)
            .ok_or_else(|| Error::MissingTensor {
                name: name.to_string(),
                expected: shape.to_vec(),
            })?;
        if view.dtype() != Dtype::F32 {
            return Err(Error::TensorDtype {
                name: name.to_string(),
                found: view.dtype().to_string(),
            });
        }
        if view.shape() != shape {
            return Err(Error::TensorShape {
                name: name.to_string(),
                expected: shape.to_vec(),
                found: view.shape().to_vec(),
            });
        }
        // safetensors checked that the byte length matches dtype and shape; data are little-endian.
        let values: Vec<f32> = view
            .data()
            .chunks_exact(4)
            .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
            .collect();
        if let Some(release) = self.release {
            release(view.data());
        }
        if let Some(index) = values.iter().position(|v| !v.is_finite()) {
            return Err(Error::NonFiniteTensor {
                name: name.to_string(),
                index,
            });
        }
        if let Some(index) = values.iter().position(|v| v.abs() > MAX_VALUE) {
            return Err(Error::TensorValue {
                name: name.to_string(),
                index,
                value: values[index] as f64,
                rule: format!("within +-{MAX_VALUE:e}"),
            });
        }
        Ok(values)
    }

    /// Errors if any tensor was never asked for (reported in name order, for stable messages).
    pub fn finish(self) -> Result<(), Error> {
        let mut left: Vec<_> = self.views.into_iter().collect();
        left.sort_by(|a, b| a.0.cmp(&b.0));
        match left.into_iter().next() {
            Some((name, view)) => Err(Error::UnexpectedTensor {
                name,
                shape: view.shape().to_vec(),
            }),
            None => Ok(()),
        }
    }
}
