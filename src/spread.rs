//! How sure a prediction is: per predicted frame, the hip's ground-plane covariance (m^2), each
//! joint's isotropic spread (m) and the facing's (rad), from features of the observed history and
//! the coefficients in a weights file's `spread` metadata. `python/stpotr/train/spread.py` fits
//! them and is the specification.

use serde::Deserialize;

use crate::error::Error;
use crate::follow::wrap_angle;
use crate::skeleton::{LEFT_HIP, N_JOINTS, RATE_HZ as RATE, RIGHT_HIP};

/// The features, in order: a constant, the hip's ground speed (m/s) and the hip line's turn rate
/// (rad/s) over the last `OBSERVED` frames, and how much that speed changed from the span before.
pub const FEATURES: [&str; 4] = ["bias", "speed", "turn", "speed_change"];
const F: usize = FEATURES.len();
/// Frames each feature's span covers (0.4 s at 10 Hz).
pub const OBSERVED: usize = 4;
/// Observed frames the features read.
pub const MIN_FRAMES: usize = 2 * OBSERVED + 1;
const FRAME: usize = N_JOINTS * 3;
/// The log-variances are clamped to +-this (e^50 m^2).
pub const LOG_VARIANCE: f64 = 50.0;

/// A calibrated region's size: the multiplier of the Gaussian one, and the radius (in units of
/// the reported spread) that covers each level.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct Regions<T> {
    hip: T,
    facing: T,
    joints: T,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct Betas {
    along: Vec<[f64; F]>,
    across: Vec<[f64; F]>,
    facing: Vec<[f64; F]>,
    joints: Vec<[[f64; F]; N_JOINTS]>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct Raw {
    features: Vec<String>,
    levels: Vec<f64>,
    reference: f64,
    beta: Betas,
    scale: Regions<Vec<f64>>,
    radius: Regions<Vec<Vec<f64>>>,
}

/// The spread of one predicted frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrameSpread {
    /// m^2, row-major (x, y).
    pub hip_cov: [[f64; 2]; 2],
    /// m, per joint (the same on every axis).
    pub joints: [f64; N_JOINTS],
    /// rad.
    pub facing: f64,
}

impl FrameSpread {
    /// Nothing yet: a buffer's fill before the spread is written.
    pub const ZERO: FrameSpread = FrameSpread {
        hip_cov: [[0.0; 2]; 2],
        joints: [0.0; N_JOINTS],
        facing: 0.0,
    };
}

/// Which calibrated region a radius is asked for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Region {
    Hip,
    Joints,
    Facing,
}

/// The hip-line heading of one frame (`17 * 3` values): the right-hip -> left-hip line on the
/// ground turned -90 degrees, as `stpotr.metrics.facing` (no fallback: coincident hips give 0,
/// still finite).
fn facing(frame: &[f64]) -> f64 {
    let (lx, ly) = (frame[3 * LEFT_HIP], frame[3 * LEFT_HIP + 1]);
    let (rx, ry) = (frame[3 * RIGHT_HIP], frame[3 * RIGHT_HIP + 1]);
    (-(lx - rx)).atan2(ly - ry)
}

/// A file's spread model, checked: `n_out` frames of coefficients, scales and radii.
#[derive(Debug, Clone)]
pub struct Spread {
    raw: Raw,
}

fn bad(why: impl Into<String>) -> Error {
    Error::Spread(why.into())
}

impl Spread {
    /// Parse and check a `spread` metadata entry for a model of `n_out` frames.
    pub fn from_json(text: &str, n_out: usize) -> Result<Spread, Error> {
        let raw: Raw = serde_json::from_str(text).map_err(|e| bad(e.to_string()))?;
        if raw.features != FEATURES {
            return Err(bad(format!(
                "features {:?}, expected {FEATURES:?}",
                raw.features
            )));
        }
        let l = raw.levels.len();
        let ordered = raw.levels.windows(2).all(|w| w[0] < w[1]);
        if l == 0 || !ordered || !raw.levels.iter().all(|v| *v > 0.0 && *v < 1.0) {
            return Err(bad("levels must increase within (0, 1)"));
        }
        if !raw.levels.contains(&raw.reference) {
            return Err(bad("the reference level must be one of the levels"));
        }
        let b = &raw.beta;
        let lengths = [
            b.along.len(),
            b.across.len(),
            b.facing.len(),
            b.joints.len(),
        ];
        let scales = [&raw.scale.hip, &raw.scale.facing, &raw.scale.joints];
        let radii = [&raw.radius.hip, &raw.radius.facing, &raw.radius.joints];
        if lengths.iter().any(|n| *n != n_out)
            || scales.iter().any(|s| s.len() != n_out)
            || radii
                .iter()
                .any(|r| r.len() != n_out || r.iter().any(|x| x.len() != l))
        {
            return Err(bad(format!(
                "every row needs {n_out} frames and {l} levels"
            )));
        }
        // Log-variances within +-50 (e^25 m: any finite input stays finite), positive scales.
        let betas = b.along.iter().chain(&b.across).chain(&b.facing).flatten();
        let joint_betas = b.joints.iter().flatten().flatten();
        if !betas
            .chain(joint_betas)
            .all(|v| v.is_finite() && v.abs() <= 50.0)
        {
            return Err(bad("coefficients must be finite, within +-50"));
        }
        let positive = scales.iter().flat_map(|s| s.iter());
        let radius = radii.iter().flat_map(|r| r.iter().flatten());
        if !positive
            .chain(radius)
            .all(|v| v.is_finite() && *v > 0.0 && *v < 1e6)
        {
            return Err(bad("scales and radii must be positive and finite"));
        }
        Ok(Spread { raw })
    }

    /// The calibrated levels a region's radius is known at.
    pub fn levels(&self) -> &[f64] {
        &self.raw.levels
    }

    /// Per frame, the radius (in units of the reported spread: the hip's Mahalanobis distance, a
    /// joint's or the facing's error over its spread) inside which `level` of the calibration
    /// windows fell; `None` for a level not calibrated.
    pub fn radius(&self, region: Region, level: f64) -> Option<Vec<f64>> {
        let i = self.raw.levels.iter().position(|l| *l == level)?;
        let r = match region {
            Region::Hip => &self.raw.radius.hip,
            Region::Joints => &self.raw.radius.joints,
            Region::Facing => &self.raw.radius.facing,
        };
        Some(r.iter().map(|row| row[i]).collect())
    }

    /// The features of one world-frame history of `frames` (>= MIN_FRAMES, as the model checks)
    /// frames, the newest last.
    pub(crate) fn features(history: &[f64], frames: usize) -> [f64; F] {
        let hip = |t: usize| {
            let f = &history[t * FRAME..];
            (f[0], f[1])
        };
        let facing = |t: usize| facing(&history[t * FRAME..]);
        let span = OBSERVED as f64 / RATE;
        let speed = |a: usize, b: usize| {
            let ((ax, ay), (bx, by)) = (hip(a), hip(b));
            (ax - bx).hypot(ay - by) / span
        };
        let (last, mid, first) = (frames - 1, frames - 1 - OBSERVED, frames - 1 - 2 * OBSERVED);
        let (now, before) = (speed(last, mid), speed(mid, first));
        let turn = wrap_angle(facing(last) - facing(mid)).abs() / span;
        [1.0, now, turn, (now - before).abs()]
    }

    /// The spread of each predicted frame from a history of `frames` (>= MIN_FRAMES) frames.
    pub(crate) fn predict_into(&self, history: &[f64], frames: usize, out: &mut [FrameSpread]) {
        let f = Self::features(history, frames);
        // Clamped: extreme (but accepted) input gives a huge spread, never an infinite one.
        let v = |beta: &[f64; F]| {
            let z: f64 = beta.iter().zip(&f).map(|(b, x)| b * x).sum();
            z.clamp(-LOG_VARIANCE, LOG_VARIANCE).exp()
        };
        let (s, c) = facing(&history[(frames - 1) * FRAME..]).sin_cos();
        let (b, scale) = (&self.raw.beta, &self.raw.scale);
        for (k, o) in out.iter_mut().enumerate() {
            let k2 = scale.hip[k] * scale.hip[k];
            let (va, vc) = (v(&b.along[k]) * k2, v(&b.across[k]) * k2);
            let xy = c * s * (va - vc);
            o.hip_cov = [[c * c * va + s * s * vc, xy], [xy, s * s * va + c * c * vc]];
            for (j, sigma) in o.joints.iter_mut().enumerate() {
                *sigma = v(&b.joints[k][j]).sqrt() * scale.joints[k];
            }
            o.facing = v(&b.facing[k]).sqrt() * scale.facing[k];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// One frame: variances 0.04 along, 0.01 across, 0.25 facing, 0.0004 per joint; scales 1.
    fn json(extra_bias: f64) -> String {
        let b = |v: f64| format!("[[{}, 0.0, 0.0, 0.0]]", v.ln() + extra_bias);
        let joints = format!(
            "[[{}]]",
            vec![format!("[{}, 0, 0, 0]", 0.0004f64.ln()); 17].join(",")
        );
        format!(
            r#"{{"features": ["bias", "speed", "turn", "speed_change"], "levels": [0.5, 0.9],
            "reference": 0.9, "beta": {{"along": {}, "across": {}, "facing": {}, "joints": {joints}}},
            "scale": {{"hip": [1.0], "facing": [1.0], "joints": [1.0]}},
            "radius": {{"hip": [[1.2, 2.1]], "facing": [[0.7, 1.6]], "joints": [[1.5, 2.5]]}}}}"#,
            b(0.04),
            b(0.01),
            b(0.25)
        )
    }

    fn standing(theta: f64) -> Vec<f64> {
        let mut h = vec![0.0; MIN_FRAMES * FRAME];
        for f in h.chunks_exact_mut(FRAME) {
            // Left hip 0.1 m to the person's left: facing theta.
            f[3 * LEFT_HIP] = -0.1 * theta.sin();
            f[3 * LEFT_HIP + 1] = 0.1 * theta.cos();
        }
        h
    }

    #[test]
    fn the_covariance_is_the_along_and_across_variances_turned_to_the_facing() {
        let s = Spread::from_json(&json(0.0), 1).unwrap();
        let mut out = [FrameSpread::ZERO];
        s.predict_into(&standing(0.0), MIN_FRAMES, &mut out);
        let c = out[0].hip_cov;
        assert!((c[0][0] - 0.04).abs() < 1e-12 && (c[1][1] - 0.01).abs() < 1e-12);
        assert!(c[0][1].abs() < 1e-12 && (out[0].facing - 0.5).abs() < 1e-12);
        assert!(out[0].joints.iter().all(|j| (j - 0.02).abs() < 1e-12));
        s.predict_into(&standing(std::f64::consts::FRAC_PI_2), MIN_FRAMES, &mut out);
        let c = out[0].hip_cov;
        assert!((c[0][0] - 0.01).abs() < 1e-12 && (c[1][1] - 0.04).abs() < 1e-12);
        assert_eq!(s.radius(Region::Facing, 0.9), Some(vec![1.6]));
        assert_eq!(s.radius(Region::Hip, 0.8), None);
    }

    #[test]
    fn a_bad_entry_is_refused() {
        assert!(Spread::from_json(&json(0.0), 2).is_err()); // frames
        assert!(Spread::from_json(&json(60.0), 1).is_err()); // beyond +-50
        assert!(Spread::from_json("{}", 1).is_err());
        let swapped = json(0.0).replace("[0.5, 0.9]", "[0.9, 0.5]");
        assert!(Spread::from_json(&swapped, 1).is_err());
    }
}
