//! Where the robot should be: the human's heading from a (predicted) frame and the goal pose
//! `distance` ahead of, beside, or at any angle around that human.

use nalgebra::{Point2, Point3, Vector2};

use super::{
    at_least, bounds, finite, finite_result, within, FollowError, HIP, LEFT_HIP, N_JOINTS,
    RIGHT_HIP,
};

/// One frame of world-frame joints (Human3.6M order, z up, metres).
pub type Joints = [Point3<f64>; N_JOINTS];

/// Ground-plane projection of a point.
fn ground(p: &Point3<f64>) -> Point2<f64> {
    Point2::new(p.x, p.y)
}

/// How the heading falls back when the hip line is unreliable.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HeadingConfig {
    /// Below this ground-plane hip width (m) the hip line's direction is noise.
    pub min_hip_width: f64,
    /// Below this hip ground speed (m/s) the velocity's direction is noise.
    pub min_speed: f64,
    /// Seconds between frames.
    pub dt: f64,
}

impl HeadingConfig {
    /// The default (a `const`, so the Python bindings' defaults are this one value).
    pub const DEFAULT: Self = Self {
        min_hip_width: 0.05,
        min_speed: 0.15,
        dt: crate::skeleton::DT,
    };
}

default_is_const!(HeadingConfig);

impl HeadingConfig {
    pub fn check(&self) -> Result<(), FollowError> {
        at_least("min_hip_width", self.min_hip_width, 0.0, true)?;
        within("min_hip_width", self.min_hip_width, 0.0, bounds::DISTANCE)?;
        at_least("min_speed", self.min_speed, 0.0, true)?;
        within("min_speed", self.min_speed, 0.0, bounds::SPEED)?;
        within("dt", self.dt, bounds::DT.0, bounds::DT.1)?;
        Ok(())
    }
}

/// Which cue gave the heading.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum HeadingSource {
    HipLine,
    Velocity,
    Previous,
    /// Nothing usable and no previous heading: 0 (facing +x).
    Default,
}

/// The forward direction of the right-hip -> left-hip line turned -90 degrees (a person facing
/// +x has the left hip at +y), or `None` when the hips nearly coincide on the ground plane.
pub fn hip_line_heading(joints: &Joints, min_hip_width: f64) -> Option<f64> {
    let across = ground(&joints[LEFT_HIP]) - ground(&joints[RIGHT_HIP]);
    if across.norm() < min_hip_width {
        return None;
    }
    Some((-across.x).atan2(across.y))
}

/// Heading of `frames[index]`: the hip line; else the hip's ground velocity into that frame (or
/// out of it, for the first frame); else `previous`; else 0.
pub fn heading(
    frames: &[Joints],
    index: usize,
    previous: Option<f64>,
    cfg: &HeadingConfig,
) -> (f64, HeadingSource) {
    let Some(frame) = frames.get(index) else {
        return previous.map_or((0.0, HeadingSource::Default), |p| {
            (p, HeadingSource::Previous)
        });
    };
    if let Some(h) = hip_line_heading(frame, cfg.min_hip_width) {
        return (h, HeadingSource::HipLine);
    }
    let pair = if index > 0 {
        Some((index - 1, index))
    } else if frames.len() > 1 {
        Some((0, 1))
    } else {
        None
    };
    if let Some((a, b)) = pair {
        let v: Vector2<f64> = ground(&frames[b][HIP]) - ground(&frames[a][HIP]);
        if v.norm() >= cfg.min_speed * cfg.dt {
            return (v.y.atan2(v.x), HeadingSource::Velocity);
        }
    }
    match previous {
        Some(p) => (p, HeadingSource::Previous),
        None => (0.0, HeadingSource::Default),
    }
}

/// Where around the human the goal sits.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum GoalMode {
    Ahead,
    BesideLeft,
    BesideRight,
    /// Radians counter-clockwise from the human's heading (0 = ahead, pi/2 = left).
    Angle(f64),
}

impl GoalMode {
    pub fn angle(&self) -> f64 {
        use std::f64::consts::FRAC_PI_2;
        match *self {
            GoalMode::Ahead => 0.0,
            GoalMode::BesideLeft => FRAC_PI_2,
            GoalMode::BesideRight => -FRAC_PI_2,
            GoalMode::Angle(a) => a,
        }
    }
}

/// The goal's placement. Distance `d = clamp(distance + speed_gain * speed, min, max)`, where
/// `speed` is the human's mean ground speed over the given frames.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GoalConfig {
    pub distance: f64,
    /// Seconds: extra metres per m/s of walking speed (0 = fixed distance).
    pub speed_gain: f64,
    pub min_distance: f64,
    pub max_distance: f64,
    pub mode: GoalMode,
    /// Which frame to place the goal on; `None` = the last.
    pub frame: Option<usize>,
    pub heading: HeadingConfig,
}

impl GoalConfig {
    /// The default (a `const`, so the Python bindings' defaults are this one value).
    pub const DEFAULT: Self = Self {
        // 0.1 m beyond LBGP's reward's peak: on the held-out walkers it kept the robot clear of
        // people a quarter more often for 1 % of the reward (round FF of the selection log).
        distance: 1.6,
        speed_gain: 0.0,
        min_distance: 0.5,
        max_distance: 4.0,
        mode: GoalMode::Ahead,
        frame: None,
        heading: HeadingConfig::DEFAULT,
    };
}

default_is_const!(GoalConfig);

impl GoalConfig {
    pub fn check(&self) -> Result<(), FollowError> {
        at_least("distance", self.distance, 0.0, true)?;
        within("distance", self.distance, 0.0, bounds::DISTANCE)?;
        within(
            "speed_gain",
            self.speed_gain,
            -bounds::WEIGHT,
            bounds::WEIGHT,
        )?;
        within("min_distance", self.min_distance, 0.0, bounds::DISTANCE)?;
        at_least("max_distance", self.max_distance, self.min_distance, false)?;
        within("max_distance", self.max_distance, 0.0, bounds::DISTANCE)?;
        finite("mode angle", self.mode.angle())?;
        self.heading.check()
    }
}

/// A goal pose and what it was made from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Goal {
    /// Where the robot should be.
    pub position: Point2<f64>,
    /// Which way it should face: the human's heading.
    pub theta: f64,
    /// The human's hip on the ground plane at the goal's frame.
    pub human: Point2<f64>,
    pub human_heading: f64,
    pub heading_source: HeadingSource,
    /// Mean ground speed of the hip over the frames, m/s.
    pub speed: f64,
    /// The distance used, m.
    pub distance: f64,
    /// The frame index the goal was placed on.
    pub frame: usize,
}

/// Checks a frame sequence: non-empty, every coordinate finite.
pub fn check_frames(frames: &[Joints]) -> Result<(), FollowError> {
    if frames.is_empty() {
        return Err(FollowError::Shape(
            "need at least one frame of joints".into(),
        ));
    }
    for (f, joints) in frames.iter().enumerate() {
        if let Some(j) = joints.iter().position(|p| !p.iter().all(|v| v.is_finite())) {
            return Err(FollowError::NonFiniteJoint { frame: f, joint: j });
        }
        if let Some(j) = joints
            .iter()
            .position(|p| !p.iter().all(|v| v.abs() <= bounds::POSITION))
        {
            let value = joints[j]
                .iter()
                .copied()
                .fold(0.0, |a: f64, v| a.max(v.abs()));
            return Err(FollowError::JointRange {
                frame: f,
                joint: j,
                value,
            });
        }
    }
    Ok(())
}

/// Mean ground speed of the hip along the frames (0 for a single frame).
pub fn walking_speed(frames: &[Joints], dt: f64) -> f64 {
    let hips: Vec<Point2<f64>> = frames.iter().map(|f| ground(&f[HIP])).collect();
    path_speed(&hips, dt)
}

/// Mean speed along ground points `dt` apart (0 for fewer than two).
pub(crate) fn path_speed(points: &[Point2<f64>], dt: f64) -> f64 {
    if points.len() < 2 {
        return 0.0;
    }
    let path: f64 = points.windows(2).map(|w| (w[1] - w[0]).norm()).sum();
    path / ((points.len() - 1) as f64 * dt)
}

/// The goal pose for a predicted (or observed) frame sequence.
pub fn goal_pose(
    frames: &[Joints],
    cfg: &GoalConfig,
    previous_heading: Option<f64>,
) -> Result<Goal, FollowError> {
    cfg.check()?;
    check_frames(frames)?;
    if let Some(p) = previous_heading {
        finite("previous_heading", p)?;
    }
    let frame = cfg.frame.unwrap_or(frames.len() - 1);
    if frame >= frames.len() {
        return Err(FollowError::Shape(format!(
            "goal frame {frame} is out of range for {} frames",
            frames.len()
        )));
    }
    let (h, source) = heading(frames, frame, previous_heading, &cfg.heading);
    let speed = walking_speed(frames, cfg.heading.dt);
    let distance =
        (cfg.distance + cfg.speed_gain * speed).clamp(cfg.min_distance, cfg.max_distance);
    let human = ground(&frames[frame][HIP]);
    let a = h + cfg.mode.angle();
    let position = human + Vector2::new(a.cos(), a.sin()) * distance;
    finite_result("goal", &[position.x, position.y, h, speed, distance])?;
    Ok(Goal {
        position,
        theta: h,
        human,
        human_heading: h,
        heading_source: source,
        speed,
        distance,
        frame,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::FRAC_PI_2;

    /// A standing skeleton at (x, y) facing `yaw` (hips 0.2 m apart).
    fn standing(x: f64, y: f64, yaw: f64) -> Joints {
        let mut j = [Point3::new(x, y, 0.9); N_JOINTS];
        let left = Vector2::new(-yaw.sin(), yaw.cos()) * 0.1;
        j[LEFT_HIP] = Point3::new(x + left.x, y + left.y, 0.9);
        j[RIGHT_HIP] = Point3::new(x - left.x, y - left.y, 0.9);
        j
    }

    #[test]
    fn heading_of_known_skeleton() {
        let cfg = HeadingConfig::default();
        for yaw in [0.0, 0.4, FRAC_PI_2, 2.5, -2.0] {
            let (h, src) = heading(&[standing(1.0, 2.0, yaw)], 0, None, &cfg);
            assert_eq!(src, HeadingSource::HipLine);
            assert!(super::super::wrap_angle(h - yaw).abs() < 1e-12, "{yaw} {h}");
        }
        // Facing +x: left hip at +y.
        let j = standing(0.0, 0.0, 0.0);
        assert!(j[LEFT_HIP].y > 0.0);
    }

    #[test]
    fn heading_falls_back_to_velocity_then_previous() {
        let cfg = HeadingConfig::default();
        let mut a = standing(0.0, 0.0, 0.0);
        let mut b = standing(0.0, 0.1, 0.0);
        // Hips stacked on the ground plane (e.g. lying sideways in the prediction).
        for j in [&mut a, &mut b] {
            j[LEFT_HIP] = j[HIP];
            j[RIGHT_HIP] = j[HIP] + nalgebra::Vector3::new(0.01, 0.0, 0.2);
        }
        let (h, src) = heading(&[a, b], 1, Some(3.0), &cfg);
        assert_eq!(src, HeadingSource::Velocity);
        assert!((h - FRAC_PI_2).abs() < 1e-12);
        let (h, src) = heading(&[a, b], 0, Some(3.0), &cfg);
        assert_eq!(src, HeadingSource::Velocity);
        assert!((h - FRAC_PI_2).abs() < 1e-12);
        let (h, src) = heading(&[a, a], 1, Some(3.0), &cfg);
        assert_eq!((h, src), (3.0, HeadingSource::Previous));
        assert_eq!(heading(&[a], 0, None, &cfg).1, HeadingSource::Default);
    }

    #[test]
    fn goal_in_each_mode() {
        let frames = [
            standing(0.0, 0.0, 0.0),
            standing(0.1, 0.0, 0.0),
            standing(0.2, 0.0, 0.0),
        ];
        let cases = [
            (GoalMode::Ahead, Point2::new(1.8, 0.0)),
            (GoalMode::BesideLeft, Point2::new(0.2, 1.6)),
            (GoalMode::BesideRight, Point2::new(0.2, -1.6)),
            (
                GoalMode::Angle(std::f64::consts::PI),
                Point2::new(-1.4, 0.0),
            ),
        ];
        for (mode, expect) in cases {
            let cfg = GoalConfig {
                mode,
                ..GoalConfig::default()
            };
            let g = goal_pose(&frames, &cfg, None).unwrap();
            assert!(
                (g.position - expect).norm() < 1e-12,
                "{mode:?} {:?}",
                g.position
            );
            assert_eq!(g.theta, 0.0);
            assert_eq!(g.frame, 2);
            assert!((g.speed - 1.0).abs() < 1e-12);
        }
        // A chosen frame, and a speed-dependent distance: 1.0 + 0.5 * 1 m/s.
        let cfg = GoalConfig {
            frame: Some(0),
            distance: 1.0,
            speed_gain: 0.5,
            ..GoalConfig::default()
        };
        let g = goal_pose(&frames, &cfg, None).unwrap();
        assert!((g.position - Point2::new(1.5, 0.0)).norm() < 1e-12);
        assert!((g.distance - 1.5).abs() < 1e-12);
    }

    #[test]
    fn goal_rejects_bad_input() {
        let f = [standing(0.0, 0.0, 0.0)];
        let neg = GoalConfig {
            distance: -1.0,
            ..GoalConfig::default()
        };
        assert!(goal_pose(&f, &neg, None).is_err());
        assert!(goal_pose(&[], &GoalConfig::default(), None).is_err());
        let late = GoalConfig {
            frame: Some(1),
            ..GoalConfig::default()
        };
        assert!(goal_pose(&f, &late, None).is_err());
        let mut nan = f;
        nan[0][3].z = f64::NAN;
        assert_eq!(
            goal_pose(&nan, &GoalConfig::default(), None),
            Err(FollowError::NonFiniteJoint { frame: 0, joint: 3 })
        );
    }
}
