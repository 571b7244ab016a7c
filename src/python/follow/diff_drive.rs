//! `Limits`, `DiffDrive` and `diff_drive_step`: the robot's limits and drive model (`src/follow/diff_drive.rs`).

use super::*;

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

pub(super) const LIMITS: follow::Limits = follow::Limits::DEFAULT;

pub(super) fn limits_arg(limits: Option<PyLimits>) -> follow::Limits {
    limits.map_or(LIMITS, |l| l.inner)
}

pub(super) const DT: f64 = follow::DiffDrive::DEFAULT.dt;

/// The robot model: limits and control period. `step` limits the command, then moves exactly.
#[pyclass(module = "stpotr._core", name = "DiffDrive", frozen, eq)]
#[derive(Clone, Copy, PartialEq)]
pub(super) struct PyDiffDrive {
    pub(super) inner: follow::DiffDrive,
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
pub(super) fn diff_drive_step(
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
