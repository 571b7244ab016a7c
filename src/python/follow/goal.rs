//! `heading`, `GoalConfig`, `Goal` and `goal_pose`: where the robot should be around the person (`src/follow/goal.rs`).

use super::*;

/// `(T, 17, 3)` or `(17, 3)` float64 joints -> frames.
pub(super) fn frames_from(
    array: &PyReadonlyArrayDyn<'_, f64>,
    what: &str,
) -> PyResult<Vec<Joints>> {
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
    frames.extend(joints_of(&data));
    follow::goal::check_frames(&frames).map_err(follow_err)?;
    Ok(frames)
}

/// Frames of `17 * 3` values, row-major, as joints.
pub(super) fn joints_of(values: &[f64]) -> impl Iterator<Item = Joints> + '_ {
    values
        .chunks_exact(follow::N_JOINTS * 3)
        .map(|f| std::array::from_fn(|j| Point3::new(f[3 * j], f[3 * j + 1], f[3 * j + 2])))
}

/// A Python-style index (negative counts from the end) into `len` items.
pub(super) fn py_index(index: i64, len: usize, what: &str) -> PyResult<usize> {
    let n = len as i64;
    let i = if index < 0 { index + n } else { index };
    if i < 0 || i >= n {
        return Err(PyValueError::new_err(format!(
            "{what} {index} is out of range for {len} frames"
        )));
    }
    Ok(i as usize)
}

pub(super) fn source_name(source: follow::goal::HeadingSource) -> &'static str {
    use follow::goal::HeadingSource::*;
    match source {
        HipLine => "hip_line",
        Velocity => "velocity",
        Previous => "previous",
        Default => "default",
    }
}

pub(super) const HEADING: follow::HeadingConfig = follow::HeadingConfig::DEFAULT;
pub(super) const GOAL: follow::GoalConfig = follow::GoalConfig::DEFAULT;
pub(super) const MODES: &str = "('ahead', 'beside-left', 'beside-right')";

pub(super) fn heading_of(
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
        pub(super) fn $name(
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
pub(super) struct PyGoalConfig {
    inner: follow::GoalConfig,
    /// A Python index into the frames (resolved against each call's frames).
    frame: i64,
}

pub(super) fn mode_arg(mode: &Bound<'_, PyAny>) -> PyResult<follow::GoalMode> {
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

/// A goal pose and what it was made from. `step`: the control step the goal is meant for
/// (1 = 0.1 s from now); `frame` indexes the frames it was computed from; `heading_source` is
/// `hip_line`, `velocity`, `previous` or `default`.
#[pyclass(module = "stpotr._core", name = "Goal", frozen, eq, get_all)]
#[derive(Clone, PartialEq)]
pub(super) struct PyGoal {
    pub(super) x: f64,
    pub(super) y: f64,
    pub(super) theta: f64,
    pub(super) human_x: f64,
    pub(super) human_y: f64,
    pub(super) speed: f64,
    pub(super) distance: f64,
    pub(super) frame: usize,
    pub(super) step: i64,
    pub(super) heading_source: &'static str,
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
        /// `step_offset`: the control step of `joints[0]` (1 for a prediction that starts 0.1 s
        /// ahead; `1 - T` for an observed history whose last frame is now).
        #[pyfunction]
        #[pyo3(signature = (
            joints, distance = GOAL.distance, mode = None, *, previous_heading = None,
            step_offset = Int(1), $($p = $d),*
        ))]
        #[allow(clippy::too_many_arguments)]
        pub(super) fn goal_pose(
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
        self.goal_of(&frames, previous_heading, step_offset.0)
    }
}

impl PyGoalConfig {
    /// `goal` on checked frames.
    pub(super) fn goal_of(
        &self,
        frames: &[Joints],
        previous_heading: Option<f64>,
        step_offset: i64,
    ) -> PyResult<PyGoal> {
        let mut cfg = self.inner;
        cfg.frame = Some(py_index(self.frame, frames.len(), "frame")?);
        let g = follow::goal::goal_pose(frames, &cfg, previous_heading).map_err(follow_err)?;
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
                .checked_add(step_offset)
                .ok_or_else(|| PyValueError::new_err("step_offset is out of range"))?,
            heading_source: source_name(g.heading_source),
        })
    }
}
