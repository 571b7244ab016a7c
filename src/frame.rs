//! World frame <-> normalised model frame, in f64, step for step as `python/stpotr/train/frame.py` (the
//! specification): the same operations in the same order, so results agree to the last bit or
//! nearly so. That file says what each step is for: the canonical frame and the velocity prior the
//! network's output is a residual over (`slope`, `prior_gain`).
//!
//! Joint arrays are row-major `[frame][joint][xyz]`, 17 joints, z up, metres.

use serde::Deserialize;

use crate::config::{Config, Gains, POSE_PRIOR_FRAMES};
use crate::error::Error;

pub use crate::skeleton::N_JOINTS;
use crate::skeleton::{LEFT_HIP as LHIP, RIGHT_HIP as RHIP};
pub const N_POSE: usize = (N_JOINTS - 1) * 3;
/// Bounds of the statistics (model-frame metres): |mean| <= STATS_MAX, STATS_MIN_SCALE <= std
/// <= STATS_MAX. A file beyond them is corrupt.
pub const STATS_MAX: f64 = 100.0;
pub const STATS_MIN_SCALE: f64 = 1e-6;
/// A heading vector shorter than this (metres, summed over the observed frames) means the hips
/// give no direction: the rotation is the identity.
pub const MIN_HEADING: f64 = 1e-9;

/// Training-split z-score statistics of the model-frame pose (48) and trajectory (3).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Stats {
    pub pose_mean: Vec<f64>,
    pub pose_std: Vec<f64>,
    pub traj_mean: Vec<f64>,
    pub traj_std: Vec<f64>,
}

impl Stats {
    /// Parses the weights file's `stats` JSON and checks lengths, finiteness and std > 0.
    pub fn from_json(text: &str) -> Result<Stats, Error> {
        let stats: Stats = serde_json::from_str(text).map_err(|e| Error::Stats(e.to_string()))?;
        for (name, v, n, positive) in [
            ("pose_mean", &stats.pose_mean, N_POSE, false),
            ("pose_std", &stats.pose_std, N_POSE, true),
            ("traj_mean", &stats.traj_mean, 3, false),
            ("traj_std", &stats.traj_std, 3, true),
        ] {
            // Model-frame metres: means within a room, spreads between 1 um and 100 m.
            let (lo, hi) = if positive {
                (STATS_MIN_SCALE, STATS_MAX)
            } else {
                (-STATS_MAX, STATS_MAX)
            };
            if v.len() != n {
                return Err(Error::Stats(format!(
                    "{name} has {} values, expected {n}",
                    v.len()
                )));
            }
            if let Some(i) = v.iter().position(|x| !x.is_finite()) {
                return Err(Error::Stats(format!("{name}[{i}] is not finite")));
            }
            if let Some(i) = v.iter().position(|&x| !(lo..=hi).contains(&x)) {
                return Err(Error::Stats(format!(
                    "{name}[{i}] is {:e}, expected {lo:e} ..= {hi:e}",
                    v[i]
                )));
            }
        }
        Ok(stats)
    }

    pub fn identity() -> Stats {
        Stats {
            pose_mean: vec![0.0; N_POSE],
            pose_std: vec![1.0; N_POSE],
            traj_mean: vec![0.0; 3],
            traj_std: vec![1.0; 3],
        }
    }
}

/// Frames of velocity travelled by each of `n_out` output frames: sum of decay^i, i = 1..=k.
pub fn prior_gain(decay: f64, n_out: usize) -> Vec<f64> {
    let (mut acc, mut power) = (0.0, 1.0);
    (0..n_out)
        .map(|_| {
            power *= decay;
            acc += power;
            acc
        })
        .collect()
}

/// Least-squares velocity per frame over the last `frames` rows of `values` (rows of
/// `out.len()`), into `out`.
pub fn slope(values: &[f64], frames: usize, out: &mut [f64]) {
    let width = out.len();
    let rows = values.len() / width;
    let tail = &values[(rows - frames) * width..rows * width];
    let centre = (frames - 1) as f64 / 2.0;
    let mut tau2 = 0.0;
    for m in 0..frames {
        let tau = m as f64 - centre;
        tau2 += tau * tau;
    }
    for (d, o) in out.iter_mut().enumerate() {
        let mut mean = 0.0;
        for m in 0..frames {
            mean += tail[m * width + d];
        }
        mean /= frames as f64;
        let mut acc = 0.0;
        for m in 0..frames {
            acc += (m as f64 - centre) * (tail[m * width + d] - mean);
        }
        *o = acc / tau2;
    }
}

/// The canonical frame of one sample: translate by `-origin`, then rotate by the heading.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Frame {
    pub origin: [f64; 3],
    pub cos: f64,
    pub sin: f64,
}

impl Frame {
    /// The frame of one history (`frames * 17 * 3` values): origin = the last observed hip; with
    /// `canonical`, the heading (sum of left hip - right hip, turned -90 degrees) maps to +x.
    /// An empty history gives the identity frame.
    pub fn from_history(history: &[f64], canonical: bool) -> Frame {
        let frames = history.len() / (N_JOINTS * 3);
        if frames == 0 {
            return Frame {
                origin: [0.0; 3],
                cos: 1.0,
                sin: 0.0,
            };
        }
        let joint = |t: usize, j: usize, c: usize| history[(t * N_JOINTS + j) * 3 + c];
        let last = frames - 1;
        let origin = [joint(last, 0, 0), joint(last, 0, 1), joint(last, 0, 2)];
        let (mut cos, mut sin) = (1.0, 0.0);
        if canonical {
            let (mut rx, mut ry) = (0.0f64, 0.0f64);
            for t in 0..frames {
                rx += joint(t, LHIP, 0) - joint(t, RHIP, 0);
                ry += joint(t, LHIP, 1) - joint(t, RHIP, 1);
            }
            let (fx, fy) = (ry, -rx);
            let norm = (fx * fx + fy * fy).sqrt();
            if norm >= MIN_HEADING {
                cos = fx / norm;
                sin = fy / norm;
            }
        }
        Frame { origin, cos, sin }
    }

    /// World joints (`frames * 17 * 3`) -> un-normalised model frame: pose (`frames * 48`, joints
    /// 1..17 minus the hip) and trajectory (`frames * 3`, the hip).
    ///
    /// Panics if `pose` or `traj` is shorter than that.
    pub fn to_model(&self, joints: &[f64], pose: &mut [f64], traj: &mut [f64]) {
        let (c, s) = (self.cos, self.sin);
        let frames = joints.len() / (N_JOINTS * 3);
        for t in 0..frames {
            let mut q = [[0.0f64; 3]; N_JOINTS];
            for (j, qj) in q.iter_mut().enumerate() {
                let p = &joints[(t * N_JOINTS + j) * 3..][..3];
                let x = p[0] - self.origin[0];
                let y = p[1] - self.origin[1];
                let z = p[2] - self.origin[2];
                *qj = [c * x + s * y, -s * x + c * y, z];
            }
            traj[t * 3..][..3].copy_from_slice(&q[0]);
            for j in 1..N_JOINTS {
                for k in 0..3 {
                    pose[t * N_POSE + (j - 1) * 3 + k] = q[j][k] - q[0][k];
                }
            }
        }
    }

    /// World joints (`frames * 17 * 3`) -> the hip of each frame in the model frame (`frames * 3`),
    /// as [`Frame::to_model`]'s trajectory.
    pub fn hips_to_model(&self, joints: &[f64], traj: &mut [f64]) {
        let (c, s) = (self.cos, self.sin);
        for (p, q) in joints
            .chunks_exact(N_JOINTS * 3)
            .zip(traj.chunks_exact_mut(3))
        {
            let x = p[0] - self.origin[0];
            let y = p[1] - self.origin[1];
            let z = p[2] - self.origin[2];
            q.copy_from_slice(&[c * x + s * y, -s * x + c * y, z]);
        }
    }

    /// Un-normalised model-frame pose (`frames * 48`) and trajectory (`frames * 3`) -> world joints
    /// (`frames * 17 * 3`).
    ///
    /// Panics if `pose` or `joints` is shorter than that.
    pub fn to_world(&self, pose: &[f64], traj: &[f64], joints: &mut [f64]) {
        let (c, s) = (self.cos, self.sin);
        let frames = traj.len() / 3;
        for t in 0..frames {
            let hip = &traj[t * 3..][..3];
            for j in 0..N_JOINTS {
                let q: [f64; 3] = if j == 0 {
                    [hip[0], hip[1], hip[2]]
                } else {
                    let p = &pose[t * N_POSE + (j - 1) * 3..][..3];
                    [p[0] + hip[0], p[1] + hip[1], p[2] + hip[2]]
                };
                let w = &mut joints[(t * N_JOINTS + j) * 3..][..3];
                w[0] = (c * q[0] - s * q[1]) + self.origin[0];
                w[1] = (s * q[0] + c * q[1]) + self.origin[1];
                w[2] = q[2] + self.origin[2];
            }
        }
    }
}

/// z-score in place: `(x - mean) / std` per dimension (`values` holds whole rows of `mean.len()`).
pub fn normalise(values: &mut [f64], mean: &[f64], std: &[f64]) {
    for row in values.chunks_exact_mut(mean.len()) {
        for ((x, m), s) in row.iter_mut().zip(mean).zip(std) {
            *x = (*x - m) / s;
        }
    }
}

/// The inverse of [`normalise`]: `x * std + mean`.
pub fn denormalise(values: &mut [f64], mean: &[f64], std: &[f64]) {
    for row in values.chunks_exact_mut(mean.len()) {
        for ((x, m), s) in row.iter_mut().zip(mean).zip(std) {
            *x = *x * s + m;
        }
    }
}

/// The config's calibrated gains, else those its ramp and prior give (`recipe_gains`). An empty row: the residuals at weight 1 everywhere; no prior, no
/// last-interval velocity.
pub fn recipe_gains(cfg: &Config) -> Gains {
    if let Some(g) = &cfg.gains {
        return g.clone();
    }
    let prior = |decay: f64| {
        if decay > 0.0 {
            prior_gain(decay, cfg.n_out)
        } else {
            Vec::new()
        }
    };
    let ramp: Vec<f64> = if cfg.residual_ramp == 0 {
        Vec::new()
    } else {
        (0..cfg.n_out)
            .map(|k| ((k + 1) as f64 / cfg.residual_ramp as f64).min(1.0))
            .collect()
    };
    Gains {
        pose_residual: ramp.clone(),
        pose_prior: Vec::new(),
        hip_residual: ramp,
        hip_prior: prior(cfg.traj_prior_decay),
        hip_last: Vec::new(),
        hip_vertical: None,
        hip_history: None,
    }
}

/// What a model's frame steps read (`prepare`, `finish`): its config, gains and statistics, and
/// the frames a sample of its histories holds (the network sees the last `config.n_in`).
pub(crate) struct Steps<'a> {
    pub config: &'a Config,
    pub gains: &'a Gains,
    pub stats: &'a Stats,
    pub read: usize,
}

impl Steps<'_> {
    /// `prepare`: one sample's world history (`read` frames) -> its frame, the velocities its
    /// gains weigh, and the normalised model input (`pose`, `traj`: the last `n_in` frames).
    /// `hips` is scratch for every frame's hip (`read x 3`).
    pub(crate) fn prepare(
        &self,
        whole: &[f64],
        pose: &mut [f64],
        traj: &mut [f64],
        hips: &mut [f64],
    ) -> Prepared {
        let (n_in, s, g) = (self.config.n_in, self.stats, self.gains);
        let h = &whole[(self.read - n_in) * N_JOINTS * 3..];
        let frame = Frame::from_history(h, self.config.canonical_frame);
        frame.to_model(h, pose, traj);
        let mut prep = Prepared {
            frame,
            pose_v: [0.0; N_POSE],
            traj_v: [0.0; 3],
            last_v: [0.0; 3],
            vertical_v: [0.0; 3],
            history_v: [0.0; 3],
            last_pose: [0.0; N_POSE],
        };
        if g.hip_history.is_some() {
            frame.hips_to_model(whole, hips);
            slope(hips, self.read, &mut prep.history_v);
            prep.history_v[2] = 0.0;
        }
        prep.last_pose
            .copy_from_slice(&pose[(n_in - 1) * N_POSE..n_in * N_POSE]);
        if !g.pose_prior.is_empty() {
            slope(pose, POSE_PRIOR_FRAMES, &mut prep.pose_v);
        }
        if !g.hip_prior.is_empty() {
            slope(traj, self.config.prior_frames, &mut prep.traj_v);
            prep.traj_v[2] = 0.0; // the ground plane only
        }
        if !g.hip_last.is_empty() || g.hip_vertical.is_some() {
            slope(traj, 2, &mut prep.last_v);
            prep.vertical_v[2] = prep.last_v[2];
            prep.last_v[2] = 0.0;
        }
        normalise(pose, &s.pose_mean, &s.pose_std);
        normalise(traj, &s.traj_mean, &s.traj_std);
        prep
    }

    /// `finish`: the network's normalised output (`pose`, `traj`: `n_out` frames, overwritten)
    /// -> the world joints `out`, through the gains' terms.
    pub(crate) fn finish(
        &self,
        prep: &Prepared,
        pose: &mut [f64],
        traj: &mut [f64],
        out: &mut [f64],
    ) {
        let (s, g) = (self.stats, self.gains);
        denormalise(pose, &s.pose_mean, &s.pose_std);
        denormalise(traj, &s.traj_mean, &s.traj_std);
        for (row, &r) in pose.chunks_exact_mut(N_POSE).zip(&g.pose_residual) {
            for (x, last) in row.iter_mut().zip(&prep.last_pose) {
                *x = last + r * (*x - last);
            }
        }
        for (row, &r) in traj.chunks_exact_mut(3).zip(&g.hip_residual) {
            for x in row {
                *x *= r;
            }
        }
        add_velocity(pose, &g.pose_prior, &prep.pose_v);
        add_velocity(traj, &g.hip_prior, &prep.traj_v);
        add_velocity(traj, &g.hip_last, &prep.last_v);
        if let Some(v) = &g.hip_vertical {
            add_velocity(traj, v, &prep.vertical_v);
        }
        if let Some(v) = &g.hip_history {
            add_velocity(traj, v, &prep.history_v);
        }
        prep.frame.to_world(pose, traj, out);
    }
}

/// One sample's way back from the model frame: its frame and prior velocities.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Prepared {
    frame: Frame,
    pose_v: [f64; N_POSE],
    traj_v: [f64; 3],
    /// The hip's ground velocity over the last observed interval (calibrated gains only).
    last_v: [f64; 3],
    /// That interval's vertical velocity (`[0, 0, v_z]`; gains with a `hip_vertical` row only).
    vertical_v: [f64; 3],
    /// The hip's ground velocity over every frame read (gains with a `hip_history` row only).
    history_v: [f64; 3],
    /// The last observed pose, model frame: the base of the residual ramp.
    last_pose: [f64; N_POSE],
}

/// Row `k` of `rows` (frames of `v.len()` values) += `gains[k] v`, for the frames `gains` has.
fn add_velocity(rows: &mut [f64], gains: &[f64], v: &[f64]) {
    for (row, g) in rows.chunks_exact_mut(v.len()).zip(gains) {
        for (x, v) in row.iter_mut().zip(v) {
            *x += v * g;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A small deterministic generator so the tests need no crate.
    fn noise(seed: &mut u64) -> f64 {
        *seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((*seed >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
    }

    fn history(seed: u64, frames: usize) -> Vec<f64> {
        let mut s = seed;
        (0..frames * N_JOINTS * 3)
            .map(|_| noise(&mut s) * 2.0)
            .collect()
    }

    /// The frame of a 5-frame history and the history in it (pose, trajectory).
    fn in_model_frame(h: &[f64], canonical: bool) -> (Frame, Vec<f64>, Vec<f64>) {
        let f = Frame::from_history(h, canonical);
        let mut pose = vec![0.0; 5 * N_POSE];
        let mut traj = vec![0.0; 5 * 3];
        f.to_model(h, &mut pose, &mut traj);
        (f, pose, traj)
    }

    #[test]
    fn round_trip_is_identity() {
        for (seed, canonical) in [(1, true), (2, false), (3, true)] {
            let h = history(seed, 5);
            let (f, mut pose, mut traj) = in_model_frame(&h, canonical);
            let stats = Stats {
                pose_mean: (0..48).map(|i| i as f64 * 0.01).collect(),
                pose_std: (0..48).map(|i| 0.1 + i as f64 * 0.01).collect(),
                traj_mean: vec![0.1, -0.2, 0.3],
                traj_std: vec![0.5, 0.4, 0.3],
            };
            normalise(&mut pose, &stats.pose_mean, &stats.pose_std);
            normalise(&mut traj, &stats.traj_mean, &stats.traj_std);
            denormalise(&mut pose, &stats.pose_mean, &stats.pose_std);
            denormalise(&mut traj, &stats.traj_mean, &stats.traj_std);
            let mut back = vec![0.0; h.len()];
            f.to_world(&pose, &traj, &mut back);
            for (a, b) in h.iter().zip(&back) {
                assert!((a - b).abs() < 1e-12, "{a} vs {b}");
            }
        }
    }

    #[test]
    fn last_hip_is_origin() {
        let h = history(7, 5);
        let (_, _, traj) = in_model_frame(&h, true);
        assert_eq!(&traj[12..15], &[0.0, 0.0, 0.0]);
    }

    /// A person whose left hip is at -x of the right hip faces +y: the rotation is 90 degrees.
    #[test]
    fn facing_plus_y_rotates_90_degrees() {
        let mut h = vec![0.0; 5 * N_JOINTS * 3];
        for t in 0..5 {
            h[(t * N_JOINTS + RHIP) * 3] = 0.1;
            h[(t * N_JOINTS + LHIP) * 3] = -0.1;
        }
        let f = Frame::from_history(&h, true);
        assert!(
            (f.cos - 0.0).abs() < 1e-15 && (f.sin - 1.0).abs() < 1e-15,
            "{f:?}"
        );
        // A step forward along +y becomes a step along +x in the model frame.
        let mut joints = h.clone();
        joints[1] = 1.0;
        let mut pose = vec![0.0; 5 * N_POSE];
        let mut traj = vec![0.0; 15];
        f.to_model(&joints, &mut pose, &mut traj);
        assert!((traj[0] - 1.0).abs() < 1e-15 && traj[1].abs() < 1e-15);
    }

    #[test]
    fn degenerate_heading_is_identity() {
        let mut h = history(9, 5);
        for t in 0..5 {
            for k in 0..3 {
                let r = h[(t * N_JOINTS + RHIP) * 3 + k];
                h[(t * N_JOINTS + LHIP) * 3 + k] = r + if k < 2 { 1e-11 } else { 0.3 };
            }
        }
        let f = Frame::from_history(&h, true);
        assert_eq!((f.cos, f.sin), (1.0, 0.0));
        let off = Frame::from_history(&history(4, 5), false);
        assert_eq!((off.cos, off.sin), (1.0, 0.0));
    }

    #[test]
    fn slope_and_gain() {
        // Rows of 2 values moving at (0.5, -2) per frame plus an offset: the slope is exact.
        let values: Vec<f64> = (0..5)
            .flat_map(|t| [1.0 + 0.5 * t as f64, 3.0 - 2.0 * t as f64])
            .collect();
        for frames in 2..=5 {
            let mut v = [0.0; 2];
            slope(&values, frames, &mut v);
            assert!(
                (v[0] - 0.5).abs() < 1e-12 && (v[1] + 2.0).abs() < 1e-12,
                "{v:?}"
            );
        }
        assert_eq!(prior_gain(1.0, 4), vec![1.0, 2.0, 3.0, 4.0]);
        assert_eq!(prior_gain(0.0, 3), vec![0.0, 0.0, 0.0]);
        assert_eq!(prior_gain(0.5, 3), vec![0.5, 0.75, 0.875]);
    }

    #[test]
    fn stats_are_checked() {
        let ok = serde_json::json!({
            "pose_mean": vec![0.0; 48], "pose_std": vec![1.0; 48],
            "traj_mean": vec![0.0; 3], "traj_std": vec![1.0; 3],
        });
        assert_eq!(
            Stats::from_json(&ok.to_string()).unwrap(),
            Stats::identity()
        );
        let mut short = ok.clone();
        short["traj_std"] = serde_json::json!([1.0, 1.0]);
        assert!(Stats::from_json(&short.to_string())
            .unwrap_err()
            .to_string()
            .contains("traj_std"));
        let mut zero = ok.clone();
        zero["pose_std"][7] = serde_json::json!(0.0);
        assert!(Stats::from_json(&zero.to_string())
            .unwrap_err()
            .to_string()
            .contains("pose_std[7]"));
        let mut tiny = ok.clone();
        tiny["traj_std"][1] = serde_json::json!(1e-300);
        let mut huge = ok.clone();
        huge["pose_mean"][0] = serde_json::json!(1e300);
        for (bad, name) in [(tiny, "traj_std[1]"), (huge, "pose_mean[0]")] {
            let err = Stats::from_json(&bad.to_string()).unwrap_err().to_string();
            assert!(err.contains(name), "{err}");
        }
        assert!(Stats::from_json("{}").is_err());
        // Canonical bones lost their selection round: statistics naming bone lengths are refused.
        let mut bones = ok.clone();
        bones["bone_lengths"] = serde_json::json!(vec![0.2; 16]);
        assert!(Stats::from_json(&bones.to_string())
            .unwrap_err()
            .to_string()
            .contains("unknown field `bone_lengths`"));
    }
}
