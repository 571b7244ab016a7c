//! The PyO3 bindings: the only file that knows Python. `stpotr._core` is wrapped by
//! `python/stpotr/predictor.py`, which does the user-facing shape and dtype checks.

use std::collections::BTreeMap;
use std::path::PathBuf;

use numpy::{PyArray, PyArrayDyn, PyArrayMethods, PyReadonlyArrayDyn, PyUntypedArrayMethods};
use pyo3::create_exception;
use pyo3::exceptions::{PyFileNotFoundError, PyIsADirectoryError, PyOSError, PyValueError};
use pyo3::prelude::*;

use crate::{Error, Model};

create_exception!(
    _core,
    WeightsError,
    PyValueError,
    "The weights file is not a valid stpotr model (truncated, corrupt, or not matching its config)."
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

/// A thread count in 1..=MAX_THREADS; anything else (0, negative, 2**64, not an int) is a
/// ValueError naming the range, never an OverflowError.
struct Threads(usize);

impl<'a, 'py> FromPyObject<'a, 'py> for Threads {
    type Error = PyErr;

    fn extract(obj: pyo3::Borrowed<'a, 'py, PyAny>) -> PyResult<Self> {
        let max = crate::pool::MAX_THREADS;
        match obj.extract::<i64>() {
            Ok(n) if (1..=max as i64).contains(&n) => Ok(Threads(n as usize)),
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

/// The values of an array of any layout and byte order, in C order, as an owned copy: the
/// computation that follows (without the GIL) reads memory no other thread can change.
fn owned<D: numpy::ndarray::Dimension>(array: &numpy::PyReadonlyArray<'_, f64, D>) -> Vec<f64> {
    array.as_array().iter().copied().collect()
}

#[pymethods]
impl PyModel {
    /// Load a `.safetensors` weights file.
    #[staticmethod]
    #[pyo3(signature = (path, threads = Threads(1)))]
    fn load(py: Python<'_>, path: PathBuf, threads: Threads) -> PyResult<Self> {
        let threads = threads.0;
        let inner = py.detach(|| Model::load(&path)).map_err(to_py)?;
        Ok(Self { inner, threads })
    }

    /// Load a model from the bytes of a `.safetensors` file.
    #[staticmethod]
    #[pyo3(signature = (data, threads = Threads(1)))]
    fn from_bytes(py: Python<'_>, data: &[u8], threads: Threads) -> PyResult<Self> {
        let threads = threads.0;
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

    /// World-frame history `(B, n_in, 17, 3)` float64 (any layout: it is copied) -> predicted
    /// joints `(B, n_out, 17, 3)`. The GIL is released while Rust computes, and taken back every
    /// INTERRUPT_SAMPLES samples to check for Ctrl-C.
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
        let input = owned(&history);
        let (sample_in, sample_out) = (cfg.n_in * 17 * 3, cfg.n_out * 17 * 3);
        let mut result = vec![0.0; batch * sample_out];
        let threads = self.threads;
        for (k, (hs, os)) in input
            .chunks(INTERRUPT_SAMPLES * sample_in)
            .zip(result.chunks_mut(INTERRUPT_SAMPLES * sample_out))
            .enumerate()
        {
            let n = hs.len() / sample_in;
            py.detach(|| self.inner.predict_into(hs, n, threads, os))
                .map_err(|e| to_py(offset_batch(e, k * INTERRUPT_SAMPLES)))?;
            py.check_signals()?;
        }
        PyArray::from_vec(py, result)
            .reshape(vec![batch, cfg.n_out, 17, 3])
            .map_err(|e| PyValueError::new_err(format!("internal: {e}")))
    }

    fn __repr__(&self) -> String {
        let cfg = self.inner.config();
        format!("Model(name={:?}, threads={})", cfg.name, self.threads)
    }
}

// ---------------------------------------------------------------------------------------------
// Follow-ahead (src/follow): heading, goal pose, the differential drive and the planner.
// `python/stpotr/follow.py` wraps these with dataclasses; every check that matters is here.

use crate::follow::{self, Command, DiffDrive, FollowError, Joints, Limits, RobotState};
use nalgebra::{Point2, Point3};
use numpy::{PyArray2, PyReadonlyArray2};

fn follow_err(err: FollowError) -> PyErr {
    PyValueError::new_err(err.to_string())
}

/// `(T, 17, 3)` or `(17, 3)` float64 C-contiguous joints -> frames.
fn frames_from(array: &PyReadonlyArrayDyn<'_, f64>, what: &str) -> PyResult<Vec<Joints>> {
    let shape = array.shape();
    let ok = match shape.len() {
        2 => shape == [follow::N_JOINTS, 3],
        3 => shape[0] >= 1 && shape[1] == follow::N_JOINTS && shape[2] == 3,
        _ => false,
    };
    if !ok {
        return Err(PyValueError::new_err(format!(
            "{what} must have shape (T, 17, 3) with T >= 1 or (17, 3), got {shape:?}"
        )));
    }
    let data = owned(array);
    let frames: Vec<Joints> = data
        .chunks_exact(follow::N_JOINTS * 3)
        .map(|f| std::array::from_fn(|j| Point3::new(f[3 * j], f[3 * j + 1], f[3 * j + 2])))
        .collect();
    follow::goal::check_frames(&frames).map_err(follow_err)?;
    Ok(frames)
}

/// A Python-style index (negative counts from the end) into `len` items.
fn py_index(index: i64, len: usize, what: &str) -> PyResult<usize> {
    let n = len as i64;
    let i = if index < 0 { index + n } else { index };
    if i < 0 || i >= n {
        return Err(PyValueError::new_err(format!(
            "{what} {index} is out of range for {len} frames"
        )));
    }
    Ok(i as usize)
}

fn heading_config(min_hip_width: f64, min_speed: f64, dt: f64) -> PyResult<follow::HeadingConfig> {
    let cfg = follow::HeadingConfig {
        min_hip_width,
        min_speed,
        dt,
    };
    cfg.check().map_err(follow_err)?;
    Ok(cfg)
}

fn source_name(source: follow::goal::HeadingSource) -> &'static str {
    use follow::goal::HeadingSource::*;
    match source {
        HipLine => "hip_line",
        Velocity => "velocity",
        Previous => "previous",
        Default => "default",
    }
}

/// Heading (rad) of `frames[index]` and the cue that gave it.
#[pyfunction]
#[pyo3(signature = (frames, index = -1, previous = None, min_hip_width = 0.05, min_speed = 0.15, dt = 0.1))]
fn follow_heading(
    frames: PyReadonlyArrayDyn<'_, f64>,
    index: i64,
    previous: Option<f64>,
    min_hip_width: f64,
    min_speed: f64,
    dt: f64,
) -> PyResult<(f64, &'static str)> {
    let frames = frames_from(&frames, "frames")?;
    let cfg = heading_config(min_hip_width, min_speed, dt)?;
    if let Some(p) = previous {
        follow::finite("previous", p).map_err(follow_err)?;
    }
    let i = py_index(index, frames.len(), "index")?;
    let (h, source) = follow::heading(&frames, i, previous, &cfg);
    Ok((h, source_name(source)))
}

/// Goal pose for a frame sequence: `(x, y, theta, human_x, human_y, speed, distance, frame,
/// heading_source)`.
#[pyfunction]
#[pyo3(signature = (
    frames, distance = 1.5, mode = "ahead", angle = 0.0, frame = -1, speed_gain = 0.0,
    min_distance = 0.5, max_distance = 4.0, previous_heading = None, min_hip_width = 0.05,
    min_speed = 0.15, dt = 0.1
))]
#[allow(clippy::too_many_arguments)]
#[allow(clippy::type_complexity)]
fn follow_goal(
    frames: PyReadonlyArrayDyn<'_, f64>,
    distance: f64,
    mode: &str,
    angle: f64,
    frame: i64,
    speed_gain: f64,
    min_distance: f64,
    max_distance: f64,
    previous_heading: Option<f64>,
    min_hip_width: f64,
    min_speed: f64,
    dt: f64,
) -> PyResult<(f64, f64, f64, f64, f64, f64, f64, usize, &'static str)> {
    let frames = frames_from(&frames, "frames")?;
    let mode = match mode {
        "ahead" => follow::GoalMode::Ahead,
        "beside-left" => follow::GoalMode::BesideLeft,
        "beside-right" => follow::GoalMode::BesideRight,
        "angle" => follow::GoalMode::Angle(angle),
        other => {
            return Err(PyValueError::new_err(format!(
                "mode must be 'ahead', 'beside-left', 'beside-right' or 'angle', got {other:?}"
            )))
        }
    };
    let cfg = follow::GoalConfig {
        distance,
        speed_gain,
        min_distance,
        max_distance,
        mode,
        frame: Some(py_index(frame, frames.len(), "frame")?),
        heading: heading_config(min_hip_width, min_speed, dt)?,
    };
    let g = follow::goal::goal_pose(&frames, &cfg, previous_heading).map_err(follow_err)?;
    Ok((
        g.position.x,
        g.position.y,
        g.theta,
        g.human.x,
        g.human.y,
        g.speed,
        g.distance,
        g.frame,
        source_name(g.heading_source),
    ))
}

/// The exact constant-twist update: `(x, y, theta)` after holding `(v, omega)` for `dt`.
#[pyfunction]
fn diff_drive_step(
    x: f64,
    y: f64,
    theta: f64,
    v: f64,
    omega: f64,
    dt: f64,
) -> PyResult<(f64, f64, f64)> {
    let state = RobotState::new(x, y, theta);
    state.check().map_err(follow_err)?;
    let cmd = Command::new(v, omega);
    cmd.check().map_err(follow_err)?;
    follow::within("dt", dt, 0.0, follow::bounds::DT.1).map_err(follow_err)?;
    let s = follow::diff_drive::exact_step(state, cmd, dt);
    let out = (s.position.x, s.position.y, s.theta);
    follow::finite_result("step", &[out.0, out.1, out.2]).map_err(follow_err)?;
    Ok(out)
}

fn state_from(s: (f64, f64, f64)) -> PyResult<RobotState> {
    let state = RobotState::new(s.0, s.1, s.2);
    state.check().map_err(follow_err)?;
    Ok(state)
}

fn command_from(c: (f64, f64), what: &str) -> PyResult<Command> {
    let cmd = Command::new(c.0, c.1);
    cmd.check()
        .map_err(|e| PyValueError::new_err(format!("{what}: {e}")))?;
    Ok(cmd)
}

/// The sampling planner with its robot model: immutable, shareable between threads.
#[pyclass(module = "stpotr._core", name = "Planner", frozen)]
struct PyPlanner {
    inner: follow::Planner,
}

#[pymethods]
impl PyPlanner {
    #[new]
    #[pyo3(signature = (
        *, v_max = 0.8, v_min = -0.2, omega_max = 1.8, accel_max = 1.0, alpha_max = 2.0,
        radius = 0.2, dt = 0.1, horizon = 20, v_samples = 11, omega_samples = 15,
        min_clearance = 0.7, safe_clearance = 1.0, clearance_growth = 0.3, w_position = 1.0, w_heading = 0.2,
        w_clearance = 4.0, w_smooth = 0.05, brake_candidates = true
    ))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        v_max: f64,
        v_min: f64,
        omega_max: f64,
        accel_max: f64,
        alpha_max: f64,
        radius: f64,
        dt: f64,
        horizon: usize,
        v_samples: usize,
        omega_samples: usize,
        min_clearance: f64,
        safe_clearance: f64,
        clearance_growth: f64,
        w_position: f64,
        w_heading: f64,
        w_clearance: f64,
        w_smooth: f64,
        brake_candidates: bool,
    ) -> PyResult<Self> {
        let limits = Limits {
            v_max,
            v_min,
            omega_max,
            accel_max,
            alpha_max,
            radius,
        };
        let config = follow::PlannerConfig {
            horizon,
            v_samples,
            omega_samples,
            min_clearance,
            safe_clearance,
            clearance_growth,
            w_position,
            w_heading,
            w_clearance,
            w_smooth,
            brake_candidates,
        };
        let drive = DiffDrive::new(limits, dt).map_err(follow_err)?;
        let inner = follow::Planner::new(drive, config).map_err(follow_err)?;
        Ok(Self { inner })
    }

    #[getter]
    fn horizon(&self) -> usize {
        self.inner.config.horizon
    }

    #[getter]
    fn dt(&self) -> f64 {
        self.inner.drive.dt
    }

    /// `(v_max, v_min, omega_max, accel_max, alpha_max, radius)`.
    #[getter]
    fn limits(&self) -> (f64, f64, f64, f64, f64, f64) {
        let l = &self.inner.drive.limits;
        (
            l.v_max,
            l.v_min,
            l.omega_max,
            l.accel_max,
            l.alpha_max,
            l.radius,
        )
    }

    /// The command executed when `desired` follows `previous` (velocity and acceleration limits).
    fn limit(&self, previous: (f64, f64), desired: (f64, f64)) -> PyResult<(f64, f64)> {
        let c = self.inner.drive.limit(
            command_from(previous, "previous")?,
            command_from(desired, "desired")?,
        );
        Ok((c.v, c.omega))
    }

    /// One control period: limit `desired`, move exactly. Returns `((x, y, theta), (v, omega))`.
    #[allow(clippy::type_complexity)]
    fn step(
        &self,
        state: (f64, f64, f64),
        previous: (f64, f64),
        desired: (f64, f64),
    ) -> PyResult<((f64, f64, f64), (f64, f64))> {
        let (s, c) = self.inner.drive.step(
            state_from(state)?,
            command_from(previous, "previous")?,
            command_from(desired, "desired")?,
        );
        Ok(((s.position.x, s.position.y, s.theta), (c.v, c.omega)))
    }

    /// Choose the command: `humans` `(K, 2)` float64 predicted hip (x, y) for steps 1..K.
    /// Returns `(v, omega, cost, min_clearance, feasible, target_v, target_omega, hold)`.
    #[allow(clippy::type_complexity)]
    fn plan(
        &self,
        py: Python<'_>,
        state: (f64, f64, f64),
        previous: (f64, f64),
        humans: PyReadonlyArray2<'_, f64>,
        goal: (f64, f64, f64),
        goal_step: usize,
    ) -> PyResult<(f64, f64, f64, f64, bool, f64, f64, usize)> {
        let shape = humans.shape();
        if shape.len() != 2 || shape[1] != 2 || shape[0] == 0 {
            return Err(PyValueError::new_err(format!(
                "humans must have shape (K, 2) with K >= 1, got {shape:?}"
            )));
        }
        let data = owned(&humans);
        let pts: Vec<Point2<f64>> = data
            .chunks_exact(2)
            .map(|p| Point2::new(p[0], p[1]))
            .collect();
        let (state, previous) = (state_from(state)?, command_from(previous, "previous")?);
        let planner = self.inner;
        let p = py
            .detach(|| {
                planner.plan(
                    state,
                    previous,
                    &pts,
                    Point2::new(goal.0, goal.1),
                    goal.2,
                    goal_step,
                )
            })
            .map_err(follow_err)?;
        Ok((
            p.command.v,
            p.command.omega,
            p.cost,
            p.min_clearance,
            p.feasible,
            p.target.v,
            p.target.omega,
            p.hold,
        ))
    }

    /// Rollout of `target` held for `hold` steps from `state` and `previous`: `(horizon, 5)` rows
    /// of `x, y, theta, v, omega` after each step.
    fn rollout<'py>(
        &self,
        py: Python<'py>,
        state: (f64, f64, f64),
        previous: (f64, f64),
        target: (f64, f64),
        hold: usize,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let rows: Vec<Vec<f64>> = self
            .inner
            .rollout(
                state_from(state)?,
                command_from(previous, "previous")?,
                command_from(target, "target")?,
                hold,
            )
            .iter()
            .map(|(s, c)| vec![s.position.x, s.position.y, s.theta, c.v, c.omega])
            .collect();
        PyArray2::from_vec2(py, &rows).map_err(|e| PyValueError::new_err(e.to_string()))
    }

    fn __repr__(&self) -> String {
        let (l, c) = (&self.inner.drive.limits, &self.inner.config);
        format!(
            "Planner(v_max={}, omega_max={}, horizon={}, min_clearance={})",
            l.v_max, l.omega_max, c.horizon, c.min_clearance
        )
    }
}

fn add_follow(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyPlanner>()?;
    m.add_function(wrap_pyfunction!(follow_heading, m)?)?;
    m.add_function(wrap_pyfunction!(follow_goal, m)?)?;
    m.add_function(wrap_pyfunction!(diff_drive_step, m)?)?;
    Ok(())
}

/// The instruction set the weight products run on: `avx512f`, `avx2+fma` or `portable` (the
/// fastest this CPU has, or the one `STPOTR_KERNELS` names; fixed for the process).
#[pyfunction]
fn kernels() -> &'static str {
    crate::kernels::isa().name()
}

#[pymodule]
#[pyo3(name = "_core")]
fn core_module(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyModel>()?;
    m.add_function(wrap_pyfunction!(kernels, m)?)?;
    m.add("WeightsError", m.py().get_type::<WeightsError>())?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add("MAX_THREADS", crate::pool::MAX_THREADS)?;
    m.add("MAX_COORDINATE", crate::MAX_COORDINATE)?;
    add_follow(m)?;
    Ok(())
}
