//! `stpotr._core.Tracker`: the streaming front end (`src/tracker.rs`) for Python. Wrapped by
//! `python/stpotr/tracker.py`, which adds the model.

use std::sync::Mutex;

use numpy::{PyArray1, PyArray3, PyArrayMethods, PyUntypedArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

use super::args::{count, fmt, real_array, Int, Seconds};
use crate::skeleton::N_JOINTS;
use crate::tracker::{self, TrackError, FRAME};

pub(super) fn track_err(err: TrackError) -> PyErr {
    match err {
        TrackError::HipMissing { .. }
        | TrackError::TooManyMissing { .. }
        | TrackError::OutOfRange { .. } => super::FrameRefused::new_err(err.to_string()),
        _ => PyValueError::new_err(err.to_string()),
    }
}

const DEFAULT: tracker::TrackerConfig = tracker::TrackerConfig::DEFAULT;

config_class!(
    /// How the tracker treats gaps and missing joints (see `Tracker`).
    PyTrackerConfig = "TrackerConfig" over tracker::TrackerConfig, errors track_err {
        /// s: a longer pause between two pushed frames restarts the buffer.
        max_gap: f64,
        /// Joints with a confidence below this are missing.
        min_confidence: f64,
        /// A frame with more missing joints (the hip not counted) is refused.
        max_missing: usize,
        /// s: a missing joint seen this recently keeps its last offset to the hip.
        hold: f64,
    }
);

/// What one accepted frame did: whether a gap restarted the buffer, how many joints were filled.
#[pyclass(module = "stpotr._core", name = "Pushed", frozen, eq)]
#[derive(Clone, Copy, PartialEq)]
pub struct PyPushed {
    #[pyo3(get)]
    restarted: bool,
    #[pyo3(get)]
    filled: usize,
}

#[pymethods]
impl PyPushed {
    fn __repr__(&self) -> String {
        let r = if self.restarted { "True" } else { "False" };
        format!("Pushed(restarted={r}, filled={})", self.filled)
    }
}

/// Frames at any rate in, the model's history out (see `src/tracker.rs`). Shareable between
/// threads (calls take turns).
#[pyclass(module = "stpotr._core", name = "Tracker", frozen, subclass)]
pub struct PyTracker {
    inner: Mutex<tracker::Tracker>,
}

impl PyTracker {
    /// Held only around pure-Rust work: a thread waiting here holds the GIL, so the holder must
    /// not need it.
    pub(super) fn lock(&self) -> std::sync::MutexGuard<'_, tracker::Tracker> {
        // No code path panics while holding the lock; a poisoned one still holds a valid state.
        self.inner.lock().unwrap_or_else(|e| e.into_inner())
    }
}

/// A real array-like of one of `shapes` (`shown` in the error) as `N` float64 values.
fn fixed<const N: usize>(
    obj: &Bound<'_, PyAny>,
    what: &str,
    shapes: &[&[usize]],
    shown: &str,
) -> PyResult<[f64; N]> {
    let a = real_array(obj, what)?;
    if !shapes.contains(&a.shape()) {
        return Err(PyValueError::new_err(format!(
            "{what} must have shape {shown}, got {:?}",
            a.shape()
        )));
    }
    let mut out = [0.0; N];
    for (d, v) in out.iter_mut().zip(a.as_array().iter()) {
        *d = *v;
    }
    Ok(out)
}

#[pymethods]
impl PyTracker {
    #[new]
    #[pyo3(signature = (history_frames, dt = crate::skeleton::DT, config = None))]
    fn new(history_frames: Int, dt: f64, config: Option<PyTrackerConfig>) -> PyResult<Self> {
        let config = config.map_or(DEFAULT, |c| c.inner);
        let inner = tracker::Tracker::new(count("history_frames", history_frames.0)?, dt, config)
            .map_err(track_err)?;
        Ok(Self {
            inner: Mutex::new(inner),
        })
    }

    /// Add the frame seen at `t` seconds (any clock; times must increase): `joints` (17, 3),
    /// NaN where a joint is missing; `confidence` (17,) optional.
    #[pyo3(signature = (t, joints, confidence = None))]
    fn push(
        &self,
        t: Seconds,
        joints: &Bound<'_, PyAny>,
        confidence: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<PyPushed> {
        let frame = fixed::<FRAME>(joints, "joints", &[&[N_JOINTS, 3], &[FRAME]], "(17, 3)")?;
        let conf = confidence
            .map(|c| fixed::<N_JOINTS>(c, "confidence", &[&[N_JOINTS]], "(17,)"))
            .transpose()?;
        let p = self
            .lock()
            .push(t.0, &frame, conf.as_ref())
            .map_err(track_err)?;
        Ok(PyPushed {
            restarted: p.restarted,
            filled: p.filled,
        })
    }

    /// `(history_frames, 17, 3)`: the last `history_frames` frames on the model's grid, the
    /// newest frame last.
    fn history<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray3<f64>>> {
        // Nothing that may call into Python (or release the GIL) runs under the lock.
        let history_frames = self.lock().history_frames();
        let mut out = vec![0.0; history_frames * FRAME];
        self.lock().history_into(&mut out).map_err(track_err)?;
        PyArray1::from_vec(py, out).reshape([history_frames, N_JOINTS, 3])
    }

    /// Forget every frame.
    fn reset(&self) {
        self.lock().reset();
    }

    /// An independent tracker with this one's frames and state (a copy shares nothing), of the
    /// same class: a Python subclass's attributes are copied too (shallowly).
    fn __copy__<'py>(slf: &Bound<'py, Self>) -> PyResult<Bound<'py, PyAny>> {
        let state = slf.get().lock().clone();
        let config = PyTrackerConfig::from(*state.config());
        let args = (slf.get_type(), state.history_frames(), state.dt(), config);
        let copy = slf
            .py()
            .get_type::<PyTracker>()
            .call_method1("__new__", args)?;
        *copy.cast::<PyTracker>()?.get().lock() = state;
        if let Ok(attributes) = slf.getattr("__dict__") {
            copy.getattr("__dict__")?
                .call_method1("update", (attributes,))?;
        }
        Ok(copy)
    }

    fn __deepcopy__<'py>(
        slf: &Bound<'py, Self>,
        _memo: &Bound<'_, PyAny>,
    ) -> PyResult<Bound<'py, PyAny>> {
        Self::__copy__(slf)
    }

    #[getter]
    fn config(&self) -> PyTrackerConfig {
        PyTrackerConfig::from(*self.lock().config())
    }
    fn __len__(&self) -> usize {
        self.lock().len()
    }

    fn __repr__(&self, py: Python<'_>) -> String {
        let (history_frames, dt, len, ready) = {
            let tr = self.lock();
            (tr.history_frames(), tr.dt(), tr.len(), tr.ready())
        };
        format!(
            "Tracker(history_frames={history_frames}, dt={}, frames={len}, ready={})",
            fmt(py, dt),
            if ready { "True" } else { "False" }
        )
    }
}

/// Getters that read the locked tracker's method of the same name.
macro_rules! locked_getters {
    ($( $(#[doc = $doc:literal])* $name:ident : $t:ty ),* $(,)?) => {
        #[pymethods]
        impl PyTracker {
            $(
                $(#[doc = $doc])*
                #[getter]
                fn $name(&self) -> $t {
                    self.lock().$name()
                }
            )*
        }
    };
}

locked_getters!(
    ready: bool,
    /// s between the oldest and the newest buffered frame.
    buffered: f64,
    /// s of history the model reads: (history_frames - 1) * dt.
    span: f64,
    last_time: Option<f64>,
    restarts: u64,
    history_frames: usize,
    dt: f64,
);

pub(super) fn add(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyTrackerConfig>()?;
    m.add_class::<PyPushed>()?;
    m.add_class::<PyTracker>()?;
    Ok(())
}
