//! The follow-ahead types of `stpotr.follow`, owned here: every default is the Rust `Default`
//! (one place), every result crosses as a frozen object with named fields, and every argument
//! is checked once, when the object is made.

use nalgebra::{Point2, Point3, Vector2};
use numpy::{PyArray2, PyReadonlyArrayDyn, PyUntypedArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::{PyFloat, PyIterator, PyString, PyTuple};

use super::args::{count, fmt, owned, real_array, repr, try_vec, Int};
use crate::follow::{self, FollowError, Joints};

fn follow_err(err: FollowError) -> PyErr {
    PyValueError::new_err(err.to_string())
}

// ---------------------------------------------------------------------------------------------
// Robot state and command

/// Robot pose on the ground plane: position (m) and heading `theta` (rad, 0 = facing +x).
#[pyclass(module = "stpotr._core", name = "RobotState", frozen, eq)]
#[derive(Clone, Copy, PartialEq)]
pub struct PyRobotState {
    #[pyo3(get)]
    x: f64,
    #[pyo3(get)]
    y: f64,
    #[pyo3(get)]
    theta: f64,
}

impl PyRobotState {
    fn rust(&self) -> follow::RobotState {
        follow::RobotState::new(self.x, self.y, self.theta)
    }

    fn from_rust(s: follow::RobotState) -> Self {
        Self {
            x: s.position.x,
            y: s.position.y,
            theta: s.theta,
        }
    }
}

#[pymethods]
impl PyRobotState {
    #[new]
    fn new(x: f64, y: f64, theta: f64) -> PyResult<Self> {
        follow::RobotState::new(x, y, theta)
            .check()
            .map_err(follow_err)?;
        Ok(Self { x, y, theta })
    }

    fn as_tuple(&self) -> (f64, f64, f64) {
        (self.x, self.y, self.theta)
    }

    fn __iter__<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyIterator>> {
        PyTuple::new(py, [self.x, self.y, self.theta])?.try_iter()
    }

    fn __reduce__<'py>(slf: &Bound<'py, Self>) -> PyResult<(Bound<'py, PyAny>, (f64, f64, f64))> {
        let s = slf.get();
        Ok((slf.get_type().into_any(), s.as_tuple()))
    }

    fn __repr__(&self, py: Python<'_>) -> String {
        let f = [("x", self.x), ("y", self.y), ("theta", self.theta)];
        repr(py, "RobotState", &f)
    }
}

/// Forward speed `v` (m/s) and turn rate `omega` (rad/s, counter-clockwise positive).
/// Unpacks as `v, omega = command`.
#[pyclass(module = "stpotr._core", name = "Command", frozen, eq)]
#[derive(Clone, Copy, PartialEq)]
pub struct PyCommand {
    #[pyo3(get)]
    v: f64,
    #[pyo3(get)]
    omega: f64,
}

impl PyCommand {
    fn from_rust(c: follow::Command) -> Self {
        Self {
            v: c.v,
            omega: c.omega,
        }
    }
}

#[pymethods]
impl PyCommand {
    #[new]
    #[pyo3(signature = (v = 0.0, omega = 0.0))]
    fn new(v: f64, omega: f64) -> PyResult<Self> {
        follow::Command::new(v, omega).check().map_err(follow_err)?;
        Ok(Self { v, omega })
    }

    fn as_tuple(&self) -> (f64, f64) {
        (self.v, self.omega)
    }

    fn __iter__<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyIterator>> {
        PyTuple::new(py, [self.v, self.omega])?.try_iter()
    }

    fn __reduce__<'py>(slf: &Bound<'py, Self>) -> PyResult<(Bound<'py, PyAny>, (f64, f64))> {
        let c = slf.get();
        Ok((slf.get_type().into_any(), c.as_tuple()))
    }

    fn __repr__(&self, py: Python<'_>) -> String {
        repr(py, "Command", &[("v", self.v), ("omega", self.omega)])
    }
}

/// A `Command` or a `(v, omega)` pair, checked.
fn command_arg(obj: &Bound<'_, PyAny>, what: &str) -> PyResult<follow::Command> {
    let (v, omega) = match obj.extract::<PyCommand>() {
        Ok(c) => (c.v, c.omega),
        Err(_) => obj.extract::<(f64, f64)>().map_err(|_| {
            PyValueError::new_err(format!("{what} must be a Command or a (v, omega) pair"))
        })?,
    };
    let cmd = follow::Command::new(v, omega);
    cmd.check()
        .map_err(|e| PyValueError::new_err(format!("{what}: {e}")))?;
    Ok(cmd)
}

/// A `RobotState` or an `(x, y, theta)` triple, checked.
fn state_arg(obj: &Bound<'_, PyAny>) -> PyResult<follow::RobotState> {
    let s = match obj.extract::<PyRobotState>() {
        Ok(s) => s.rust(),
        Err(_) => {
            let (x, y, theta) = obj.extract::<(f64, f64, f64)>().map_err(|_| {
                PyValueError::new_err("state must be a RobotState or an (x, y, theta) triple")
            })?;
            follow::RobotState::new(x, y, theta)
        }
    };
    s.check().map_err(follow_err)?;
    Ok(s)
}

// ---------------------------------------------------------------------------------------------
// Robot limits and the drive model

config_class!(
    /// Velocity and acceleration limits and the footprint radius (TurtleBot2-class defaults of the
    /// LBGP planner config).
    PyLimits = "RobotLimits" over follow::Limits, errors follow_err {
        /// m/s forward.
        v_max: f64,
        /// m/s: fastest reverse, <= 0 (0 forbids reversing).
        v_min: f64,
        /// rad/s either way.
        omega_max: f64,
        /// m/s^2.
        accel_max: f64,
        /// rad/s^2.
        alpha_max: f64,
        /// m, footprint.
        radius: f64,
    }
);

const LIMITS: follow::Limits = follow::Limits::DEFAULT;

fn limits_arg(limits: Option<PyLimits>) -> follow::Limits {
    limits.map_or(LIMITS, |l| l.inner)
}

const DT: f64 = follow::DiffDrive::DEFAULT.dt;

/// The robot model: limits and control period. `step` limits the command, then moves exactly.
#[pyclass(module = "stpotr._core", name = "DiffDrive", frozen, eq)]
#[derive(Clone, Copy, PartialEq)]
pub struct PyDiffDrive {
    inner: follow::DiffDrive,
}

#[pymethods]
impl PyDiffDrive {
    #[new]
    #[pyo3(signature = (limits = None, dt = DT))]
    fn new(limits: Option<PyLimits>, dt: f64) -> PyResult<Self> {
        let inner = follow::DiffDrive::new(limits_arg(limits), dt).map_err(follow_err)?;
        Ok(Self { inner })
    }

    #[getter]
    fn limits(&self) -> PyLimits {
        self.inner.limits.into()
    }

    #[getter]
    fn dt(&self) -> f64 {
        self.inner.dt
    }

    /// The command executed when `desired` follows `previous` (velocity, acceleration limits).
    fn limit(
        &self,
        previous: &Bound<'_, PyAny>,
        desired: &Bound<'_, PyAny>,
    ) -> PyResult<PyCommand> {
        let c = self.inner.limit(
            command_arg(previous, "previous")?,
            command_arg(desired, "desired")?,
        );
        Ok(PyCommand::from_rust(c))
    }

    /// One control period: the new state and the command actually executed.
    fn step(
        &self,
        state: &Bound<'_, PyAny>,
        previous: &Bound<'_, PyAny>,
        desired: &Bound<'_, PyAny>,
    ) -> PyResult<(PyRobotState, PyCommand)> {
        let (s, c) = self.inner.step(
            state_arg(state)?,
            command_arg(previous, "previous")?,
            command_arg(desired, "desired")?,
        );
        let out = [s.position.x, s.position.y, s.theta];
        follow::finite_result("step", &out).map_err(follow_err)?;
        Ok((PyRobotState::from_rust(s), PyCommand::from_rust(c)))
    }

    fn __repr__(&self, py: Python<'_>) -> String {
        let limits = PyLimits::from(self.inner.limits);
        format!(
            "DiffDrive(limits={}, dt={})",
            limits.__repr__(py),
            fmt(py, self.inner.dt)
        )
    }
}

/// The exact constant-twist update: the pose after holding `command` for `dt` (no limits).
#[pyfunction]
#[pyo3(signature = (state, command, dt = DT))]
fn diff_drive_step(
    state: &Bound<'_, PyAny>,
    command: &Bound<'_, PyAny>,
    dt: f64,
) -> PyResult<PyRobotState> {
    let state = state_arg(state)?;
    let cmd = command_arg(command, "command")?;
    // The same range as a DiffDrive's period.
    follow::within("dt", dt, follow::bounds::DT.0, follow::bounds::DT.1).map_err(follow_err)?;
    let s = follow::diff_drive::exact_step(state, cmd, dt);
    follow::finite_result("step", &[s.position.x, s.position.y, s.theta]).map_err(follow_err)?;
    Ok(PyRobotState::from_rust(s))
}

// ---------------------------------------------------------------------------------------------
// Heading and goal

/// `(T, 17, 3)` or `(17, 3)` float64 joints -> frames.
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
    let data = owned(array)?;
    let mut frames: Vec<Joints> = try_vec(data.len() / (follow::N_JOINTS * 3), "the frames")?;
    frames.extend(
        data.chunks_exact(follow::N_JOINTS * 3)
            .map(|f| std::array::from_fn(|j| Point3::new(f[3 * j], f[3 * j + 1], f[3 * j + 2]))),
    );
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

fn source_name(source: follow::goal::HeadingSource) -> &'static str {
    use follow::goal::HeadingSource::*;
    match source {
        HipLine => "hip_line",
        Velocity => "velocity",
        Previous => "previous",
        Default => "default",
    }
}

const HEADING: follow::HeadingConfig = follow::HeadingConfig::DEFAULT;
const GOAL: follow::GoalConfig = follow::GoalConfig::DEFAULT;
const MODES: &str = "('ahead', 'beside-left', 'beside-right')";

fn heading_of(
    joints: &Bound<'_, PyAny>,
    index: Int,
    previous: Option<f64>,
    cfg: follow::HeadingConfig,
) -> PyResult<(f64, follow::goal::HeadingSource)> {
    let frames = frames_from(&real_array(joints, "joints")?, "joints")?;
    cfg.check().map_err(follow_err)?;
    if let Some(p) = previous {
        follow::finite("previous", p).map_err(follow_err)?;
    }
    let i = py_index(index.0, frames.len(), "index")?;
    Ok(follow::heading(&frames, i, previous, &cfg))
}

/// `heading` and `heading_with_source`: one signature, two results.
macro_rules! heading_fn {
    ($(#[doc = $doc:literal])* $name:ident -> $ret:ty, |$h:ident, $source:ident| $out:expr) => {
        $(#[doc = $doc])*
        #[pyfunction]
        #[pyo3(signature = (
            joints, index = Int(-1), previous = None, *, min_hip_width = HEADING.min_hip_width,
            min_speed = HEADING.min_speed, dt = HEADING.dt
        ))]
        fn $name(
            joints: &Bound<'_, PyAny>,
            index: Int,
            previous: Option<f64>,
            min_hip_width: f64,
            min_speed: f64,
            dt: f64,
        ) -> PyResult<$ret> {
            let cfg = follow::HeadingConfig {
                min_hip_width,
                min_speed,
                dt,
            };
            let ($h, $source) = heading_of(joints, index, previous, cfg)?;
            Ok($out)
        }
    };
}

heading_fn!(
    /// Heading (rad) of `joints[index]` and the cue that gave it: the right-hip -> left-hip line
    /// on the ground plane turned to face forward; when the hips are closer than `min_hip_width`
    /// on the ground, the hip's velocity into that frame (faster than `min_speed`); else
    /// `previous`; else 0.
    heading_with_source -> (f64, &'static str), |h, source| (h, source_name(source))
);

heading_fn!(
    /// Heading (rad) of the human in `joints` (`(17, 3)` or `(T, 17, 3)`); see
    /// `heading_with_source`.
    heading -> f64, |h, _source| h
);

/// Where the goal sits around the human and how far: `mode` is `"ahead"`, `"beside-left"`,
/// `"beside-right"` or an angle in radians counter-clockwise from the human's heading; the
/// distance is `clamp(distance + speed_gain * speed, min_distance, max_distance)`.
#[pyclass(module = "stpotr._core", name = "GoalConfig", frozen, eq)]
#[derive(Clone, Copy, PartialEq)]
pub struct PyGoalConfig {
    inner: follow::GoalConfig,
    /// A Python index into the frames (resolved against each call's frames).
    frame: i64,
}

fn mode_arg(mode: &Bound<'_, PyAny>) -> PyResult<follow::GoalMode> {
    if let Ok(s) = mode.cast::<PyString>() {
        return match s.to_str()? {
            "ahead" => Ok(follow::GoalMode::Ahead),
            "beside-left" => Ok(follow::GoalMode::BesideLeft),
            "beside-right" => Ok(follow::GoalMode::BesideRight),
            other => Err(PyValueError::new_err(format!(
                "mode must be one of {MODES} or an angle in radians, got {other:?}"
            ))),
        };
    }
    let is_bool = mode.is_instance_of::<pyo3::types::PyBool>();
    match mode.extract::<f64>() {
        Ok(a) if !is_bool => Ok(follow::GoalMode::Angle(a)),
        _ => Err(PyValueError::new_err(format!(
            "mode must be one of {MODES} or an angle in radians, got {}",
            mode.repr()?
        ))),
    }
}

getters!(PyGoalConfig {
    distance: f64 = inner.distance,
    /// A Python index into the frames (negative counts from the end).
    frame: i64 = frame,
    speed_gain: f64 = inner.speed_gain,
    min_distance: f64 = inner.min_distance,
    max_distance: f64 = inner.max_distance,
    min_hip_width: f64 = inner.heading.min_hip_width,
    min_speed: f64 = inner.heading.min_speed,
    dt: f64 = inner.heading.dt,
});

#[pymethods]
impl PyGoalConfig {
    /// `"ahead"`, `"beside-left"`, `"beside-right"`, or the angle in radians.
    #[getter]
    fn mode<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        Ok(match self.inner.mode {
            follow::GoalMode::Ahead => PyString::new(py, "ahead").into_any(),
            follow::GoalMode::BesideLeft => PyString::new(py, "beside-left").into_any(),
            follow::GoalMode::BesideRight => PyString::new(py, "beside-right").into_any(),
            follow::GoalMode::Angle(a) => PyFloat::new(py, a).into_any(),
        })
    }
    fn __repr__(&self, py: Python<'_>) -> PyResult<String> {
        let c = &self.inner;
        Ok(format!(
            "GoalConfig(distance={}, mode={}, frame={}, speed_gain={}, min_distance={}, \
             max_distance={}, min_hip_width={}, min_speed={}, dt={})",
            fmt(py, c.distance),
            self.mode(py)?.repr()?,
            self.frame,
            fmt(py, c.speed_gain),
            fmt(py, c.min_distance),
            fmt(py, c.max_distance),
            fmt(py, c.heading.min_hip_width),
            fmt(py, c.heading.min_speed),
            fmt(py, c.heading.dt),
        ))
    }
}

/// A goal pose and what it was made from. `step`: the planner step the goal is meant for
/// (1 = 0.1 s from now); `frame` indexes the frames it was computed from; `heading_source` is
/// `hip_line`, `velocity`, `previous` or `default`.
#[pyclass(module = "stpotr._core", name = "Goal", frozen, eq, get_all)]
#[derive(Clone, PartialEq)]
pub struct PyGoal {
    x: f64,
    y: f64,
    theta: f64,
    human_x: f64,
    human_y: f64,
    speed: f64,
    distance: f64,
    frame: usize,
    step: i64,
    heading_source: &'static str,
}

#[pymethods]
impl PyGoal {
    fn as_tuple(&self) -> (f64, f64, f64) {
        (self.x, self.y, self.theta)
    }

    fn __repr__(&self, py: Python<'_>) -> String {
        let f = [
            ("x", self.x),
            ("y", self.y),
            ("theta", self.theta),
            ("human_x", self.human_x),
            ("human_y", self.human_y),
            ("speed", self.speed),
            ("distance", self.distance),
        ];
        let head = repr(py, "Goal", &f);
        format!(
            "{}, frame={}, step={}, heading_source={:?})",
            &head[..head.len() - 1],
            self.frame,
            self.step,
            self.heading_source
        )
    }
}

/// `GoalConfig`'s constructor and `goal_pose`, which takes the same arguments: one list, `$p`,
/// after `distance` and `mode`.
macro_rules! goal_config_args {
    ($($p:ident : $t:ty = $d:expr),* $(,)?) => {
        #[pymethods]
        impl PyGoalConfig {
            #[new]
            #[pyo3(signature = (distance = GOAL.distance, mode = None, *, $($p = $d),*))]
            #[allow(clippy::too_many_arguments)]
            fn new(distance: f64, mode: Option<&Bound<'_, PyAny>>, $($p: $t),*) -> PyResult<Self> {
                Self::make(distance, mode, $($p),*)
            }
        }

        /// The goal pose around the human of `joints[frame]` (`(T, 17, 3)`, e.g. a prediction):
        /// `mode` and the distance as in `GoalConfig`; the goal faces the human's heading.
        /// `step_offset`: the planner step of `joints[0]` (1 for a prediction that starts 0.1 s
        /// ahead; `1 - T` for an observed history whose last frame is now).
        #[pyfunction]
        #[pyo3(signature = (
            joints, distance = GOAL.distance, mode = None, *, previous_heading = None,
            step_offset = Int(1), $($p = $d),*
        ))]
        #[allow(clippy::too_many_arguments)]
        fn goal_pose(
            joints: &Bound<'_, PyAny>,
            distance: f64,
            mode: Option<&Bound<'_, PyAny>>,
            previous_heading: Option<f64>,
            step_offset: Int,
            $($p: $t),*
        ) -> PyResult<PyGoal> {
            let config = PyGoalConfig::make(distance, mode, $($p),*)?;
            config.goal(joints, previous_heading, step_offset)
        }
    };
}

goal_config_args!(
    frame: Int = Int(-1),
    speed_gain: f64 = GOAL.speed_gain,
    min_distance: f64 = GOAL.min_distance,
    max_distance: f64 = GOAL.max_distance,
    min_hip_width: f64 = HEADING.min_hip_width,
    min_speed: f64 = HEADING.min_speed,
    dt: f64 = HEADING.dt,
);

impl PyGoalConfig {
    #[allow(clippy::too_many_arguments)]
    fn make(
        distance: f64,
        mode: Option<&Bound<'_, PyAny>>,
        frame: Int,
        speed_gain: f64,
        min_distance: f64,
        max_distance: f64,
        min_hip_width: f64,
        min_speed: f64,
        dt: f64,
    ) -> PyResult<Self> {
        let inner = follow::GoalConfig {
            distance,
            speed_gain,
            min_distance,
            max_distance,
            mode: mode.map_or(Ok(GOAL.mode), mode_arg)?,
            frame: None,
            heading: follow::HeadingConfig {
                min_hip_width,
                min_speed,
                dt,
            },
        };
        inner.check().map_err(follow_err)?;
        Ok(Self {
            inner,
            frame: frame.0,
        })
    }
}

#[pymethods]
impl PyGoalConfig {
    /// The goal pose around the human of `joints[self.frame]` (`goal_pose` with this config's
    /// fields): what a control loop calls with its prediction every step.
    #[pyo3(signature = (joints, previous_heading = None, *, step_offset = Int(1)))]
    fn goal(
        &self,
        joints: &Bound<'_, PyAny>,
        previous_heading: Option<f64>,
        step_offset: Int,
    ) -> PyResult<PyGoal> {
        let frames = frames_from(&real_array(joints, "joints")?, "joints")?;
        let mut cfg = self.inner;
        cfg.frame = Some(py_index(self.frame, frames.len(), "frame")?);
        let g = follow::goal::goal_pose(&frames, &cfg, previous_heading).map_err(follow_err)?;
        Ok(PyGoal {
            x: g.position.x,
            y: g.position.y,
            theta: g.theta,
            human_x: g.human.x,
            human_y: g.human.y,
            speed: g.speed,
            distance: g.distance,
            frame: g.frame,
            step: (g.frame as i64)
                .checked_add(step_offset.0)
                .ok_or_else(|| PyValueError::new_err("step_offset is out of range"))?,
            heading_source: source_name(g.heading_source),
        })
    }
}

// ---------------------------------------------------------------------------------------------
// The planner

config_class!(
    /// Sampling, horizon and cost weights of the planner (see `src/follow/planner.rs`).
    PyPlannerConfig = "PlannerConfig" over follow::PlannerConfig, errors follow_err {
        /// Steps of dt: 20 is the 2 s prediction.
        horizon: usize,
        v_samples: usize,
        omega_samples: usize,
        /// m, hard: robot centre to the human's hip at the same step.
        min_clearance: f64,
        /// m, soft: penalised below this.
        safe_clearance: f64,
        /// m/s: both clearances grow with look-ahead time.
        clearance_growth: f64,
        w_position: f64,
        w_heading: f64,
        w_clearance: f64,
        w_smooth: f64,
        brake_candidates: bool,
    }
);

const PLANNER: follow::PlannerConfig = follow::PlannerConfig::DEFAULT;

/// The planner's choice: `command` to send now, the rollout `target` it ramps to (held for
/// `hold` steps, then braking), its cost, the smallest predicted clearance (m), and whether it
/// kept the hard clearance. Unpacks as `v, omega = plan`.
#[pyclass(module = "stpotr._core", name = "Plan", frozen, eq, get_all)]
#[derive(Clone, PartialEq)]
pub struct PyPlan {
    command: PyCommand,
    target: PyCommand,
    hold: usize,
    cost: f64,
    min_clearance: f64,
    feasible: bool,
}

#[pymethods]
impl PyPlan {
    #[getter]
    fn v(&self) -> f64 {
        self.command.v
    }

    #[getter]
    fn omega(&self) -> f64 {
        self.command.omega
    }

    fn __iter__<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyIterator>> {
        self.command.__iter__(py)
    }

    fn __repr__(&self, py: Python<'_>) -> String {
        format!(
            "Plan(command={}, target={}, hold={}, cost={}, min_clearance={}, feasible={})",
            self.command.__repr__(py),
            self.target.__repr__(py),
            self.hold,
            fmt(py, self.cost),
            fmt(py, self.min_clearance),
            if self.feasible { "True" } else { "False" }
        )
    }
}

/// The predicted human for steps 1..K: `(K, 17, 3)` joints (the hip is used; every joint must
/// be finite), `(17, 3)`, or `(K, 2)` / `(K, 3)` positions.
fn humans_from(array: &PyReadonlyArrayDyn<'_, f64>) -> PyResult<Vec<Point2<f64>>> {
    let shape = array.shape().to_vec();
    let data = owned(array)?;
    if let Some(i) = data.iter().position(|v| !v.is_finite()) {
        let mut index = Vec::with_capacity(shape.len());
        let mut rest = i;
        for d in shape.iter().rev() {
            index.push(rest % d);
            rest /= d;
        }
        index.reverse();
        let index: Vec<String> = index.iter().map(|i| i.to_string()).collect();
        return Err(PyValueError::new_err(format!(
            "predicted contains NaN or infinite values at index ({})",
            index.join(", ")
        )));
    }
    let width = match shape.as_slice() {
        [k, j, 3] if *k >= 1 && *j == follow::N_JOINTS => follow::N_JOINTS * 3,
        [j, 3] if *j == follow::N_JOINTS => follow::N_JOINTS * 3,
        [k, w] if *k >= 1 && (*w == 2 || *w == 3) => *w,
        _ => {
            return Err(PyValueError::new_err(format!(
                "predicted must have shape (K, 17, 3), (K, 3) or (K, 2), got {shape:?}"
            )))
        }
    };
    // The hip is joint 0: the first two values of every row.
    let mut hips = try_vec(data.len() / width, "the predicted positions")?;
    hips.extend(data.chunks_exact(width).map(|p| Point2::new(p[0], p[1])));
    Ok(hips)
}

/// Sampling planner: rolls out candidate commands over the horizon against the goal pose and
/// the *time-indexed* predicted human (a moving obstacle), with a hard minimum clearance.
/// Deterministic; immutable and shareable between threads; `plan` releases the GIL.
#[pyclass(module = "stpotr._core", name = "Planner", frozen)]
pub struct PyPlanner {
    inner: follow::Planner,
}

#[pymethods]
impl PyPlanner {
    #[new]
    #[pyo3(signature = (limits = None, config = None, dt = DT))]
    fn new(limits: Option<PyLimits>, config: Option<PyPlannerConfig>, dt: f64) -> PyResult<Self> {
        let drive = follow::DiffDrive::new(limits_arg(limits), dt).map_err(follow_err)?;
        let config = config.map_or(PLANNER, |c| c.inner);
        let inner = follow::Planner::new(drive, config).map_err(follow_err)?;
        Ok(Self { inner })
    }

    /// Choose the command to send now. `predicted`: the human for steps 1..K (fewer than
    /// `horizon` entries hold the last one). `goal`: a `Goal` (its `step` is the default
    /// `goal_step`) or `(x, y, theta)` (default step: the horizon's end). `previous`: the
    /// command executed in the last period.
    #[pyo3(signature = (state, predicted, goal, previous = None, goal_step = None))]
    fn plan(
        &self,
        py: Python<'_>,
        state: &Bound<'_, PyAny>,
        predicted: &Bound<'_, PyAny>,
        goal: &Bound<'_, PyAny>,
        previous: Option<&Bound<'_, PyAny>>,
        goal_step: Option<Int>,
    ) -> PyResult<PyPlan> {
        let humans = humans_from(&real_array(predicted, "predicted")?)?;
        let (g, default_step) = match goal.extract::<PyGoal>() {
            Ok(g) => ((g.x, g.y, g.theta), g.step),
            Err(_) => {
                let g = goal.extract::<(f64, f64, f64)>().map_err(|_| {
                    PyValueError::new_err("goal must be a Goal or an (x, y, theta) triple")
                })?;
                (g, self.inner.config.horizon as i64)
            }
        };
        let step = goal_step.map_or(default_step, |s| s.0).max(1) as usize;
        let state = state_arg(state)?;
        let previous = match previous {
            Some(p) => command_arg(p, "previous")?,
            None => follow::Command::new(0.0, 0.0),
        };
        let planner = self.inner;
        let p = py
            .detach(|| planner.plan(state, previous, &humans, Point2::new(g.0, g.1), g.2, step))
            .map_err(follow_err)?;
        Ok(PyPlan {
            command: PyCommand::from_rust(p.command),
            target: PyCommand::from_rust(p.target),
            hold: p.hold,
            cost: p.cost,
            min_clearance: p.min_clearance,
            feasible: p.feasible,
        })
    }

    /// `(horizon, 5)` rows `x, y, theta, v, omega` after each step of ramping to `target` (held
    /// `hold` steps, default all, then braking).
    #[pyo3(signature = (state, target, previous = None, hold = None))]
    fn rollout<'py>(
        &self,
        py: Python<'py>,
        state: &Bound<'py, PyAny>,
        target: &Bound<'py, PyAny>,
        previous: Option<&Bound<'py, PyAny>>,
        hold: Option<Int>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let hold = match hold {
            Some(h) => count("hold", h.0)?,
            None => self.inner.config.horizon,
        };
        let previous = match previous {
            Some(p) => command_arg(p, "previous")?,
            None => follow::Command::new(0.0, 0.0),
        };
        let rows: Vec<Vec<f64>> = self
            .inner
            .rollout(
                state_arg(state)?,
                previous,
                command_arg(target, "target")?,
                hold,
            )
            .iter()
            .map(|(s, c)| vec![s.position.x, s.position.y, s.theta, c.v, c.omega])
            .collect();
        PyArray2::from_vec2(py, &rows).map_err(|e| PyValueError::new_err(e.to_string()))
    }

    fn __repr__(&self, py: Python<'_>) -> String {
        format!(
            "Planner(limits={}, config={}, dt={})",
            self.limits().__repr__(py),
            self.config().__repr__(py),
            fmt(py, self.inner.drive.dt)
        )
    }
}

// ---------------------------------------------------------------------------------------------
// The receding-horizon controller

config_class!(
    /// Horizon, sampling and per-step costs of the MPPI follow-ahead controller (see
    /// `src/follow/mppi.rs`).
    PyControllerConfig = "ControllerConfig" over follow::ControllerConfig, errors follow_err {
        /// Steps of dt: 20 is the 2 s prediction.
        horizon: usize,
        /// Command sequences sampled per iteration.
        samples: usize,
        iterations: usize,
        /// Steps between the knots the perturbations are drawn at.
        knot_every: usize,
        /// m/s.
        sigma_v: f64,
        /// rad/s.
        sigma_omega: f64,
        temperature: f64,
        /// m from the person's hip.
        distance: f64,
        /// Extra m per m/s of the person's predicted speed.
        speed_gain: f64,
        /// m: the wanted distance is clamped to [min_distance, max_distance].
        min_distance: f64,
        max_distance: f64,
        /// rad counter-clockwise from the person's heading (0 = ahead).
        bearing: f64,
        w_distance: f64,
        w_bearing: f64,
        w_reward: f64,
        w_heading: f64,
        w_smooth: f64,
        w_clearance: f64,
        discount: f64,
        /// m, hard: robot centre to every person's hip at the same step.
        min_clearance: f64,
        /// m, soft.
        safe_clearance: f64,
        /// m/s: both clearances grow with look-ahead time.
        clearance_growth: f64,
        /// Steps over which every person as observed now is kept clear of too.
        now_steps: usize,
        seed: usize,
        /// Threads the rollouts are split over (the same bits for every count).
        threads: usize,
    }
);

const CONTROLLER: follow::ControllerConfig = follow::ControllerConfig::DEFAULT;

/// The controller's answer: `command` to send now, the planned `commands` `(horizon, 2)` and
/// robot `path` `(horizon, 3)` (x, y, theta after each step), its cost, the smallest clearance
/// (m, less the growth of each step), and whether it kept the hard clearance. Unpacks as
/// `v, omega = solution`; pass it back as `warm` in the next period.
#[pyclass(module = "stpotr._core", name = "Solution", frozen)]
pub struct PySolution {
    inner: follow::Solution,
}

#[pymethods]
impl PySolution {
    #[getter]
    fn command(&self) -> PyCommand {
        PyCommand::from_rust(self.inner.command)
    }

    #[getter]
    fn v(&self) -> f64 {
        self.inner.command.v
    }

    #[getter]
    fn omega(&self) -> f64 {
        self.inner.command.omega
    }

    #[getter]
    fn commands<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let rows: Vec<Vec<f64>> = self
            .inner
            .commands
            .iter()
            .map(|c| vec![c.v, c.omega])
            .collect();
        PyArray2::from_vec2(py, &rows).map_err(|e| PyValueError::new_err(e.to_string()))
    }

    #[getter]
    fn path<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let rows: Vec<Vec<f64>> = self
            .inner
            .path
            .iter()
            .map(|s| vec![s.position.x, s.position.y, s.theta])
            .collect();
        PyArray2::from_vec2(py, &rows).map_err(|e| PyValueError::new_err(e.to_string()))
    }

    #[getter]
    fn cost(&self) -> f64 {
        self.inner.cost
    }

    #[getter]
    fn min_clearance(&self) -> f64 {
        self.inner.min_clearance
    }

    #[getter]
    fn feasible(&self) -> bool {
        self.inner.feasible
    }

    fn __iter__<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyIterator>> {
        self.command().__iter__(py)
    }

    fn __repr__(&self, py: Python<'_>) -> String {
        format!(
            "Solution(command={}, steps={}, cost={}, min_clearance={}, feasible={})",
            self.command().__repr__(py),
            self.inner.commands.len(),
            fmt(py, self.inner.cost),
            fmt(py, self.inner.min_clearance),
            if self.inner.feasible { "True" } else { "False" }
        )
    }
}

/// Where each person is observed now, one row per person (followed first): `(P, 2)` positions,
/// or `(P, 4)` positions and velocities (m/s); a single person may be a flat row.
fn now_from(
    array: &PyReadonlyArrayDyn<'_, f64>,
    people: usize,
) -> PyResult<Vec<(Point2<f64>, Vector2<f64>)>> {
    let shape = array.shape().to_vec();
    let width_ok = |w: usize| w == 2 || w == 4;
    let ok = (shape.len() == 2 && shape[0] == people && width_ok(shape[1]))
        || (people == 1 && shape.len() == 1 && width_ok(shape[0]));
    if !ok {
        return Err(PyValueError::new_err(format!(
            "now must have shape ({people}, 2) or ({people}, 4): one row per person, the followed \
             one first, x, y and optionally vx, vy; got {shape:?}"
        )));
    }
    let width = *shape.last().unwrap_or(&2);
    let data = owned(array)?;
    if let Some(i) = data.iter().position(|v| !v.is_finite()) {
        return Err(PyValueError::new_err(format!(
            "now contains NaN or infinite values at row {}",
            i / width
        )));
    }
    Ok(data
        .chunks_exact(width)
        .map(|p| {
            let v = if width == 4 {
                Vector2::new(p[2], p[3])
            } else {
                Vector2::zeros()
            };
            (Point2::new(p[0], p[1]), v)
        })
        .collect())
}

/// Receding-horizon follow-ahead (MPPI): every period it optimises the robot's commands over
/// the horizon against the follow pose around the person predicted for *each* step, keeping
/// clear of every predicted person. Deterministic (a fixed seed per call); immutable and
/// shareable between threads; `control` releases the GIL.
#[pyclass(module = "stpotr._core", name = "Controller", frozen)]
pub struct PyController {
    inner: follow::Controller,
}

#[pymethods]
impl PyController {
    #[new]
    #[pyo3(signature = (limits = None, config = None, dt = DT))]
    fn new(
        limits: Option<PyLimits>,
        config: Option<PyControllerConfig>,
        dt: f64,
    ) -> PyResult<Self> {
        let drive = follow::DiffDrive::new(limits_arg(limits), dt).map_err(follow_err)?;
        let config = config.map_or(CONTROLLER, |c| c.inner);
        let inner = follow::Controller::new(drive, config).map_err(follow_err)?;
        Ok(Self { inner })
    }

    /// Choose the command to send now. `predicted`: the followed person's joints for steps
    /// 1..K, `(K, 17, 3)` (their hip and heading per step; fewer than `horizon` frames hold the
    /// last). `previous`: the command executed in the last period. `others`: other people to
    /// keep clear of, each `(K, 17, 3)`, `(K, 2)` or `(K, 3)`. `now`: `(1 + len(others), 2)`
    /// where each person is observed now (default: their first predicted position), or
    /// `(1 + len(others), 4)` with their observed velocity too: over the first `now_steps`
    /// every person so observed, carried on at that velocity, is kept clear of.
    /// `previous_heading`: the followed person's last heading, for frames whose hips give
    /// none. `warm`: the last period's `Solution`.
    #[pyo3(signature = (
        state, predicted, previous = None, *, others = Vec::new(), now = None,
        previous_heading = None, warm = None
    ))]
    #[allow(clippy::too_many_arguments)]
    fn control(
        &self,
        py: Python<'_>,
        state: &Bound<'_, PyAny>,
        predicted: &Bound<'_, PyAny>,
        previous: Option<&Bound<'_, PyAny>>,
        others: Vec<Bound<'_, PyAny>>,
        now: Option<&Bound<'_, PyAny>>,
        previous_heading: Option<f64>,
        warm: Option<PyRef<'_, PySolution>>,
    ) -> PyResult<PySolution> {
        let frames = frames_from(&real_array(predicted, "predicted")?, "predicted")?;
        if let Some(p) = previous_heading {
            follow::finite("previous_heading", p).map_err(follow_err)?;
        }
        let mut tracks = Vec::with_capacity(others.len());
        for (i, o) in others.iter().enumerate() {
            let arr = real_array(o, &format!("others[{i}]"))?;
            tracks.push(
                humans_from(&arr)
                    .map_err(|e| PyValueError::new_err(format!("others[{i}]: {}", e.value(py))))?,
            );
        }
        let nows = match now {
            Some(n) => now_from(&real_array(n, "now")?, 1 + others.len())?,
            None => std::iter::once(Point2::new(
                frames[0][follow::HIP].x,
                frames[0][follow::HIP].y,
            ))
            .chain(tracks.iter().map(|t| t[0]))
            .map(|p| (p, Vector2::zeros()))
            .collect(),
        };
        let mut people = Vec::with_capacity(1 + tracks.len());
        let mut followed = follow::Person::followed(&frames, nows[0].0, previous_heading, &HEADING);
        followed.velocity = nows[0].1;
        people.push(followed);
        for (t, (now, velocity)) in tracks.into_iter().zip(&nows[1..]) {
            people.push(follow::Person {
                positions: t,
                headings: Vec::new(),
                now: *now,
                velocity: *velocity,
            });
        }
        let state = state_arg(state)?;
        let previous = match previous {
            Some(p) => command_arg(p, "previous")?,
            None => follow::Command::new(0.0, 0.0),
        };
        let warm: Option<Vec<follow::Command>> = warm.map(|w| w.inner.commands.clone());
        let controller = self.inner;
        let inner = py
            .detach(|| controller.control(state, previous, &people, warm.as_deref()))
            .map_err(follow_err)?;
        Ok(PySolution { inner })
    }

    fn __repr__(&self, py: Python<'_>) -> String {
        format!(
            "Controller(limits={}, config={}, dt={})",
            self.limits().__repr__(py),
            self.config().__repr__(py),
            fmt(py, self.inner.drive.dt)
        )
    }
}

/// LBGP's per-step follow-ahead reward for a robot `distance` m from the person and
/// `bearing_deg` degrees from the wanted bearing; in [-1, 1].
#[pyfunction]
fn lbgp_reward(distance: f64, bearing_deg: f64) -> f64 {
    follow::lbgp_reward(distance, bearing_deg)
}

/// LBGP's bonus zone: 1-2 m away and within 25 degrees of the wanted bearing.
#[pyfunction]
fn in_zone(distance: f64, bearing_deg: f64) -> bool {
    follow::in_zone(distance, bearing_deg)
}

/// The getters `Planner` and `Controller` share over their drive and config (a second
/// `#[pymethods]` block of each class).
macro_rules! drive_getters {
    ($py:ty, $config:ty) => {
        #[pymethods]
        impl $py {
            #[getter]
            fn limits(&self) -> PyLimits {
                self.inner.drive.limits.into()
            }

            #[getter]
            fn config(&self) -> $config {
                self.inner.config.into()
            }

            #[getter]
            fn dt(&self) -> f64 {
                self.inner.drive.dt
            }

            #[getter]
            fn horizon(&self) -> usize {
                self.inner.config.horizon
            }

            /// The robot model it rolls out.
            #[getter]
            fn drive(&self) -> PyDiffDrive {
                PyDiffDrive {
                    inner: self.inner.drive,
                }
            }
        }
    };
}

drive_getters!(PyPlanner, PyPlannerConfig);
drive_getters!(PyController, PyControllerConfig);

pub fn add(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyControllerConfig>()?;
    m.add_class::<PySolution>()?;
    m.add_class::<PyController>()?;
    m.add_function(wrap_pyfunction!(lbgp_reward, m)?)?;
    m.add_function(wrap_pyfunction!(in_zone, m)?)?;
    m.add_class::<PyRobotState>()?;
    m.add_class::<PyCommand>()?;
    m.add_class::<PyLimits>()?;
    m.add_class::<PyDiffDrive>()?;
    m.add_class::<PyGoalConfig>()?;
    m.add_class::<PyGoal>()?;
    m.add_class::<PyPlannerConfig>()?;
    m.add_class::<PyPlan>()?;
    m.add_class::<PyPlanner>()?;
    m.add_function(wrap_pyfunction!(heading, m)?)?;
    m.add_function(wrap_pyfunction!(heading_with_source, m)?)?;
    m.add_function(wrap_pyfunction!(goal_pose, m)?)?;
    m.add_function(wrap_pyfunction!(diff_drive_step, m)?)?;
    Ok(())
}
