//! `ControllerConfig`, `Solution` and `Controller`: the receding-horizon controller (`src/follow/mppi.rs`).

use super::*;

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
        /// m/s^2 the person observed now may speed up by over those steps (their clearance grows).
        now_accel: f64,
        /// Cost of intrusion below safe_clearance from every person as observed now.
        w_now: f64,
        seed: usize,
        /// Threads the rollouts are split over (the same bits for every count).
        threads: usize,
    }
);

pub(super) const CONTROLLER: follow::ControllerConfig = follow::ControllerConfig::DEFAULT;

/// The controller's answer: `command` to send now, the planned `commands` `(horizon, 2)` and
/// robot `path` `(horizon, 3)` (x, y, theta after each step), its cost, the smallest clearance
/// (m, less the growth of each step), and whether it kept the hard clearance. Unpacks as
/// `v, omega = solution`; pass it back as `warm` in the next period.
#[pyclass(module = "stpotr._core", name = "Solution", frozen)]
pub(super) struct PySolution {
    pub(super) inner: follow::Solution,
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

/// A predicted person for steps 1..K: `(K, 17, 3)` joints (the hip is used; every joint must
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

/// Other people's predicted positions, each `(K, 17, 3)`, `(K, 2)` or `(K, 3)`, checked; an
/// error names the person (`others[i]`).
pub(super) fn tracks_from(
    py: Python<'_>,
    others: &[Bound<'_, PyAny>],
) -> PyResult<Vec<Vec<Point2<f64>>>> {
    others
        .iter()
        .enumerate()
        .map(|(i, o)| {
            let arr = real_array(o, &format!("others[{i}]"))?;
            humans_from(&arr)
                .map_err(|e| PyValueError::new_err(format!("others[{i}]: {}", e.value(py))))
        })
        .collect()
}

/// The controller's people: the followed one from their predicted frames (and
/// `previous_heading`), then the others' tracks; `nows` (and `margins`, where given) one per
/// person in the same order.
pub(super) fn people_of(
    frames: &[Joints],
    tracks: Vec<Vec<Point2<f64>>>,
    nows: &[(Point2<f64>, Vector2<f64>)],
    previous_heading: Option<f64>,
    margins: Vec<Vec<f64>>,
) -> Vec<follow::Person> {
    let mut people = Vec::with_capacity(1 + tracks.len());
    let mut followed = follow::Person::followed(frames, nows[0].0, previous_heading, &HEADING);
    followed.velocity = nows[0].1;
    people.push(followed);
    for (t, (now, velocity)) in tracks.into_iter().zip(&nows[1..]) {
        people.push(follow::Person {
            positions: t,
            headings: Vec::new(),
            now: *now,
            velocity: *velocity,
            margins: Vec::new(),
        });
    }
    for (person, m) in people.iter_mut().zip(margins) {
        person.margins = m;
    }
    people
}

/// One `(K,)` array of margins per person, `people` of them, each non-empty.
fn margins_from(arrays: &[Bound<'_, PyAny>], people: usize) -> PyResult<Vec<Vec<f64>>> {
    if arrays.len() != people {
        return Err(PyValueError::new_err(format!(
            "margins must hold one array per person ({people}, the followed one first), got {}",
            arrays.len()
        )));
    }
    arrays
        .iter()
        .enumerate()
        .map(|(i, a)| {
            let arr = real_array(a, &format!("margins[{i}]"))?;
            if arr.shape().len() != 1 || arr.shape()[0] == 0 {
                return Err(PyValueError::new_err(format!(
                    "margins[{i}] must have shape (K,) with K >= 1, got {:?}",
                    arr.shape()
                )));
            }
            owned(&arr)
        })
        .collect()
}

/// Where each person is observed now, one row per person (followed first): `(P, 2)` positions,
/// or `(P, 4)` positions and velocities (m/s); a single person may be a flat row.
pub(super) fn now_from(
    array: &PyReadonlyArrayDyn<'_, f64>,
    people: usize,
    what: &str,
    rows: &str,
) -> PyResult<Vec<(Point2<f64>, Vector2<f64>)>> {
    let shape = array.shape().to_vec();
    let width_ok = |w: usize| w == 2 || w == 4;
    let ok = (shape.len() == 2 && shape[0] == people && width_ok(shape[1]))
        || (people == 1 && shape.len() == 1 && width_ok(shape[0]));
    if !ok {
        return Err(PyValueError::new_err(format!(
            "{what} must have shape ({people}, 2) or ({people}, 4): one row per {rows}, x, y and \
             optionally vx, vy; got {shape:?}"
        )));
    }
    let width = *shape.last().unwrap_or(&2);
    let data = owned(array)?;
    if let Some(i) = data.iter().position(|v| !v.is_finite()) {
        return Err(PyValueError::new_err(format!(
            "{what} contains NaN or infinite values at row {}",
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
pub(super) struct PyController {
    inner: follow::Controller,
}

#[pymethods]
impl PyController {
    #[getter]
    fn limits(&self) -> PyLimits {
        self.inner.drive.limits.into()
    }

    #[getter]
    fn config(&self) -> PyControllerConfig {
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
    /// none. `warm`: the last period's `Solution`. `margins`: per person (the followed one
    /// first) the extra clearance (m) per step, `(K,)`, from how unsure their prediction is (a
    /// shorter list holds its last entry).
    #[pyo3(signature = (
        state, predicted, previous = None, *, others = Vec::new(), now = None,
        previous_heading = None, warm = None, margins = None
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
        margins: Option<Vec<Bound<'_, PyAny>>>,
    ) -> PyResult<PySolution> {
        let frames = frames_from(&real_array(predicted, "predicted")?, "predicted")?;
        if let Some(p) = previous_heading {
            follow::finite("previous_heading", p).map_err(follow_err)?;
        }
        let tracks = tracks_from(py, &others)?;
        let nows = match now {
            Some(n) => now_from(
                &real_array(n, "now")?,
                1 + others.len(),
                "now",
                "person, the followed one first",
            )?,
            None => std::iter::once(Point2::new(
                frames[0][follow::HIP].x,
                frames[0][follow::HIP].y,
            ))
            .chain(tracks.iter().map(|t| t[0]))
            .map(|p| (p, Vector2::zeros()))
            .collect(),
        };
        let state = state_arg(state)?;
        let previous = previous_arg(previous)?;
        let margins = match margins {
            Some(m) => margins_from(&m, 1 + others.len())?,
            None => Vec::new(),
        };
        let people = people_of(&frames, tracks, &nows, previous_heading, margins);
        self.solve(py, state, previous, &people, warm.as_deref())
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

impl PyController {
    /// `control` on checked people (`people_of`), the followed one first.
    pub(super) fn solve(
        &self,
        py: Python<'_>,
        state: follow::RobotState,
        previous: follow::Command,
        people: &[follow::Person],
        warm: Option<&PySolution>,
    ) -> PyResult<PySolution> {
        let warm = warm.map(|w| w.inner.commands.clone());
        let controller = self.inner;
        let inner = py
            .detach(|| controller.control(state, previous, people, warm.as_deref()))
            .map_err(follow_err)?;
        Ok(PySolution { inner })
    }
}
