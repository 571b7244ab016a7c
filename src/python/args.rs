//! Arguments and results shared by the bindings: integers, array-likes, float reprs, getters.

use numpy::PyReadonlyArrayDyn;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyFloat};

/// Read-only Python properties over fields of a wrapped core value, one line each: `name: type =
/// path.to.field` (a second `#[pymethods]` block of the class: pyo3's `multiple-pymethods`).
macro_rules! getters {
    ($ty:ty { $( $(#[doc = $doc:literal])* $name:ident : $t:ty = $($path:ident).+ ),* $(,)? }) => {
        #[pymethods]
        impl $ty {
            $(
                $(#[doc = $doc])*
                #[getter]
                fn $name(&self) -> $t {
                    self.$($path).+
                }
            )*
        }
    };
}

/// Python's `repr` of a float (`1.0`, `1e-05`), so reprs read as Python's dataclasses did.
pub(super) fn fmt(py: Python<'_>, v: f64) -> String {
    PyFloat::new(py, v)
        .repr()
        .map(|s| s.to_string())
        .unwrap_or_else(|_| format!("{v:?}"))
}

/// `Name(field=value, ...)` with Python's float reprs.
pub(super) fn repr(py: Python<'_>, name: &str, fields: &[(&str, f64)]) -> String {
    let body: Vec<String> = fields
        .iter()
        .map(|(k, v)| format!("{k}={}", fmt(py, *v)))
        .collect();
    format!("{name}({})", body.join(", "))
}

/// An integer argument: a Python int (not a bool: TypeError, named by PyO3) within i64, else a
/// ValueError naming the value (rather than OverflowError).
#[derive(Clone, Copy)]
pub(super) struct Int(pub(super) i64);

impl<'a, 'py> FromPyObject<'a, 'py> for Int {
    type Error = PyErr;

    fn extract(obj: pyo3::Borrowed<'a, 'py, PyAny>) -> PyResult<Self> {
        if obj.is_instance_of::<pyo3::types::PyBool>() {
            return Err(pyo3::exceptions::PyTypeError::new_err(
                "expected an int, got a bool",
            ));
        }
        match obj.extract::<i64>() {
            Ok(n) => Ok(Int(n)),
            Err(e) if e.is_instance_of::<pyo3::exceptions::PyOverflowError>(obj.py()) => {
                Err(PyValueError::new_err(format!(
                    "integer {} is out of range (at most 2**63 - 1 in size)",
                    obj.repr()
                        .map(|r| r.to_string())
                        .unwrap_or_else(|_| "?".into())
                )))
            }
            Err(e) => Err(e),
        }
    }
}

/// Any real array-like (list, tuple, array of any real dtype) as a float64 array; the callers
/// check shapes and values. Complex, bool and object arrays are refused: they are not coordinates.
pub(super) fn real_array<'py>(
    obj: &Bound<'py, PyAny>,
    what: &str,
) -> PyResult<PyReadonlyArrayDyn<'py, f64>> {
    if let Ok(a) = obj.extract::<PyReadonlyArrayDyn<'py, f64>>() {
        return Ok(a);
    }
    let py = obj.py();
    let np = py.import("numpy")?;
    let raw = np.call_method1("asarray", (obj,)).map_err(|e| {
        PyValueError::new_err(format!(
            "{what} must be a numeric array of shape (T, 17, 3) or (17, 3): {}",
            e.value(py)
        ))
    })?;
    let dtype = raw.getattr("dtype")?;
    let kind: String = dtype.getattr("kind")?.extract()?;
    if !matches!(kind.as_str(), "f" | "i" | "u") {
        return Err(PyValueError::new_err(format!(
            "{what} must be a real numeric array, got dtype {}",
            dtype.str()?
        )));
    }
    let kwargs = PyDict::new(py);
    kwargs.set_item("dtype", np.getattr("float64")?)?;
    Ok(np
        .call_method("ascontiguousarray", (raw,), Some(&kwargs))?
        .extract()?)
}

pub(super) fn count(what: &str, n: i64) -> PyResult<usize> {
    usize::try_from(n).map_err(|_| PyValueError::new_err(format!("{what} must be >= 0, got {n}")))
}
