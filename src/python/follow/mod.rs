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

pub(super) fn follow_err(err: FollowError) -> PyErr {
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

/// The command executed in the last period, checked; at rest without one.
fn previous_arg(previous: Option<&Bound<'_, PyAny>>) -> PyResult<follow::Command> {
    previous.map_or(Ok(follow::Command::new(0.0, 0.0)), |p| {
        command_arg(p, "previous")
    })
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

mod bound;
mod diff_drive;
mod goal;
mod mppi;
mod reward;
mod step;

use bound::*;
use diff_drive::*;
use goal::*;
use mppi::*;
use reward::*;
use step::*;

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
    m.add_function(wrap_pyfunction!(heading, m)?)?;
    m.add_function(wrap_pyfunction!(heading_with_source, m)?)?;
    m.add_function(wrap_pyfunction!(goal_pose, m)?)?;
    m.add_function(wrap_pyfunction!(diff_drive_step, m)?)?;
    m.add_function(wrap_pyfunction!(clairvoyant_bound, m)?)?;
    m.add_function(wrap_pyfunction!(now_of, m)?)?;
    m.add_function(wrap_pyfunction!(follow_step, m)?)?;
    m.add_class::<PyFollowStep>()?;
    m.add("NOW_VELOCITY_FRAMES", follow::NOW_VELOCITY_FRAMES)?;
    Ok(())
}
