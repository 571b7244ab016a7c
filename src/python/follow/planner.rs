//! `PlannerConfig`, `Plan` and `Planner`: the sampling planner (`src/follow/planner.rs`).

use super::*;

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

pub(super) const PLANNER: follow::PlannerConfig = follow::PlannerConfig::DEFAULT;

/// The planner's choice: `command` to send now, the rollout `target` it ramps to (held for
/// `hold` steps, then braking), its cost, the smallest predicted clearance (m), and whether it
/// kept the hard clearance. Unpacks as `v, omega = plan`.
#[pyclass(module = "stpotr._core", name = "Plan", frozen, eq, get_all)]
#[derive(Clone, PartialEq)]
pub(super) struct PyPlan {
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
pub(super) fn humans_from(array: &PyReadonlyArrayDyn<'_, f64>) -> PyResult<Vec<Point2<f64>>> {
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
pub(super) struct PyPlanner {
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
        let previous = previous_arg(previous)?;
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
        let previous = previous_arg(previous)?;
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

drive_getters!(PyPlanner, PyPlannerConfig);
