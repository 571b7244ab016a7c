//! Arguments and results shared by the bindings: integers, array-likes, float reprs, getters.

use numpy::{PyReadonlyArrayDyn, PyUntypedArrayMethods};
use pyo3::exceptions::{PyMemoryError, PyValueError};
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

/// A frozen Python class over a `Copy` core config whose fields are listed once, here: a
/// constructor whose defaults are the core's `DEFAULT` (checked by its `check`, errors through
/// `$err`), a getter per field, `as_dict`, pickling, and a repr in Python's style.
macro_rules! config_class {
    (
        $(#[doc = $cdoc:literal])*
        $py:ident = $name:literal over $inner:ty, errors $err:path {
            $( $(#[doc = $doc:literal])* $field:ident : $t:ty ),* $(,)?
        }
    ) => {
        $(#[doc = $cdoc])*
        #[pyclass(module = "stpotr._core", name = $name, frozen, eq)]
        #[derive(Clone, Copy, PartialEq)]
        pub struct $py {
            inner: $inner,
        }

        impl From<$inner> for $py {
            fn from(inner: $inner) -> Self {
                Self { inner }
            }
        }

        #[pymethods]
        impl $py {
            #[new]
            #[pyo3(signature = ($($field = <$t as $crate::python::args::Field>::arg(<$inner>::DEFAULT.$field)),*))]
            #[allow(clippy::too_many_arguments)]
            fn new($($field: <$t as $crate::python::args::Field>::Arg),*) -> PyResult<Self> {
                // Starts from DEFAULT only for the syntax: the list names every field.
                let mut inner = <$inner>::DEFAULT;
                $(inner.$field = <$t as $crate::python::args::Field>::take(stringify!($field), $field)?;)*
                inner.check().map_err($err)?;
                Ok(Self { inner })
            }

            $(
                $(#[doc = $doc])*
                #[getter]
                fn $field(&self) -> $t {
                    self.inner.$field
                }
            )*

            /// The fields by name, in order.
            fn as_dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, pyo3::types::PyDict>> {
                let d = pyo3::types::PyDict::new(py);
                $(d.set_item(stringify!($field), self.inner.$field)?;)*
                Ok(d)
            }

            fn __reduce__<'py>(
                slf: &Bound<'py, Self>,
            ) -> PyResult<(Bound<'py, PyAny>, Bound<'py, pyo3::types::PyTuple>)> {
                let (py, c) = (slf.py(), slf.get().inner);
                let values = [$(c.$field.into_pyobject(py)?.to_owned().into_any()),*];
                Ok((slf.get_type().into_any(), pyo3::types::PyTuple::new(py, values)?))
            }

            pub(crate) fn __repr__(&self, py: Python<'_>) -> String {
                let c = &self.inner;
                let parts = [$(format!("{}={}", stringify!($field), $crate::python::args::Field::repr(&c.$field, py))),*];
                format!("{}({})", $name, parts.join(", "))
            }
        }
    };
}

/// A config field's Python side: the argument type, its conversion and its repr.
pub(super) trait Field: Copy {
    type Arg;
    fn arg(self) -> Self::Arg;
    fn take(name: &str, arg: Self::Arg) -> PyResult<Self>;
    fn repr(&self, py: Python<'_>) -> String;
}

/// Fields that cross as themselves, with their repr.
macro_rules! plain_field {
    ($($t:ty => $repr:expr),*) => {$(
        impl Field for $t {
            type Arg = $t;
            fn arg(self) -> $t {
                self
            }
            fn take(_: &str, arg: $t) -> PyResult<$t> {
                Ok(arg)
            }
            fn repr(&self, py: Python<'_>) -> String {
                ($repr)(*self, py)
            }
        }
    )*};
}

plain_field!(
    f64 => |v: f64, py| fmt(py, v),
    bool => |v: bool, _| (if v { "True" } else { "False" }).to_string()
);

/// Counts arrive as Python ints (a ValueError below zero).
impl Field for usize {
    type Arg = Int;
    fn arg(self) -> Int {
        Int(self as i64)
    }
    fn take(name: &str, arg: Int) -> PyResult<usize> {
        count(name, arg.0)
    }
    fn repr(&self, _: Python<'_>) -> String {
        self.to_string()
    }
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
    f64_array(obj, what, Dtypes::Real)
}

/// Which dtypes [`f64_array`] takes.
#[derive(Clone, Copy, PartialEq)]
pub(super) enum Dtypes {
    /// Any real one (float, signed or unsigned int); else a ValueError, and an input numpy cannot
    /// make an array of is a ValueError naming `what`.
    Real,
    /// float32 or float64 only (either byte order); else a TypeError; numpy's own error for an
    /// input it cannot make an array of (the model's history, as `Predictor.predict` had it).
    Float,
}

/// `obj` as a contiguous float64 array, when its dtype is one `dtypes` takes.
pub(super) fn f64_array<'py>(
    obj: &Bound<'py, PyAny>,
    what: &str,
    dtypes: Dtypes,
) -> PyResult<PyReadonlyArrayDyn<'py, f64>> {
    if let Ok(a) = obj.extract::<PyReadonlyArrayDyn<'py, f64>>() {
        return Ok(a);
    }
    let py = obj.py();
    let np = py.import("numpy")?;
    let raw = np
        .call_method1("asarray", (obj,))
        .map_err(|e| match dtypes {
            Dtypes::Real => PyValueError::new_err(format!(
                "{what} must be a numeric array of shape (T, 17, 3) or (17, 3): {}",
                e.value(py)
            )),
            Dtypes::Float => e,
        })?;
    let dtype = raw.getattr("dtype")?;
    let kind: String = dtype.getattr("kind")?.extract()?;
    let size: usize = dtype.getattr("itemsize")?.extract()?;
    match dtypes {
        Dtypes::Real if !matches!(kind.as_str(), "f" | "i" | "u") => {
            return Err(PyValueError::new_err(format!(
                "{what} must be a real numeric array, got dtype {}",
                dtype.str()?
            )));
        }
        Dtypes::Float if kind != "f" || !(size == 4 || size == 8) => {
            return Err(pyo3::exceptions::PyTypeError::new_err(format!(
                "{what} must be float32 or float64, got dtype {}",
                dtype.str()?
            )));
        }
        _ => {}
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

/// An empty vector with room for `n` values, or Python's `MemoryError`: an allocation sized by
/// the caller's input must not abort the process when the system refuses it.
pub(super) fn try_vec<T>(n: usize, what: &str) -> PyResult<Vec<T>> {
    let mut v = Vec::new();
    v.try_reserve_exact(n).map_err(|_| {
        PyMemoryError::new_err(format!(
            "cannot allocate {what}: {n} values of {} bytes",
            std::mem::size_of::<T>()
        ))
    })?;
    Ok(v)
}

/// The values of an array of any layout and byte order, in C order, as an owned copy (allocated
/// fallibly): the computation that follows (without the GIL) reads memory no other thread can
/// change.
pub(super) fn owned<D: numpy::ndarray::Dimension>(
    array: &numpy::PyReadonlyArray<'_, f64, D>,
) -> PyResult<Vec<f64>> {
    let mut v = try_vec(array.len(), "a copy of the input")?;
    v.extend(array.as_array().iter().copied());
    Ok(v)
}

/// A time in seconds: any real Python number (int, float, numpy scalar) that is a finite
/// float64; a string, a bool or an int beyond float64 is a ValueError naming `t` (never a
/// TypeError or an OverflowError, so callers catching ValueError see every bad stamp).
pub(super) struct Seconds(pub(super) f64);

impl<'a, 'py> FromPyObject<'a, 'py> for Seconds {
    type Error = PyErr;

    fn extract(obj: pyo3::Borrowed<'a, 'py, PyAny>) -> PyResult<Self> {
        let shown = || {
            let r = obj
                .repr()
                .map(|r| r.to_string())
                .unwrap_or_else(|_| "?".into());
            match r.char_indices().nth(40) {
                Some((i, _)) => format!("{}...", &r[..i]),
                None => r,
            }
        };
        if obj.is_instance_of::<pyo3::types::PyBool>() {
            return Err(PyValueError::new_err(format!(
                "t must be a real number of seconds, got {}",
                shown()
            )));
        }
        match obj.extract::<f64>() {
            Ok(t) => Ok(Seconds(t)),
            Err(e) if e.is_instance_of::<pyo3::exceptions::PyOverflowError>(obj.py()) => Err(
                PyValueError::new_err(format!("t = {} s is beyond float64's range", shown())),
            ),
            Err(_) => Err(PyValueError::new_err(format!(
                "t must be a real number of seconds, got {}",
                shown()
            ))),
        }
    }
}
