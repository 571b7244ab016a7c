//! The PyO3 bindings: the only file that knows Python. `stpotr._core` is wrapped by
//! `python/stpotr/predictor.py`, which does the user-facing shape and dtype checks.

use std::collections::BTreeMap;
use std::path::PathBuf;

use numpy::{PyArray, PyArrayDyn, PyArrayMethods, PyReadonlyArrayDyn, PyUntypedArrayMethods};
use pyo3::create_exception;
use pyo3::exceptions::{PyFileNotFoundError, PyOSError, PyValueError};
use pyo3::prelude::*;

use crate::{Error, Model};

create_exception!(
    _core,
    WeightsError,
    PyValueError,
    "The weights file is not a valid stpotr model (truncated, corrupt, or not matching its config)."
);

fn to_py(err: Error) -> PyErr {
    let msg = err.to_string();
    match &err {
        Error::Io { source, .. } if source.kind() == std::io::ErrorKind::NotFound => {
            PyFileNotFoundError::new_err(msg)
        }
        Error::Io { .. } => PyOSError::new_err(msg),
        Error::Input(_) => PyValueError::new_err(msg),
        _ => WeightsError::new_err(msg),
    }
}

/// A loaded model: immutable, shareable between threads.
#[pyclass(module = "stpotr._core", name = "Model", frozen)]
struct PyModel {
    inner: Model,
    threads: usize,
}

fn check_threads(threads: usize) -> PyResult<usize> {
    if threads == 0 {
        return Err(PyValueError::new_err("threads must be at least 1"));
    }
    Ok(threads)
}

#[pymethods]
impl PyModel {
    /// Load a `.safetensors` weights file.
    #[staticmethod]
    #[pyo3(signature = (path, threads = 1))]
    fn load(py: Python<'_>, path: PathBuf, threads: usize) -> PyResult<Self> {
        let threads = check_threads(threads)?;
        let inner = py.detach(|| Model::load(&path)).map_err(to_py)?;
        Ok(Self { inner, threads })
    }

    /// Load a model from the bytes of a `.safetensors` file.
    #[staticmethod]
    #[pyo3(signature = (data, threads = 1))]
    fn from_bytes(py: Python<'_>, data: &[u8], threads: usize) -> PyResult<Self> {
        let threads = check_threads(threads)?;
        let inner = py.detach(|| Model::from_bytes(data)).map_err(to_py)?;
        Ok(Self { inner, threads })
    }

    #[getter]
    fn threads(&self) -> usize {
        self.threads
    }

    #[getter]
    fn n_in(&self) -> usize {
        self.inner.config().n_in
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

    /// World-frame history `(B, n_in, 17, 3)` float64, C-contiguous -> predicted joints
    /// `(B, n_out, 17, 3)`. The GIL is released while Rust computes.
    fn predict<'py>(
        &self,
        py: Python<'py>,
        history: PyReadonlyArrayDyn<'py, f64>,
    ) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        let cfg = self.inner.config();
        let shape = history.shape();
        if shape.len() != 4
            || shape[1] != cfg.n_in
            || shape[2] != 17
            || shape[3] != 3
            || shape[0] == 0
        {
            return Err(PyValueError::new_err(format!(
                "history must have shape (B, {}, 17, 3) with B >= 1, got {:?}",
                cfg.n_in, shape
            )));
        }
        let batch = shape[0];
        let input = history
            .as_slice()
            .map_err(|_| PyValueError::new_err("history must be C-contiguous"))?;
        let out = PyArray::<f64, _>::zeros(py, vec![batch, cfg.n_out, 17, 3], false);
        {
            let mut rw = out.readwrite();
            let slice = rw
                .as_slice_mut()
                .map_err(|_| PyValueError::new_err("internal: output not contiguous"))?;
            let threads = self.threads;
            py.detach(|| self.inner.predict_into(input, batch, threads, slice))
                .map_err(to_py)?;
        }
        Ok(out)
    }

    fn __repr__(&self) -> String {
        let cfg = self.inner.config();
        format!("Model(name={:?}, threads={})", cfg.name, self.threads)
    }
}

#[pymodule]
#[pyo3(name = "_core")]
fn core_module(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyModel>()?;
    m.add("WeightsError", m.py().get_type::<WeightsError>())?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
