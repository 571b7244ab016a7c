//! The PyO3 bindings: the only module that knows Python (`follow/`: the follow-ahead types, a
//! file per `src/follow` module; `tracker.rs`: the streaming front end; `args.rs`: what they
//! share). `stpotr._core` is wrapped by `python/stpotr/predictor.py`; `Model.predict` checks
//! Python's input, once.

use std::collections::BTreeMap;
use std::path::PathBuf;

use numpy::{PyArray, PyArray1, PyArrayDyn, PyArrayMethods, PyUntypedArrayMethods};
use pyo3::create_exception;
use pyo3::exceptions::{PyFileNotFoundError, PyIsADirectoryError, PyOSError, PyValueError};
use pyo3::prelude::*;

use crate::skeleton::N_JOINTS;
use crate::{Error, Model};

create_exception!(
    _core,
    WeightsError,
    PyValueError,
    "The weights file is not a valid stpotr model (truncated, corrupt, or not matching its config)."
);

create_exception!(
    _core,
    FrameRefused,
    PyValueError,
    "A tracker refused a frame it cannot use (the hip lost, too many joints missing, coordinates out of range); the buffer is as it was."
);

/// An input error of a slice of the batch, renumbered to the whole batch.
fn offset_batch(err: Error, offset: usize) -> Error {
    use crate::InputError as E;
    match err {
        Error::Input(E::NonFiniteHistory {
            batch,
            frame,
            joint,
        }) => E::NonFiniteHistory {
            batch: batch + offset,
            frame,
            joint,
        }
        .into(),
        Error::Input(E::HistoryRange {
            batch,
            frame,
            joint,
            value,
            limit,
        }) => E::HistoryRange {
            batch: batch + offset,
            frame,
            joint,
            value,
            limit,
        }
        .into(),
        Error::Input(E::NonFinitePrediction { batch }) => E::NonFinitePrediction {
            batch: batch + offset,
        }
        .into(),
        Error::Input(E::ImplausiblePrediction {
            batch,
            frame,
            distance,
            limit,
        }) => E::ImplausiblePrediction {
            batch: batch + offset,
            frame,
            distance,
            limit,
        }
        .into(),
        other => other,
    }
}

fn to_py(err: Error) -> PyErr {
    let msg = err.to_string();
    match &err {
        Error::Io { source, .. } if source.kind() == std::io::ErrorKind::NotFound => {
            PyFileNotFoundError::new_err(msg)
        }
        Error::Io { .. } => PyOSError::new_err(msg),
        Error::NotAFile {
            what: "a directory",
            ..
        } => PyIsADirectoryError::new_err(msg),
        Error::NotAFile { .. } => PyOSError::new_err(msg),
        Error::Input(_) | Error::Kernels(_) => PyValueError::new_err(msg),
        _ => WeightsError::new_err(msg),
    }
}

/// A loaded model: immutable, shareable between threads.
#[pyclass(module = "stpotr._core", name = "Model", frozen)]
struct PyModel {
    inner: Model,
    threads: usize,
}

/// A thread count in 1..=MAX_THREADS; anything else (0, negative, 2**64, not an int) is a
/// ValueError naming the range, never an OverflowError.
struct Threads(usize);

impl<'a, 'py> FromPyObject<'a, 'py> for Threads {
    type Error = PyErr;

    fn extract(obj: pyo3::Borrowed<'a, 'py, PyAny>) -> PyResult<Self> {
        let max = crate::pool::MAX_THREADS;
        let is_bool = obj.is_instance_of::<pyo3::types::PyBool>();
        match obj.extract::<i64>() {
            Ok(n) if !is_bool && (1..=max as i64).contains(&n) => Ok(Threads(n as usize)),
            _ => Err(PyValueError::new_err(format!(
                "threads must be an integer from 1 to {max}, got {}",
                obj.repr()
                    .map(|r| r.to_string())
                    .unwrap_or_else(|_| "?".into())
            ))),
        }
    }
}

/// Predictions of at most this many samples run between checks for Ctrl-C (a huge batch stays
/// interruptible; results do not depend on it).
const INTERRUPT_SAMPLES: usize = 1024;

fn precision_arg(name: &str) -> PyResult<crate::Precision> {
    crate::Precision::from_name(name).ok_or_else(|| {
        let names: Vec<String> = crate::Precision::ALL
            .iter()
            .map(|p| format!("'{}'", p.name()))
            .collect();
        PyValueError::new_err(format!(
            "precision must be one of {}, got {name:?}",
            names.join(", ")
        ))
    })
}

/// A shape as Python writes a tuple: `(5, 17, 3)`, `(3,)`, `()`.
fn py_shape(shape: &[usize]) -> String {
    match shape {
        [n] => format!("({n},)"),
        _ => {
            let dims: Vec<String> = shape.iter().map(|d| d.to_string()).collect();
            format!("({})", dims.join(", "))
        }
    }
}

/// The hip's covariance, each joint's spread and the facing's, as Python arrays.
type SpreadArrays<'py> = (
    Bound<'py, PyArrayDyn<f64>>,
    Bound<'py, PyArrayDyn<f64>>,
    Bound<'py, PyArrayDyn<f64>>,
);

/// A history argument, checked: its values, how many samples, and whether it was one sample.
struct Histories {
    values: Vec<f64>,
    batch: usize,
    single: bool,
}

/// `out` (samples x frames) as arrays of shape `lead` + (2, 2), `lead` + (17,) and `lead`.
fn spread_arrays<'py>(
    py: Python<'py>,
    out: &[crate::spread::FrameSpread],
    lead: &[usize],
) -> PyResult<SpreadArrays<'py>> {
    let shaped = |values: Vec<f64>, tail: &[usize]| {
        let dims: Vec<usize> = lead.iter().chain(tail).copied().collect();
        PyArray::from_vec(py, values)
            .reshape(dims)
            .map_err(|e| PyValueError::new_err(format!("internal: {e}")))
    };
    let cov = out
        .iter()
        .flat_map(|s| s.hip_cov.into_iter().flatten())
        .collect();
    let joints = out.iter().flat_map(|s| s.joints).collect();
    let facing = out.iter().map(|s| s.facing).collect();
    Ok((
        shaped(cov, &[2, 2])?,
        shaped(joints, &[N_JOINTS])?,
        shaped(facing, &[])?,
    ))
}

impl PyModel {
    /// The one place Python's history is checked for shape and dtype (its values: the core).
    fn histories(&self, history: &Bound<'_, PyAny>) -> PyResult<Histories> {
        let n_in = self.inner.history_frames();
        let history = args::f64_array(history, "history", args::Dtypes::Float)?;
        let shape = history.shape();
        let single = shape.len() == 3;
        let frame_ok = shape.len() >= 3 && shape[shape.len() - 3..] == [n_in, N_JOINTS, 3];
        if !frame_ok || shape.len() > 4 || history.len() == 0 {
            return Err(PyValueError::new_err(format!(
                "history must have shape ({n}, 17, 3) or (B, {n}, 17, 3), got {}",
                py_shape(shape),
                n = n_in,
            )));
        }
        let batch = if single { 1 } else { shape[0] };
        let values = args::owned(&history)?;
        Ok(Histories {
            values,
            batch,
            single,
        })
    }

    /// The leading dimensions of an output: `(n_out,)` or `(B, n_out)`.
    fn lead(&self, h: &Histories) -> Vec<usize> {
        let n_out = self.inner.n_out();
        if h.single {
            vec![n_out]
        } else {
            vec![h.batch, n_out]
        }
    }

    fn joints_of<'py>(
        &self,
        py: Python<'py>,
        h: &Histories,
    ) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        let (n_in, n_out) = (self.inner.history_frames(), self.inner.n_out());
        let (sample_in, sample_out) = (n_in * N_JOINTS * 3, n_out * N_JOINTS * 3);
        let mut result = args::try_vec(h.batch.saturating_mul(sample_out), "the predictions")?;
        result.resize(h.batch * sample_out, 0.0);
        let threads = self.threads;
        for (k, (hs, os)) in h
            .values
            .chunks(INTERRUPT_SAMPLES * sample_in)
            .zip(result.chunks_mut(INTERRUPT_SAMPLES * sample_out))
            .enumerate()
        {
            let n = hs.len() / sample_in;
            py.detach(|| self.inner.predict_into(hs, n, threads, os))
                .map_err(|e| to_py(offset_batch(e, k * INTERRUPT_SAMPLES)))?;
            py.check_signals()?;
        }
        let shape: Vec<usize> = self.lead(h).into_iter().chain([N_JOINTS, 3]).collect();
        PyArray::from_vec(py, result)
            .reshape(shape)
            .map_err(|e| PyValueError::new_err(format!("internal: {e}")))
    }

    fn spread_of<'py>(&self, py: Python<'py>, h: &Histories) -> PyResult<SpreadArrays<'py>> {
        let frames = h.batch.saturating_mul(self.inner.n_out());
        let mut out = args::try_vec(frames, "the spreads")?;
        out.resize(frames, crate::spread::FrameSpread::ZERO);
        py.detach(|| self.inner.predict_spread_into(&h.values, h.batch, &mut out))
            .map_err(to_py)?;
        spread_arrays(py, &out, &self.lead(h))
    }
}

#[pymethods]
impl PyModel {
    /// Load a `.safetensors` weights file, its weight matrices stored at `precision` (`"f32"`,
    /// `"bf16"`, `"f16"` or `"int8"`).
    #[staticmethod]
    #[pyo3(signature = (path, threads = Threads(1), precision = "f32"))]
    fn load(py: Python<'_>, path: PathBuf, threads: Threads, precision: &str) -> PyResult<Self> {
        let (threads, precision) = (threads.0, precision_arg(precision)?);
        let inner = py
            .detach(|| Model::load_with(&path, precision))
            .map_err(to_py)?;
        Ok(Self { inner, threads })
    }

    /// Load a model from the bytes of a `.safetensors` file (see `load`).
    #[staticmethod]
    #[pyo3(signature = (data, threads = Threads(1), precision = "f32"))]
    fn from_bytes(
        py: Python<'_>,
        data: &[u8],
        threads: Threads,
        precision: &str,
    ) -> PyResult<Self> {
        let (threads, precision) = (threads.0, precision_arg(precision)?);
        let inner = py
            .detach(|| Model::from_bytes_with(data, precision))
            .map_err(to_py)?;
        Ok(Self { inner, threads })
    }

    /// How the weight matrices are stored: `"f32"`, `"bf16"`, `"f16"` or `"int8"`.
    #[getter]
    fn precision(&self) -> &'static str {
        self.inner.precision().name()
    }

    #[getter]
    fn threads(&self) -> usize {
        self.threads
    }

    /// Observed frames a prediction reads (the config's `history`, else its `n_in`).
    #[getter]
    fn history_frames(&self) -> usize {
        self.inner.history_frames()
    }

    #[getter]
    fn n_out(&self) -> usize {
        self.inner.config().n_out
    }

    /// The config as the Rust core parsed it, serialised back to JSON (round-trip tests).
    #[getter]
    fn config_json(&self) -> String {
        self.inner.config().to_json()
    }

    /// The raw metadata strings of the weights file (format, config, stats, training).
    #[getter]
    fn metadata(&self) -> BTreeMap<String, String> {
        self.inner.metadata().clone()
    }

    /// World-frame history `(n_in, 17, 3)` or `(B, n_in, 17, 3)`, float32 or float64 (any
    /// layout: it is copied) -> predicted joints `(n_out, 17, 3)` or `(B, n_out, 17, 3)`. The GIL
    /// is released while Rust computes, and taken back every INTERRUPT_SAMPLES samples to check
    /// for Ctrl-C.
    fn predict<'py>(
        &self,
        py: Python<'py>,
        history: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        let h = self.histories(history)?;
        self.joints_of(py, &h)
    }

    /// Whether the file carries a spread model (`predict_spread`).
    #[getter]
    fn has_spread(&self) -> bool {
        self.inner.spread().is_some()
    }

    /// The spread of each predicted frame of `history` (as `predict` takes it): the hip's
    /// ground covariance `(..., n_out, 2, 2)` m^2, each joint's spread `(..., n_out, 17)` m and the
    /// facing's `(..., n_out)` rad. ValueError where the file carries none.
    fn predict_spread<'py>(
        &self,
        py: Python<'py>,
        history: &Bound<'py, PyAny>,
    ) -> PyResult<SpreadArrays<'py>> {
        let h = self.histories(history)?;
        self.spread_of(py, &h)
    }

    /// `predict` and `predict_spread` in one call: the history read and checked once.
    fn predict_with_spread<'py>(
        &self,
        py: Python<'py>,
        history: &Bound<'py, PyAny>,
    ) -> PyResult<(Bound<'py, PyArrayDyn<f64>>, SpreadArrays<'py>)> {
        let h = self.histories(history)?;
        Ok((self.joints_of(py, &h)?, self.spread_of(py, &h)?))
    }

    /// Per predicted frame, the radius (in units of the reported spread) of the calibrated
    /// region holding `level` of the calibration windows: `what` is `"hip"` (the Mahalanobis
    /// distance under `hip_cov`), `"joints"` or `"facing"` (the error over its spread).
    fn spread_radius<'py>(
        &self,
        py: Python<'py>,
        what: &str,
        level: f64,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        use crate::spread::Region;
        let Some(spread) = self.inner.spread() else {
            return Err(PyValueError::new_err("this weights file carries no spread"));
        };
        let region = match what {
            "hip" => Region::Hip,
            "joints" => Region::Joints,
            "facing" => Region::Facing,
            _ => {
                return Err(PyValueError::new_err(format!(
                    "what must be 'hip', 'joints' or 'facing', got {what:?}"
                )))
            }
        };
        let radius = spread.radius(region, level).ok_or_else(|| {
            PyValueError::new_err(format!(
                "level must be one of the calibrated levels {:?}, got {level}",
                spread.levels()
            ))
        })?;
        Ok(PyArray1::from_vec(py, radius))
    }

    fn __repr__(&self) -> String {
        let cfg = self.inner.config();
        format!("Model(name={:?}, threads={})", cfg.name, self.threads)
    }
}

#[macro_use]
mod args;
mod follow;
mod tracker;

/// The instruction set the weight products run on: `avx512f`, `avx2+fma` or `portable` (the
/// one `STPOTR_KERNELS` names if this CPU has it, else the fastest it has; fixed for the
/// process). A name `STPOTR_KERNELS` does not know is a ValueError.
#[pyfunction]
fn kernels() -> PyResult<&'static str> {
    crate::kernels::requested().map_err(PyValueError::new_err)?;
    Ok(crate::kernels::isa().name())
}

#[pymodule]
#[pyo3(name = "_core")]
fn core_module(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyModel>()?;
    m.add_function(wrap_pyfunction!(kernels, m)?)?;
    m.add("WeightsError", m.py().get_type::<WeightsError>())?;
    m.add("FrameRefused", m.py().get_type::<FrameRefused>())?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add("MAX_THREADS", crate::pool::MAX_THREADS)?;
    m.add("MAX_COORDINATE", crate::MAX_COORDINATE)?;
    m.add("MAX_HIP_SPEED", crate::MAX_HIP_SPEED)?;
    follow::add(m)?;
    tracker::add(m)?;
    Ok(())
}
