//! The differential-drive robot: state (x, y, theta), command (v, omega), the exact
//! constant-twist update, and TurtleBot2-class velocity and acceleration limits (LBGP's robot).

use nalgebra::{Point2, Vector2};

use super::{at_least, bounds, within, wrap_angle, FollowError};

/// Below this |omega dt| the closed form loses digits to cancellation: use its Taylor series.
const SMALL_TURN: f64 = 1e-3;

/// Robot pose on the ground plane; `theta` in (-pi, pi], 0 = facing +x.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RobotState {
    pub position: Point2<f64>,
    pub theta: f64,
}

impl RobotState {
    pub fn new(x: f64, y: f64, theta: f64) -> Self {
        Self {
            position: Point2::new(x, y),
            theta,
        }
    }

    pub fn check(&self) -> Result<(), FollowError> {
        let p = bounds::POSITION;
        within("robot x", self.position.x, -p, p)?;
        within("robot y", self.position.y, -p, p)?;
        within("robot theta", self.theta, -p, p)?;
        Ok(())
    }
}

/// Forward speed `v` (m/s) and turn rate `omega` (rad/s, positive = counter-clockwise).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Command {
    pub v: f64,
    pub omega: f64,
}

impl Command {
    pub fn new(v: f64, omega: f64) -> Self {
        Self { v, omega }
    }

    pub fn check(&self) -> Result<(), FollowError> {
        let s = bounds::SPEED;
        within("command v", self.v, -s, s)?;
        within("command omega", self.omega, -s, s)?;
        Ok(())
    }
}

/// Velocity and acceleration limits and the footprint radius of the robot.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Limits {
    /// Fastest forward speed, m/s (>= 0).
    pub v_max: f64,
    /// Fastest reverse speed as a non-positive number, m/s (0 forbids reversing).
    pub v_min: f64,
    /// Fastest turn in either direction, rad/s.
    pub omega_max: f64,
    /// Largest change of v per second, m/s^2 (> 0).
    pub accel_max: f64,
    /// Largest change of omega per second, rad/s^2 (> 0).
    pub alpha_max: f64,
    /// Footprint radius, m.
    pub radius: f64,
}

impl Limits {
    /// TurtleBot2-class values of the LBGP planner config.
    /// The default (a `const`, so the Python bindings' defaults are this one value).
    pub const DEFAULT: Self = Self {
        v_max: 0.8,
        v_min: -0.2,
        omega_max: 1.8,
        accel_max: 1.0,
        alpha_max: 2.0,
        radius: 0.2,
    };
}

default_is_const!(Limits);

impl Limits {
    pub fn check(&self) -> Result<(), FollowError> {
        let (s, a) = (bounds::SPEED, bounds::ACCEL);
        within("v_max", self.v_max, 0.0, s)?;
        within("v_min", self.v_min, -s, s)?;
        within("omega_max", self.omega_max, 0.0, s)?;
        within("accel_max", self.accel_max, 0.0, a)?;
        within("alpha_max", self.alpha_max, 0.0, a)?;
        within("radius", self.radius, 0.0, bounds::DISTANCE)?;
        if self.v_min > 0.0 {
            return Err(FollowError::OutOfRange {
                what: "v_min".into(),
                rule: "<= 0".into(),
                value: self.v_min,
            });
        }
        at_least("omega_max", self.omega_max, 0.0, false)?;
        at_least("accel_max", self.accel_max, 0.0, true)?;
        at_least("alpha_max", self.alpha_max, 0.0, true)?;
        at_least("radius", self.radius, 0.0, false)?;
        Ok(())
    }

    /// `desired` clamped to the velocity box, then to what is reachable from `previous` in `dt`.
    #[inline]
    pub fn reachable(&self, previous: Command, desired: Command, dt: f64) -> Command {
        let dv = self.accel_max * dt;
        let dw = self.alpha_max * dt;
        let v = desired.v.clamp(self.v_min, self.v_max);
        let w = desired.omega.clamp(-self.omega_max, self.omega_max);
        Command {
            v: (previous.v + (v - previous.v).clamp(-dv, dv)).clamp(self.v_min, self.v_max),
            omega: (previous.omega + (w - previous.omega).clamp(-dw, dw))
                .clamp(-self.omega_max, self.omega_max),
        }
    }
}

/// `sin(phi) / phi` and `(1 - cos(phi)) / phi`, stable at `phi -> 0`.
fn exact_turn_factors(phi: f64) -> (f64, f64) {
    if phi.abs() < SMALL_TURN {
        small_turn_factors(phi)
    } else {
        let half = (0.5 * phi).sin();
        (phi.sin() / phi, 2.0 * half * half / phi)
    }
}

/// Their Taylor series below `SMALL_TURN`.
fn small_turn_factors(phi: f64) -> (f64, f64) {
    let p2 = phi * phi;
    (
        1.0 - p2 / 6.0 + p2 * p2 / 120.0,
        phi * (0.5 - p2 / 24.0 + p2 * p2 / 720.0),
    )
}

/// The same factors from `sin(phi)` and `cos(phi)` already computed (a rollout's inner loop):
/// `1 - cos(phi)` loses relative digits as `phi` shrinks, about 1e-10 at `SMALL_TURN`.
pub(crate) fn turn_factors(phi: f64, sin_phi: f64, cos_phi: f64) -> (f64, f64) {
    if phi.abs() < SMALL_TURN {
        small_turn_factors(phi)
    } else {
        (sin_phi / phi, (1.0 - cos_phi) / phi)
    }
}

/// The exact pose after holding `cmd` for `dt`: an arc of radius v/omega (a line when omega = 0).
pub fn exact_step(state: RobotState, cmd: Command, dt: f64) -> RobotState {
    let phi = cmd.omega * dt;
    let (s, c) = exact_turn_factors(phi);
    // Body-frame displacement, then rotated into the world by the starting heading.
    let body = Vector2::new(cmd.v * dt * s, cmd.v * dt * c);
    let (sin_t, cos_t) = state.theta.sin_cos();
    let world = Vector2::new(
        cos_t * body.x - sin_t * body.y,
        sin_t * body.x + cos_t * body.y,
    );
    RobotState {
        position: state.position + world,
        theta: wrap_angle(state.theta + phi),
    }
}

/// The robot model: limits plus the control period.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DiffDrive {
    pub limits: Limits,
    pub dt: f64,
}

impl DiffDrive {
    /// The default (a `const`, so the Python bindings' defaults are this one value).
    pub const DEFAULT: Self = Self {
        limits: Limits::DEFAULT,
        dt: crate::skeleton::DT,
    };
}

default_is_const!(DiffDrive);

impl DiffDrive {
    pub fn new(limits: Limits, dt: f64) -> Result<Self, FollowError> {
        limits.check()?;
        within("dt", dt, bounds::DT.0, bounds::DT.1)?;
        Ok(Self { limits, dt })
    }

    /// The command actually executed when `desired` is asked for after `previous`.
    #[inline]
    pub fn limit(&self, previous: Command, desired: Command) -> Command {
        self.limits.reachable(previous, desired, self.dt)
    }

    /// One control period: limit the command, then move exactly. Returns the new state and the
    /// command executed.
    pub fn step(
        &self,
        state: RobotState,
        previous: Command,
        desired: Command,
    ) -> (RobotState, Command) {
        let cmd = self.limit(previous, desired);
        (exact_step(state, cmd, self.dt), cmd)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Many tiny Euler steps: converges to the exact arc.
    fn integrate(mut s: RobotState, cmd: Command, dt: f64, n: usize) -> RobotState {
        let h = dt / n as f64;
        for _ in 0..n {
            // Midpoint heading keeps the reference second-order accurate.
            let th = s.theta + 0.5 * cmd.omega * h;
            s.position += Vector2::new(th.cos(), th.sin()) * cmd.v * h;
            s.theta += cmd.omega * h;
        }
        s.theta = wrap_angle(s.theta);
        s
    }

    #[test]
    fn exact_matches_small_steps() {
        let start = RobotState::new(0.3, -1.2, 0.7);
        for &(v, w) in &[
            (0.5, 1.3),
            (0.8, -1.8),
            (-0.2, 0.4),
            (0.6, 1e-5),
            (0.6, 0.0),
            (0.0, 1.0),
        ] {
            let cmd = Command::new(v, w);
            let a = exact_step(start, cmd, 0.5);
            let b = integrate(start, cmd, 0.5, 20_000);
            assert!((a.position - b.position).norm() < 1e-8, "{v} {w}");
            assert!(wrap_angle(a.theta - b.theta).abs() < 1e-10);
        }
    }

    #[test]
    fn straight_line_limit_is_continuous() {
        let s = RobotState::new(0.0, 0.0, 0.3);
        let line = exact_step(s, Command::new(1.0, 0.0), 0.1);
        for w in [1e-12, 1e-9, 1e-6, 9.99e-3, 1.001e-2] {
            let arc = exact_step(s, Command::new(1.0, w), 0.1);
            assert!((arc.position - line.position).norm() < 0.1 * w + 1e-15);
        }
        // The series just below the threshold agrees with the closed form there.
        let phi: f64 = 0.999e-3;
        let (s, c) = exact_turn_factors(phi);
        assert!((s - phi.sin() / phi).abs() < 1e-15);
        assert!((c - (1.0 - phi.cos()) / phi).abs() < 1e-12);
    }

    #[test]
    fn limits_are_respected() {
        let dd = DiffDrive::default();
        let l = dd.limits;
        let mut prev = Command::default();
        for target in [(5.0, 9.0), (-5.0, -9.0), (0.3, 0.0), (0.8, 1.8)] {
            for _ in 0..40 {
                let c = dd.limit(prev, Command::new(target.0, target.1));
                assert!(c.v <= l.v_max && c.v >= l.v_min);
                assert!(c.omega.abs() <= l.omega_max);
                assert!((c.v - prev.v).abs() <= l.accel_max * dd.dt + 1e-12);
                assert!((c.omega - prev.omega).abs() <= l.alpha_max * dd.dt + 1e-12);
                prev = c;
            }
        }
        assert_eq!(prev, Command::new(0.8, 1.8));
    }

    #[test]
    fn bad_limits_are_rejected() {
        let bad = Limits {
            accel_max: -1.0,
            ..Limits::default()
        };
        assert!(DiffDrive::new(bad, 0.1).is_err());
        assert!(DiffDrive::new(Limits::default(), 0.0).is_err());
        let bad = Limits {
            v_max: f64::NAN,
            ..Limits::default()
        };
        assert!(bad.check().is_err());
    }
}
