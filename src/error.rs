//! The model's errors: [`Error`] (loading and predicting) and [`InputError`] (the arguments of a
//! prediction); the follow-ahead functions have their own, `follow::FollowError`. Every message
//! names what is wrong (path, tensor, shape, index).

use std::path::PathBuf;

#[derive(thiserror::Error, Debug)]
pub enum Error {
    #[error("cannot read weights file {path}: {source}", path = .path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },

    /// Weights are read from regular files only (a FIFO would block, a device never end).
    #[error("weights path {path} is {what}, not a regular file", path = .path.display())]
    NotAFile { path: PathBuf, what: &'static str },

    #[error("not a valid safetensors file: {0}")]
    SafeTensors(String),

    #[error("weights metadata has no `{0}` entry")]
    MissingMetadata(String),

    #[error("weights metadata `{key}` is {found:?}, expected {expected:?}")]
    BadMetadata {
        key: String,
        expected: String,
        found: String,
    },

    #[error(
        "weights metadata has no `digest` entry: the file was not written by python/stpotr/train/export.py \
         (if its content is trusted, seal it: `python -m stpotr.train.export seal FILE`)"
    )]
    MissingDigest,

    #[error(
        "weights digest {found} does not match the content's {computed}: the file was changed \
         after export"
    )]
    DigestMismatch { found: String, computed: String },

    #[error("invalid model config: {0}")]
    Config(String),

    #[error("invalid normalisation stats: {0}")]
    Stats(String),

    #[error("invalid spread: {0}")]
    Spread(String),

    #[error("tensor `{name}` is missing from the weights file (expected shape {expected:?})")]
    MissingTensor { name: String, expected: Vec<usize> },

    #[error(
        "tensor `{name}` (shape {shape:?}) is in the weights file but not expected by the config"
    )]
    UnexpectedTensor { name: String, shape: Vec<usize> },

    #[error("tensor `{name}` has dtype {found}, expected F32")]
    TensorDtype { name: String, found: String },

    #[error("tensor `{name}` has shape {found:?}, expected {expected:?}")]
    TensorShape {
        name: String,
        expected: Vec<usize>,
        found: Vec<usize>,
    },

    #[error("tensor `{name}` contains a NaN or infinite value at flat index {index}")]
    NonFiniteTensor { name: String, index: usize },

    #[error("tensor `{name}` has {value:e} at flat index {index}, expected a value {rule}")]
    TensorValue {
        name: String,
        index: usize,
        value: f64,
        rule: String,
    },

    #[error("a weight ({value:e}) is beyond the range of {precision}: load at another precision")]
    Precision { precision: &'static str, value: f32 },

    /// The environment asks for a kernel path that does not exist (`STPOTR_KERNELS`).
    #[error("{0}")]
    Kernels(String),

    /// A bad argument to `predict` / `predict_into` (the weights are fine).
    #[error(transparent)]
    Input(#[from] InputError),
}

/// What is wrong with the arguments of a prediction.
#[derive(thiserror::Error, Debug, Clone, PartialEq)]
pub enum InputError {
    #[error("batch must be at least 1")]
    EmptyBatch,

    #[error("threads must be at least 1")]
    ZeroThreads,

    /// `buffer`: "history" or "output buffer".
    #[error(
        "{buffer} has {found} values, expected {expected} (batch {batch} x {frames} frames x 17 joints x 3)"
    )]
    Length {
        buffer: &'static str,
        found: usize,
        expected: usize,
        batch: usize,
        frames: usize,
    },

    #[error(
        "history contains NaN or infinite values at batch {batch}, frame {frame}, joint {joint}"
    )]
    NonFiniteHistory {
        batch: usize,
        frame: usize,
        joint: usize,
    },

    #[error(
        "history value {value:e} at batch {batch}, frame {frame}, joint {joint} is beyond +-{limit:e} m"
    )]
    HistoryRange {
        batch: usize,
        frame: usize,
        joint: usize,
        value: f64,
        limit: f64,
    },

    #[error(
        "the prediction for batch {batch} is not finite: its history is far outside any motion the \
         model knows (joints metres from the hip, or kilometres per frame)"
    )]
    NonFinitePrediction { batch: usize },

    /// The hip moves farther than [`crate::skeleton::MAX_HIP_SPEED`] allows in the time predicted.
    #[error(
        "the prediction for batch {batch} puts the hip {} m from its last observed position at \
         output frame {frame}, farther than a person can move in that time ({limit:.2} m at {} \
         m/s): its history is far outside any motion the model knows, or the weights are corrupt",
        metres(*distance),
        crate::skeleton::MAX_HIP_SPEED
    )]
    ImplausiblePrediction {
        batch: usize,
        frame: usize,
        distance: f64,
        limit: f64,
    },
}

/// A distance as a person reads it: 12.34, 2.45e15.
fn metres(v: f64) -> String {
    if v.abs() < 1e6 {
        format!("{v:.2}")
    } else {
        format!("{v:.2e}")
    }
}
