//! Robot follow-ahead: from a predicted skeleton sequence to a differential-drive
//! command. `mppi` is the receding-horizon controller (the robot's commands optimised over the
//! horizon against the follow pose around the person predicted for each step, clear of every
//! person); `reward` is LBGP's per-step reward it weighs and the studies score; `diff_drive` is
//! the robot model and its limits; `goal` turns one predicted frame into the pose the robot
//! should reach (for a robot with a local planner of its own). Ground plane x-y of the z-up world frame, metres, radians,
//! seconds. Nothing here knows PyO3.

pub mod bound;
pub mod diff_drive;
pub mod goal;
pub mod mppi;
pub mod reward;

pub use bound::{BoundConfig, Rules, Truth};
pub use diff_drive::{Command, DiffDrive, Limits, RobotState};
pub use goal::{heading, hip_line_heading, Goal, GoalConfig, GoalMode, HeadingConfig, Joints};
pub use mppi::{observed_now, Controller, ControllerConfig, Person, Solution, NOW_VELOCITY_FRAMES};
pub use reward::{in_zone, lbgp_reward};

pub use crate::skeleton::{HIP, LEFT_HIP, N_JOINTS, RIGHT_HIP};

/// What is wrong with an argument of the follow-ahead functions.
#[derive(thiserror::Error, Debug, Clone, PartialEq)]
pub enum FollowError {
    #[error("{what} must be finite, got {value}")]
    NonFinite { what: String, value: f64 },

    #[error("{what} must be {rule}, got {value}")]
    OutOfRange {
        what: String,
        rule: String,
        value: f64,
    },

    #[error("{0}")]
    Shape(String),

    #[error("non-finite joint coordinate at frame {frame}, joint {joint}")]
    NonFiniteJoint { frame: usize, joint: usize },

    #[error("joint coordinate {value:e} at frame {frame}, joint {joint} is beyond +-1e9 m")]
    JointRange {
        frame: usize,
        joint: usize,
        value: f64,
    },

    #[error("the {0} came out non-finite; its inputs are too extreme to use")]
    NonFiniteResult(String),
}

/// Bounds every argument of the follow-ahead functions is checked against, so that no finite
/// input can overflow to a non-finite goal, plan or step (SI units).
pub mod bounds {
    /// Positions: joints, the robot, goals (m). UTM northings are ~1e7 m.
    pub const POSITION: f64 = 1e9;
    /// Distances and clearances (m).
    pub const DISTANCE: f64 = 1e3;
    /// Speeds (m/s) and turn rates (rad/s), limits and commands alike.
    pub const SPEED: f64 = 100.0;
    /// Accelerations (m/s^2, rad/s^2).
    pub const ACCEL: f64 = 1e4;
    /// Time steps (s).
    pub const DT: (f64, f64) = (1e-4, 100.0);
    /// Cost weights and gains.
    pub const WEIGHT: f64 = 1e6;
}

/// Checks that `value` is finite and within `lo..=hi`.
pub(crate) fn within(what: &str, value: f64, lo: f64, hi: f64) -> Result<f64, FollowError> {
    finite(what, value)?;
    if (lo..=hi).contains(&value) {
        Ok(value)
    } else {
        Err(FollowError::OutOfRange {
            what: what.to_string(),
            rule: format!("between {lo:e} and {hi:e}"),
            value,
        })
    }
}

/// A result that came out non-finite although every argument was in range: an error, never a
/// NaN handed to a robot.
pub(crate) fn finite_result(what: &str, values: &[f64]) -> Result<(), FollowError> {
    if values.iter().all(|v| v.is_finite()) {
        Ok(())
    } else {
        Err(FollowError::NonFiniteResult(what.to_string()))
    }
}

/// Checks that the count `n` is within `min..=max`.
pub(crate) fn count(what: &str, n: usize, min: usize, max: usize) -> Result<usize, FollowError> {
    if (min..=max).contains(&n) {
        Ok(n)
    } else {
        Err(FollowError::OutOfRange {
            what: what.to_string(),
            rule: format!("between {min} and {max}"),
            value: n as f64,
        })
    }
}

/// Checks that `value` is finite.
pub(crate) fn finite(what: &str, value: f64) -> Result<f64, FollowError> {
    if value.is_finite() {
        Ok(value)
    } else {
        Err(FollowError::NonFinite {
            what: what.to_string(),
            value,
        })
    }
}

/// Checks that `value` is finite and `>= min` (or `> min` when `strict`).
pub(crate) fn at_least(what: &str, value: f64, min: f64, strict: bool) -> Result<f64, FollowError> {
    finite(what, value)?;
    let ok = if strict { value > min } else { value >= min };
    if ok {
        Ok(value)
    } else {
        Err(FollowError::OutOfRange {
            what: what.to_string(),
            rule: format!("{} {min}", if strict { ">" } else { ">=" }),
            value,
        })
    }
}

/// Wraps an angle to (-pi, pi].
pub fn wrap_angle(a: f64) -> f64 {
    use std::f64::consts::{PI, TAU};
    let r = a.rem_euclid(TAU);
    if r > PI {
        r - TAU
    } else {
        r
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wrap_angle_range() {
        use std::f64::consts::PI;
        assert!((wrap_angle(3.0 * PI) - PI).abs() < 1e-12);
        assert!((wrap_angle(-PI) - PI).abs() < 1e-12);
        assert!((wrap_angle(0.5) - 0.5).abs() < 1e-15);
        assert!((wrap_angle(-0.5 - 4.0 * PI) + 0.5).abs() < 1e-12);
    }
}
