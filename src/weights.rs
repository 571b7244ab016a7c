//! Reading and checking a weights file (`python/stpotr/train/export.py`): safetensors with string metadata
//! `format`, `format_version`, `config`, `stats`, `training` and `digest`. The model builder asks
//! the [`Tensors`] store for each tensor it needs by name and shape (so the expected list follows
//! from the config, ablations included); whatever is left unasked at the end is an unexpected
//! tensor.
//!
//! `digest` binds the file's content, so that a file changed after export (a config edited, a
//! tensor or the stats replaced) is refused rather than loaded with in-range but wrong values. It
//! is "sha256:" and the lowercase hex SHA-256 of these bytes, where u64 is 8 bytes little-endian
//! and field(s) is u64(byte length of s) followed by s (strings in UTF-8):
//!
//! ```text
//! u64(number of metadata entries but `digest`)
//! for each metadata entry but `digest`, by key:  field(key) field(value)
//! u64(number of tensors)
//! for each tensor, by name:  field(name) field(dtype as the header names it, e.g. "F32")
//!                            u64(rank) u64(each dimension) field(the tensor's data bytes)
//! ```
//!
//! Keys and names are ordered by their UTF-8 bytes. Every metadata entry is covered, `training`
//! too (`stpotr eval` reads its test recordings and baseline parameters from it).
//! `python/stpotr/train/export.py` computes the same bytes with `hashlib`; [`seal`] adds the digest to a file.

use std::collections::{BTreeMap, HashMap};

use safetensors::tensor::TensorView;
use safetensors::{Dtype, SafeTensors};
use sha2::{Digest as _, Sha256};

use crate::frame::Stats;
use crate::{config::Config, error::Error};

pub const FORMAT: &str = "stpotr";
pub const FORMAT_VERSION: &str = "1";
/// The metadata entry that holds the digest, and the prefix that names its hash.
pub const DIGEST: &str = "digest";
pub const DIGEST_PREFIX: &str = "sha256:";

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
        WeightsFile::parse_with(bytes, None)
    }

    /// [`WeightsFile::parse`], `release` called with each tensor's bytes once they are hashed and
    /// again once they are copied out ([`Tensors::release`]).
    pub fn parse_with(
        bytes: &'a [u8],
        release: Option<Release<'a>>,
    ) -> Result<WeightsFile<'a>, Error> {
        let (st, metadata) = read(bytes)?;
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
        // Before anything the file says about itself is believed.
        let found = metadata.get(DIGEST).ok_or(Error::MissingDigest)?;
        let computed = content_digest(&metadata, &st, release);
        if *found != computed {
            return Err(Error::DigestMismatch {
                found: found.clone(),
                computed,
            });
        }
        let config = Config::from_json(get("config")?)?;
        let stats = Stats::from_json(get("stats")?)?;
        let tensors = Tensors {
            views: st
                .iter()
                .map(|(name, view)| (name.to_string(), view))
                .collect(),
            release,
        };
        Ok(WeightsFile {
            metadata,
            config,
            stats,
            tensors,
        })
    }
}

/// The digest of a file's content (the layout in the module doc): every metadata entry but
/// [`DIGEST`] and every tensor (each handed to `release` once hashed, so that a mapped file's
/// pages need not all be resident at once).
fn content_digest(
    metadata: &BTreeMap<String, String>,
    st: &SafeTensors,
    release: Option<Release<'_>>,
) -> String {
    fn u64(h: &mut Sha256, n: usize) {
        h.update((n as u64).to_le_bytes());
    }
    fn field(h: &mut Sha256, b: &[u8]) {
        u64(h, b.len());
        h.update(b);
    }
    let mut h = Sha256::new();
    let entries: Vec<_> = metadata.iter().filter(|(k, _)| *k != DIGEST).collect();
    u64(&mut h, entries.len());
    // A BTreeMap of Strings iterates in byte order.
    for (key, value) in entries {
        field(&mut h, key.as_bytes());
        field(&mut h, value.as_bytes());
    }
    let mut tensors = st.tensors();
    tensors.sort_by(|a, b| a.0.cmp(&b.0));
    u64(&mut h, tensors.len());
    for (name, view) in &tensors {
        field(&mut h, name.as_bytes());
        field(&mut h, view.dtype().to_string().as_bytes());
        u64(&mut h, view.shape().len());
        for &d in view.shape() {
            u64(&mut h, d);
        }
        field(&mut h, view.data());
        if let Some(release) = release {
            release(view.data());
        }
    }
    let hex: String = h.finalize().iter().map(|b| format!("{b:02x}")).collect();
    format!("{DIGEST_PREFIX}{hex}")
}

/// The digest that `bytes`, a safetensors file, should carry (its own `digest` entry left out).
pub fn digest(bytes: &[u8]) -> Result<String, Error> {
    let (st, metadata) = read(bytes)?;
    Ok(content_digest(&metadata, &st, None))
}

/// `bytes` with its `digest` entry set to its content's: for tools and tests that craft files.
/// The tensors and every other entry are unchanged (the header's order may differ).
pub fn seal(bytes: &[u8]) -> Result<Vec<u8>, Error> {
    let (st, mut metadata) = read(bytes)?;
    metadata.insert(DIGEST.to_string(), content_digest(&metadata, &st, None));
    let views: Vec<(String, TensorView)> = st.tensors();
    safetensors::serialize(views, Some(metadata.into_iter().collect()))
        .map_err(|e| Error::SafeTensors(e.to_string()))
}

/// The parsed file and its metadata (empty when it has none).
fn read(bytes: &[u8]) -> Result<(SafeTensors<'_>, BTreeMap<String, String>), Error> {
    let st = SafeTensors::deserialize(bytes).map_err(|e| Error::SafeTensors(e.to_string()))?;
    // The metadata again, which `SafeTensors` parsed but does not hand out.
    let (_, header) =
        SafeTensors::read_metadata(bytes).map_err(|e| Error::SafeTensors(e.to_string()))?;
    let metadata = header
        .metadata()
        .as_ref()
        .map(|m| m.iter().map(|(k, v)| (k.clone(), v.clone())).collect())
        .unwrap_or_default();
    Ok((st, metadata))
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

impl<'a> Tensors<'a> {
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

    /// The tensors under no prefix: where the network's modules are built from
    /// ([`Scope::pp`]).
    pub fn root(&mut self) -> Scope<'_, 'a> {
        Scope {
            tensors: self,
            prefix: String::new(),
        }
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

/// The file's tensors under a name prefix, as candle's `VarBuilder::pp`: a module is built from
/// `scope.pp("q")` and takes its `"weight"`, so each name is written once, where its module is.
pub struct Scope<'t, 'a> {
    tensors: &'t mut Tensors<'a>,
    prefix: String,
}

impl<'a> Scope<'_, 'a> {
    /// The tensors under `{prefix}.{name}`.
    pub fn pp(&mut self, name: impl std::fmt::Display) -> Scope<'_, 'a> {
        Scope {
            prefix: self.name(name),
            tensors: self.tensors,
        }
    }

    /// [`Tensors::take`] of `{prefix}.{name}`.
    pub fn take(&mut self, name: &str, shape: &[usize]) -> Result<Vec<f32>, Error> {
        self.tensors.take(&self.name(name), shape)
    }

    /// The full name of `name` under this prefix.
    pub fn name(&self, name: impl std::fmt::Display) -> String {
        if self.prefix.is_empty() {
            name.to_string()
        } else {
            format!("{}.{name}", self.prefix)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Model;

    const FIXTURE: &[u8] = include_bytes!("../tests/fixtures/full.safetensors");

    /// Two tensors and two metadata entries, one of them not ASCII: the digest both
    /// `python/stpotr/train/export.py` and this module compute (`tests/test_digest.py` pins the same value).
    #[test]
    fn the_digest_follows_the_documented_layout() {
        let (a, b) = ([0u8; 8], [1.0f32, -2.0].map(f32::to_le_bytes).concat());
        let views = vec![
            ("b", TensorView::new(Dtype::F32, vec![2], &b).unwrap()),
            ("a", TensorView::new(Dtype::F32, vec![2, 1], &a).unwrap()),
        ];
        let meta = [("format", "stpotr"), ("x", "é")]
            .map(|(k, v)| (k.to_string(), v.to_string()))
            .into();
        let bytes = safetensors::serialize(views, Some(meta)).unwrap();
        const EXPECTED: &str =
            "sha256:245153ab3f85827a7d2873bf0edf15881e4f679a29f60d580ccffab215233c16";
        assert_eq!(digest(&bytes).unwrap(), EXPECTED);
        // By hand, from the layout.
        let field = |b: &[u8]| [&(b.len() as u64).to_le_bytes()[..], b].concat();
        let n = |v: u64| v.to_le_bytes().to_vec();
        let message = [
            n(2),
            field(b"format"),
            field(b"stpotr"),
            field(b"x"),
            field("é".as_bytes()),
            n(2),
            field(b"a"),
            field(b"F32"),
            n(2),
            n(2),
            n(1),
            field(&a),
            field(b"b"),
            field(b"F32"),
            n(1),
            n(2),
            field(&b),
        ]
        .concat();
        let hex: String = Sha256::digest(&message)
            .iter()
            .map(|b| format!("{b:02x}"))
            .collect();
        assert_eq!(format!("{DIGEST_PREFIX}{hex}"), EXPECTED);
        // Sealing sets it and changes nothing else; a second seal changes nothing.
        let sealed = seal(&bytes).unwrap();
        let (_, meta) = read(&sealed).unwrap();
        assert_eq!(meta[DIGEST], EXPECTED);
        assert_eq!(digest(&sealed).unwrap(), EXPECTED);
        assert_eq!(read(&seal(&sealed).unwrap()).unwrap().1, meta);
    }

    /// The fixture with its tensors or metadata changed by `edit`, serialised again (unsealed:
    /// its old digest, if `edit` leaves one).
    fn edited(edit: impl FnOnce(&mut Vec<Owned>, &mut BTreeMap<String, String>)) -> Vec<u8> {
        let (st, mut meta) = read(FIXTURE).unwrap();
        let mut tensors: Vec<_> = st
            .tensors()
            .into_iter()
            .map(|(n, v)| (n, v.dtype(), v.shape().to_vec(), v.data().to_vec()))
            .collect();
        edit(&mut tensors, &mut meta);
        let views: Vec<_> = tensors
            .iter()
            .map(|(n, d, s, b)| (n.clone(), TensorView::new(*d, s.clone(), b).unwrap()))
            .collect();
        safetensors::serialize(views, Some(meta.into_iter().collect())).unwrap()
    }

    type Owned = (String, Dtype, Vec<usize>, Vec<u8>);

    fn find<'a>(tensors: &'a mut [Owned], name: &str) -> &'a mut Owned {
        tensors.iter_mut().find(|t| t.0 == name).unwrap()
    }

    fn refused(bytes: &[u8]) -> String {
        Model::from_bytes(bytes).unwrap_err().to_string()
    }

    fn set_config(meta: &mut BTreeMap<String, String>, from: &str, to: &str) {
        let cfg = meta["config"].replace(from, to);
        assert_ne!(cfg, meta["config"], "{from} is not in the config");
        meta.insert("config".into(), cfg);
    }

    #[test]
    fn a_file_changed_after_export_is_refused() {
        Model::from_bytes(FIXTURE).unwrap();
        let mismatch = |bytes: &[u8]| {
            let msg = refused(bytes);
            assert!(
                msg.contains("does not match the content's")
                    && msg.contains("changed after export"),
                "{msg}"
            );
        };
        // One bit of one weight.
        mismatch(&edited(|t, _| find(t, "pose.head.weight").3[5] ^= 1));
        // A tensor renamed, or its shape transposed (the same bytes).
        mismatch(&edited(|t, _| find(t, "pose.head.weight").0.push('x')));
        mismatch(&edited(|t, _| find(t, "pose.head.weight").2.reverse()));
        // The config: another n_in (which parses and builds: n_in only sizes the encodings).
        mismatch(&edited(|_, m| set_config(m, "\"n_in\": 5", "\"n_in\": 6")));
        Model::from_bytes(
            &seal(&edited(|_, m| set_config(m, "\"n_in\": 5", "\"n_in\": 6"))).unwrap(),
        )
        .unwrap();
        mismatch(&edited(|_, m| {
            set_config(m, "\"pe_alpha\": 10.0", "\"pe_alpha\": 10.5")
        }));
        // The stats, the training record, a new entry.
        mismatch(&edited(|_, m| {
            let stats = m["stats"].replacen("0.", "0.1", 1);
            m.insert("stats".into(), stats);
        }));
        mismatch(&edited(|_, m| {
            m.insert("training".into(), "{}".into());
        }));
        mismatch(&edited(|_, m| {
            m.insert("note".into(), "hello".into());
        }));
        // Another digest, or none.
        mismatch(&edited(|_, m| {
            m.insert(DIGEST.into(), format!("{DIGEST_PREFIX}{}", "0".repeat(64)));
        }));
        let missing = refused(&edited(|_, m| {
            m.remove(DIGEST);
        }));
        assert!(
            missing.contains("no `digest` entry") && missing.contains("stpotr.train.export seal"),
            "{missing}"
        );
        assert!(matches!(
            Model::from_bytes(&edited(|_, m| {
                m.remove(DIGEST);
            })),
            Err(Error::MissingDigest)
        ));
    }

    #[test]
    fn the_calibrated_gains_are_covered() {
        let fixture = include_bytes!("../tests/fixtures/frame_gains.safetensors");
        let (st, mut meta) = read(fixture).unwrap();
        let mut cfg: serde_json::Value = serde_json::from_str(&meta["config"]).unwrap();
        cfg.as_object_mut().unwrap().remove("gains");
        meta.insert("config".into(), cfg.to_string());
        let bytes = safetensors::serialize(st.tensors(), Some(meta.into_iter().collect())).unwrap();
        assert!(refused(&bytes).contains("does not match the content's"));
        // Sealed again it loads: only the digest tells the two apart.
        let model = Model::from_bytes(&seal(&bytes).unwrap()).unwrap();
        assert!(model.config().gains.is_none());
    }

    /// Values a sealed file may carry but a model may not: each refused for what it is.
    #[test]
    fn sealed_files_are_still_checked() {
        for (from, to, expected) in [
            (
                "\"pe_alpha\": 10.0",
                "\"pe_alpha\": 1e300",
                "pe_alpha is 1e300, expected 0 < pe_alpha <= 1000",
            ),
            (
                "\"ln_eps\": 1e-05",
                "\"ln_eps\": 1e300",
                "ln_eps is 1e300, expected 1e-12 <= ln_eps < 1",
            ),
        ] {
            let msg = refused(&seal(&edited(|_, m| set_config(m, from, to))).unwrap());
            assert!(
                msg.contains("invalid model config") && msg.contains(expected),
                "{msg}"
            );
        }
        let nan = edited(|t, _| {
            find(t, "pose.head.bias").3[..4].copy_from_slice(&f32::NAN.to_le_bytes())
        });
        let msg = refused(&seal(&nan).unwrap());
        assert!(
            msg.contains("`pose.head.bias` contains a NaN or infinite value"),
            "{msg}"
        );
    }
}
