//! `now_of` and `follow_step`: a person as observed now, and one whole control step (the
//! tracker's history, the model's prediction, the goal and the controller's answer) in one call.

use numpy::{PyArray1, PyArray3, PyArrayDyn, PyArrayMethods};

use super::*;
use crate::python::tracker::{track_err, PyTracker};
use crate::python::{spread_arrays, to_py, PyModel};
use crate::tracker::FRAME;

/// The hips on the ground of observed frames `(T, 17, 3)`, T >= 1 (only the hips are read).
fn observed_hips(observed: &Bound<'_, PyAny>) -> PyResult<Vec<Point2<f64>>> {
    let a = real_array(observed, "observed")?;
    let shape = a.shape();
    if shape.len() != 3 || shape[0] < 1 || shape[1..] != [follow::N_JOINTS, 3] {
        return Err(PyValueError::new_err(format!(
            "observed must have shape (T, 17, 3) with T >= 1, got {shape:?}"
        )));
    }
    Ok(hips_of(&owned(&a)?))
}

/// The hip on the ground of each frame of `17 * 3` values.
fn hips_of(frames: &[f64]) -> Vec<Point2<f64>> {
    frames
        .chunks_exact(FRAME)
        .map(|f| Point2::new(f[3 * follow::HIP], f[3 * follow::HIP + 1]))
        .collect()
}

/// A person's row of `Controller.control`'s `now` from their observed frames `(T, 17, 3)`, the
/// last one now: the hip on the ground and its velocity over the last `frames` frames (m/s;
/// zero with fewer frames or `frames` 0), `dt` s apart.
#[pyfunction]
#[pyo3(signature = (observed, frames = Int(follow::NOW_VELOCITY_FRAMES as i64), dt = HEADING.dt))]
pub(super) fn now_of<'py>(
    py: Python<'py>,
    observed: &Bound<'_, PyAny>,
    frames: Int,
    dt: f64,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let frames = count("frames", frames.0)?;
    let (lo, hi) = follow::bounds::DT;
    if !(lo..=hi).contains(&dt) {
        return Err(PyValueError::new_err(format!(
            "dt must be from {lo} to {hi} s, got {dt}"
        )));
    }
    let (hip, v) =
        follow::observed_now(&observed_hips(observed)?, frames, dt).map_err(follow_err)?;
    Ok(PyArray1::from_vec(py, vec![hip.x, hip.y, v.x, v.y]))
}

/// One control step, one call: the tracker's history, `model`'s prediction from it, `goal`'s
/// pose and `controller`'s answer (`Controller.control` with the followed person observed now
/// from the history, `now_of`). The same bits as those calls one by one.
#[pyclass(module = "stpotr._core", name = "FollowStep", frozen)]
pub(super) struct PyFollowStep {
    joints: Py<PyArray3<f64>>,
    /// `(n_out, 2, 2)` m^2: the hip's ground covariance, where the model carries a spread.
    #[pyo3(get)]
    hip_cov: Option<Py<PyArrayDyn<f64>>>,
    /// `(n_out,)` rad: the facing's spread, where the model carries one.
    #[pyo3(get)]
    facing_spread: Option<Py<PyArrayDyn<f64>>>,
    #[pyo3(get)]
    goal: Py<PyGoal>,
    #[pyo3(get)]
    solution: Py<PySolution>,
}

#[pymethods]
impl PyFollowStep {
    /// `(n_out, 17, 3)`: the followed person's predicted joints.
    #[getter]
    fn joints(&self, py: Python<'_>) -> Py<PyArray3<f64>> {
        self.joints.clone_ref(py)
    }

    fn __repr__(&self, py: Python<'_>) -> PyResult<String> {
        Ok(format!(
            "FollowStep(goal={}, solution={})",
            self.goal.bind(py).repr()?,
            self.solution.bind(py).repr()?
        ))
    }
}

#[pyfunction]
#[pyo3(signature = (
    tracker, model, goal, controller, state, previous = None, *, others = Vec::new(),
    others_now = None, warm = None
))]
#[allow(clippy::too_many_arguments)]
pub(super) fn follow_step(
    py: Python<'_>,
    tracker: &Bound<'_, PyTracker>,
    model: &Bound<'_, PyModel>,
    goal: PyRef<'_, PyGoalConfig>,
    controller: PyRef<'_, PyController>,
    state: &Bound<'_, PyAny>,
    previous: Option<&Bound<'_, PyAny>>,
    others: Vec<Bound<'_, PyAny>>,
    others_now: Option<&Bound<'_, PyAny>>,
    warm: Option<PyRef<'_, PySolution>>,
) -> PyResult<PyFollowStep> {
    let (model, threads) = (&model.get().inner, model.get().threads);
    let (n_in, n_out) = (model.history_frames(), model.n_out());
    let mut history = vec![0.0; n_in * FRAME];
    let dt = {
        let tr = tracker.get().lock();
        if tr.history_frames() != n_in {
            return Err(PyValueError::new_err(format!(
                "the tracker keeps {} frames, the model reads {n_in}",
                tr.history_frames()
            )));
        }
        tr.history_into(&mut history).map_err(track_err)?;
        tr.dt()
    };
    let state = state_arg(state)?;
    let previous = previous_arg(previous)?;
    let tracks = tracks_from(py, &others)?;
    let mut nows = vec![
        follow::observed_now(&hips_of(&history), follow::NOW_VELOCITY_FRAMES, dt)
            .map_err(follow_err)?,
    ];
    match others_now {
        Some(n) => {
            let array = real_array(n, "others_now")?;
            nows.extend(now_from(
                &array,
                tracks.len(),
                "others_now",
                "other person",
            )?)
        }
        None => nows.extend(tracks.iter().map(|t| (t[0], Vector2::zeros()))),
    }
    let mut predicted = vec![0.0; n_out * FRAME];
    py.detach(|| model.predict_into(&history, 1, threads, &mut predicted))
        .map_err(to_py)?;
    let frames: Vec<Joints> = joints_of(&predicted).collect();
    let goal = goal.goal_of(&frames, None, 1)?;
    let (hip_cov, facing_spread) = match model.spread() {
        Some(_) => {
            let mut out = vec![crate::spread::FrameSpread::ZERO; n_out];
            model
                .predict_spread_into(&history, 1, &mut out)
                .map_err(to_py)?;
            let (cov, _, facing) = spread_arrays(py, &out, &[n_out])?;
            (Some(cov.unbind()), Some(facing.unbind()))
        }
        None => (None, None),
    };
    let people = people_of(&frames, tracks, &nows, None, Vec::new());
    let solution = controller.solve(py, state, previous, &people, warm.as_deref())?;
    let joints = PyArray1::from_vec(py, predicted).reshape([n_out, follow::N_JOINTS, 3])?;
    Ok(PyFollowStep {
        joints: joints.unbind(),
        hip_cov,
        facing_spread,
        goal: Py::new(py, goal)?,
        solution: Py::new(py, solution)?,
    })
}
