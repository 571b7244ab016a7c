//! The model config: the same schema as `python/stpotr/train/model.py::Config`, parsed from the weights
//! file's `config` metadata. Every field is required and unknown fields are rejected, so a file
//! written by a different model version fails loudly instead of loading with wrong defaults.

use serde::{Deserialize, Serialize};

use crate::error::Error;

/// Where Shared Attention sends information (the paper's Table-2 ablations).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SharedAttention {
    /// Trajectory memory attends to the projected pose memory (the paper's model).
    PoseToTraj,
    /// Pose memory attends to the projected trajectory memory.
    TrajToPose,
    None,
}

/// Where the LayerNorms sit in the encoder and decoder layers.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Norm {
    Pre,
    Post,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Config {
    pub name: String,
    pub n_in: usize,
    pub n_out: usize,
    pub n_joints: usize,
    pub d_pose: usize,
    pub d_traj: usize,
    pub ffn_pose: usize,
    pub ffn_traj: usize,
    pub gcn_pose: usize,
    pub gcn_traj: usize,
    pub heads_pose: usize,
    pub heads_traj: usize,
    pub enc_layers: usize,
    pub dec_layers: usize,
    /// Training only: inference runs in eval mode, where dropout is the identity.
    pub dropout: f64,
    pub shared_attention: SharedAttention,
    pub end_attention: bool,
    pub norm: Norm,
    pub canonical_frame: bool,
    /// The hip is a residual over its ground-plane velocity damped by this per frame (0: over
    /// the hip held still, the paper's parameterisation; 1: constant velocity).
    #[serde(default)]
    pub traj_prior_decay: f64,
    /// The hip's velocity (the prior's, the gains' `hip_prior`) is a least-squares slope over
    /// this many last observed frames of the network's, `2..=n_in`.
    #[serde(default = "default_prior_frames")]
    pub prior_frames: usize,
    /// The network's residual grows linearly to full over this many output frames (0: off).
    #[serde(default)]
    pub residual_ramp: usize,
    /// Per-output-frame weights of the prediction's terms, fitted on validation data after
    /// training (`python/stpotr/train/calibrate.py`); they replace the ramp and the prior's gains. Absent
    /// in uncalibrated files.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub gains: Option<Gains>,
    /// Observed frames a prediction reads, `n_in..=MAX_IN_FRAMES`: the network and every term
    /// but the gains' `hip_history` see the last `n_in` of them. Absent: `n_in`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub history: Option<usize>,
    pub pe_alpha: f64,
    pub pe_beta: f64,
    pub ln_eps: f64,
    pub bn_eps: f64,
}

/// One weight per output frame for each term of the prediction (`python/stpotr/train/frame.py`):
///
/// ```text
/// pose_k = last + pose_residual_k (output_k - last) + pose_prior_k v_pose
/// hip_k = hip_residual_k output_k + hip_prior_k v_hip + hip_last_k v_last
///         [+ hip_vertical_k v_vertical] [+ hip_history_k v_history]
/// ```
///
/// `v_pose` / `v_hip`: the least-squares velocities over [`POSE_PRIOR_FRAMES`] / `prior_frames`
/// observed frames; `v_last`: the hip's over the last observed interval (ground plane for both);
/// `v_vertical`: that interval's vertical part (an optional row); `v_history`: the hip's
/// ground-plane least-squares velocity over every frame read ([`Config::history`]; optional).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Gains {
    /// Of the network's pose residual.
    pub pose_residual: Vec<f64>,
    /// Of the pose's least-squares velocity.
    pub pose_prior: Vec<f64>,
    /// Of the network's hip residual.
    pub hip_residual: Vec<f64>,
    /// Of the hip's least-squares velocity.
    pub hip_prior: Vec<f64>,
    /// Of the hip's last-interval velocity (constant velocity's).
    pub hip_last: Vec<f64>,
    /// Of the vertical part of that velocity; absent in files fitted without it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub hip_vertical: Option<Vec<f64>>,
    /// Of the hip's velocity over every frame read; absent in files fitted without it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub hip_history: Option<Vec<f64>>,
}

/// A gain beyond this is refused: a velocity weighed by more than a few times the frames it
/// travels is no calibration (the fitted ones are at most ~1.2 x the frame's number).
pub const MAX_GAIN: f64 = 1e3;

impl Gains {
    /// The rows with their names, in the file's order (the optional one where present).
    pub fn rows(&self) -> Vec<(&'static str, &[f64])> {
        let mut rows = vec![
            ("pose_residual", self.pose_residual.as_slice()),
            ("pose_prior", &self.pose_prior),
            ("hip_residual", &self.hip_residual),
            ("hip_prior", &self.hip_prior),
            ("hip_last", &self.hip_last),
        ];
        rows.extend(self.hip_vertical.as_deref().map(|r| ("hip_vertical", r)));
        rows.extend(self.hip_history.as_deref().map(|r| ("hip_history", r)));
        rows
    }
}

fn default_prior_frames() -> usize {
    2
}

/// The pose's least-squares velocity (the gains' `pose_prior` term) is fitted over this many last
/// observed frames.
pub const POSE_PRIOR_FRAMES: usize = 2;

/// Upper bounds that keep a hostile config from asking for absurd allocations or work (the
/// positional tables and the attention over frames depend on `n_in`/`n_out` alone, no tensor
/// shape bounds them) or overflowing shape arithmetic. Far above any real model: 6.4 s observed,
/// 25.6 s predicted at 10 Hz.
pub const MAX_IN_FRAMES: usize = 64;
pub const MAX_OUT_FRAMES: usize = 256;
const MAX_WIDTH: usize = 1 << 16;
const MAX_LAYERS: usize = 64;

/// The values a float field may take: `lo <= v` (`lo < v` where `open_lo`) and `v <= hi` (`<`
/// where `open_hi`). Every bound is finite in f32, so a value in range is too.
#[derive(Debug, Clone, Copy)]
pub struct Range {
    pub lo: f64,
    pub open_lo: bool,
    pub hi: f64,
    pub open_hi: bool,
}

impl Range {
    const fn closed(lo: f64, hi: f64) -> Range {
        Range {
            lo,
            open_lo: false,
            hi,
            open_hi: false,
        }
    }

    pub fn contains(&self, v: f64) -> bool {
        // false for NaN
        (if self.open_lo {
            v > self.lo
        } else {
            v >= self.lo
        }) && (if self.open_hi {
            v < self.hi
        } else {
            v <= self.hi
        })
    }

    fn check(&self, name: &str, v: f64) -> Result<(), Error> {
        if self.contains(v) {
            return Ok(());
        }
        let (lo, hi) = (
            if self.open_lo { "<" } else { "<=" },
            if self.open_hi { "<" } else { "<=" },
        );
        Err(Error::Config(format!(
            "{name} is {}, expected {} {lo} {name} {hi} {}",
            number(v),
            number(self.lo),
            number(self.hi)
        )))
    }
}

/// `v` as a person reads it: 1000, 0.5, 1e-12, 1e300 (not 301 digits).
fn number(v: f64) -> String {
    if v != 0.0 && !(1e-4..1e6).contains(&v.abs()) {
        format!("{v:e}")
    } else {
        format!("{v}")
    }
}

/// The positional encoding's angle scale (`model::positional_encoding`): 10 in the paper; far
/// above that the sinusoids of neighbouring frames are unrelated.
pub const PE_ALPHA: Range = Range {
    open_lo: true,
    ..Range::closed(0.0, 1e3)
};
/// Its frequency base: 500 in the paper, 1e4 in the original transformer; below 1 the
/// frequencies would rise with the channel.
pub const PE_BETA: Range = Range::closed(1.0, 1e6);
/// LayerNorm's and BatchNorm's epsilon (1e-5 in PyTorch): positive as an f32 and small beside a
/// unit variance.
pub const EPS: Range = Range {
    open_hi: true,
    ..Range::closed(1e-12, 1.0)
};
/// The prior's decay.
pub const UNIT: Range = Range::closed(0.0, 1.0);
pub const DROPOUT: Range = Range {
    open_hi: true,
    ..Range::closed(0.0, 1.0)
};

impl Config {
    /// Parses and validates the JSON that `Config.to_json` writes.
    pub fn from_json(text: &str) -> Result<Config, Error> {
        let cfg: Config = serde_json::from_str(text).map_err(|e| Error::Config(e.to_string()))?;
        cfg.validate()?;
        Ok(cfg)
    }

    /// JSON with the keys sorted, like `Config.to_json` (number formatting may differ, e.g.
    /// `1e-5` for Python's `1e-05`: compare parsed values, not strings).
    pub fn to_json(&self) -> String {
        // Through a `Value`, whose map keeps keys sorted. A struct of plain numbers, strings and
        // enums always serialises.
        serde_json::to_value(self)
            .map(|v| v.to_string())
            .unwrap_or_default()
    }

    /// Observed frames a prediction reads ([`Config::history`], else `n_in`).
    pub fn history(&self) -> usize {
        self.history.unwrap_or(self.n_in)
    }

    /// The number of pose joints (every joint but the hip).
    pub fn n_pose(&self) -> usize {
        self.n_joints - 1
    }

    pub fn validate(&self) -> Result<(), Error> {
        let bad = |msg: String| Err(Error::Config(msg));
        if self.n_joints != 17 {
            return bad(format!("n_joints is {}, expected 17", self.n_joints));
        }
        let count = |name: &str, v: usize, max: usize| {
            if v == 0 || v > max {
                return bad(format!("{name} is {v}, expected 1..={max}"));
            }
            Ok(())
        };
        count("n_in", self.n_in, MAX_IN_FRAMES)?;
        count("n_out", self.n_out, MAX_OUT_FRAMES)?;
        if let Some(h) = self.history {
            if !(self.n_in..=MAX_IN_FRAMES).contains(&h) {
                return bad(format!(
                    "history is {h}, expected {}..={MAX_IN_FRAMES} (n_in..)",
                    self.n_in
                ));
            }
        }
        count("enc_layers", self.enc_layers, MAX_LAYERS)?;
        count("dec_layers", self.dec_layers, MAX_LAYERS)?;
        for (branch, widths) in [
            (
                "pose",
                [self.d_pose, self.ffn_pose, self.gcn_pose, self.heads_pose],
            ),
            (
                "traj",
                [self.d_traj, self.ffn_traj, self.gcn_traj, self.heads_traj],
            ),
        ] {
            for (kind, v) in ["d", "ffn", "gcn", "heads"].into_iter().zip(widths) {
                count(&format!("{kind}_{branch}"), v, MAX_WIDTH)?;
            }
        }
        if !self.d_pose.is_multiple_of(self.heads_pose) {
            return bad(format!(
                "d_pose {} is not divisible by heads_pose {}",
                self.d_pose, self.heads_pose
            ));
        }
        if !self.d_traj.is_multiple_of(self.heads_traj) {
            return bad(format!(
                "d_traj {} is not divisible by heads_traj {}",
                self.d_traj, self.heads_traj
            ));
        }
        for (name, v, range) in [
            ("pe_alpha", self.pe_alpha, PE_ALPHA),
            ("pe_beta", self.pe_beta, PE_BETA),
            ("ln_eps", self.ln_eps, EPS),
            ("bn_eps", self.bn_eps, EPS),
            ("traj_prior_decay", self.traj_prior_decay, UNIT),
            ("dropout", self.dropout, DROPOUT),
        ] {
            range.check(name, v)?;
        }
        if !(2..=self.n_in).contains(&self.prior_frames) {
            return bad(format!(
                "prior_frames is {}, expected 2..={} (n_in)",
                self.prior_frames, self.n_in
            ));
        }
        if self.residual_ramp > self.n_out {
            return bad(format!(
                "residual_ramp is {}, expected 0..={} (n_out)",
                self.residual_ramp, self.n_out
            ));
        }
        if let Some(gains) = &self.gains {
            for (name, row) in gains.rows() {
                if row.len() != self.n_out {
                    return bad(format!(
                        "gains.{name} has {} values, expected {} (n_out)",
                        row.len(),
                        self.n_out
                    ));
                }
                if let Some(g) = row.iter().find(|g| !(g.is_finite() && g.abs() <= MAX_GAIN)) {
                    return bad(format!(
                        "gains.{name} holds {g}, expected finite values within +-{MAX_GAIN}"
                    ));
                }
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const SMALL: &str = r#"{"bn_eps": 1e-05, "canonical_frame": true, "d_pose": 128, "d_traj": 32,
        "dec_layers": 2, "dropout": 0.1, "enc_layers": 2, "end_attention": true, "ffn_pose": 256,
        "ffn_traj": 128, "gcn_pose": 64, "gcn_traj": 32, "heads_pose": 4, "heads_traj": 4,
        "ln_eps": 1e-05, "n_in": 5, "n_joints": 17, "n_out": 20, "name": "small", "norm": "pre",
        "pe_alpha": 10.0, "pe_beta": 500.0, "shared_attention": "pose_to_traj"}"#;

    #[test]
    fn parses_python_json_and_round_trips() {
        let cfg = Config::from_json(SMALL).unwrap();
        assert_eq!(cfg.d_pose, 128);
        assert_eq!(cfg.shared_attention, SharedAttention::PoseToTraj);
        assert_eq!(cfg.norm, Norm::Pre);
        assert_eq!(cfg.n_pose(), 16);
        assert_eq!(Config::from_json(&cfg.to_json()).unwrap(), cfg);
        let json = cfg.to_json();
        assert!(
            json.starts_with(r#"{"bn_eps":"#)
                && json.ends_with(r#""shared_attention":"pose_to_traj","traj_prior_decay":0.0}"#)
        );
    }

    #[test]
    fn model_frame_fields_default_to_the_paper_and_are_checked() {
        let cfg = Config::from_json(SMALL).unwrap();
        assert_eq!((cfg.traj_prior_decay, cfg.prior_frames), (0.0, 2));
        let with = SMALL.replace(
            "\"name\"",
            "\"traj_prior_decay\": 1.0, \"prior_frames\": 5, \"name\"",
        );
        let cfg = Config::from_json(&with).unwrap();
        assert!(cfg.traj_prior_decay == 1.0 && cfg.prior_frames == 5);
        for bad in [
            ("\"traj_prior_decay\": 1.5", "traj_prior_decay"),
            (
                "\"prior_frames\": 1",
                "prior_frames is 1, expected 2..=5 (n_in)",
            ),
            ("\"residual_ramp\": 21", "residual_ramp"),
            (
                "\"traj_prior_decay\": 1.0, \"history\": 10, \"prior_frames\": 6",
                "prior_frames is 6, expected 2..=5 (n_in)",
            ),
            // Options that lost their selection rounds are gone: a file naming one is refused.
            (
                "\"canonical_bones\": false",
                "unknown field `canonical_bones`",
            ),
            (
                "\"hip_derivatives\": true",
                "unknown field `hip_derivatives`",
            ),
            (
                "\"pose_residual_scale\": 1.0",
                "unknown field `pose_residual_scale`",
            ),
            (
                "\"pose_prior_decay\": 0.0",
                "unknown field `pose_prior_decay`",
            ),
        ] {
            let text = SMALL.replace("\"name\"", &format!("{}, \"name\"", bad.0));
            let err = Config::from_json(&text).unwrap_err().to_string();
            assert!(err.contains(bad.1), "{err}");
        }
    }

    fn gains_json(n: usize, last: &str) -> String {
        let row = vec!["0.5"; n].join(", ");
        format!(
            "\"gains\": {{\"pose_residual\": [{row}], \"pose_prior\": [{row}], \
             \"hip_residual\": [{row}], \"hip_prior\": [{row}], \"hip_last\": [{last}]}}, \
             \"prior_frames\": 5, \"name\""
        )
    }

    #[test]
    fn gains_are_optional_round_trip_and_are_checked() {
        assert!(Config::from_json(SMALL).unwrap().gains.is_none());
        assert!(!Config::from_json(SMALL)
            .unwrap()
            .to_json()
            .contains("gains"));
        let row = vec!["1.5"; 20].join(", ");
        let cfg = Config::from_json(&SMALL.replace("\"name\"", &gains_json(20, &row))).unwrap();
        let gains = cfg.gains.as_ref().unwrap();
        assert_eq!((gains.pose_prior[3], gains.hip_last[19]), (0.5, 1.5));
        assert_eq!(Config::from_json(&cfg.to_json()).unwrap(), cfg);
        let short = vec!["1.5"; 19].join(", ");
        let huge = format!("{row}, 1e9").replacen("1.5, ", "", 1);
        for (last, expected) in [
            (short.as_str(), "gains.hip_last has 19 values"),
            (huge.as_str(), "gains.hip_last holds 1000000000"),
        ] {
            let text = SMALL.replace("\"name\"", &gains_json(20, last));
            let err = Config::from_json(&text).unwrap_err().to_string();
            assert!(err.contains(expected), "{err}");
        }
        // The velocities the gains weigh need at least two observed frames.
        let text = SMALL.replace(
            "\"name\"",
            &gains_json(20, &row).replace("\"prior_frames\": 5", "\"prior_frames\": 1"),
        );
        let err = Config::from_json(&text).unwrap_err().to_string();
        assert!(err.contains("prior_frames is 1"), "{err}");
    }

    #[test]
    fn the_vertical_gains_row_is_optional_and_checked() {
        let row = vec!["1.5"; 20].join(", ");
        let plain = Config::from_json(&SMALL.replace("\"name\"", &gains_json(20, &row))).unwrap();
        assert!(plain.gains.as_ref().unwrap().hip_vertical.is_none());
        assert!(!plain.to_json().contains("hip_vertical"));
        let with = |v: &str| {
            let g = gains_json(20, &row).replace(
                "\"hip_last\"",
                &format!("\"hip_vertical\": [{v}], \"hip_last\""),
            );
            SMALL.replace("\"name\"", &g)
        };
        let cfg = Config::from_json(&with(&vec!["0.25"; 20].join(", "))).unwrap();
        let gains = cfg.gains.as_ref().unwrap();
        assert_eq!(gains.hip_vertical.as_deref().map(|r| r[7]), Some(0.25));
        assert_eq!(gains.rows().len(), 6);
        assert_eq!(Config::from_json(&cfg.to_json()).unwrap(), cfg);
        let err = Config::from_json(&with(&vec!["0.25"; 19].join(", ")))
            .unwrap_err()
            .to_string();
        assert!(err.contains("gains.hip_vertical has 19 values"), "{err}");
    }

    #[test]
    fn the_history_and_its_gains_row_are_optional_and_checked() {
        let plain = Config::from_json(SMALL).unwrap();
        assert_eq!((plain.history, plain.history()), (None, 5));
        assert!(!plain.to_json().contains("history"));
        let row = vec!["1.5"; 20].join(", ");
        let with = |frames: usize, n: usize| {
            let g = gains_json(20, &row).replace(
                "\"hip_last\"",
                &format!(
                    "\"hip_history\": [{}], \"hip_last\"",
                    vec!["0.5"; n].join(", ")
                ),
            );
            SMALL.replace("\"name\"", &format!("\"history\": {frames}, {g}"))
        };
        let cfg = Config::from_json(&with(10, 20)).unwrap();
        assert_eq!(cfg.history(), 10);
        assert_eq!(cfg.gains.as_ref().unwrap().rows().len(), 6);
        assert_eq!(Config::from_json(&cfg.to_json()).unwrap(), cfg);
        for (text, expected) in [
            (with(10, 19), "gains.hip_history has 19 values"),
            (with(4, 20), "history is 4, expected 5..=64"),
            (with(65, 20), "history is 65, expected 5..=64"),
        ] {
            let err = Config::from_json(&text).unwrap_err().to_string();
            assert!(err.contains(expected), "{err}");
        }
    }

    #[test]
    fn float_fields_are_finite_in_f32_and_in_range() {
        // SMALL with `field` set to `value` (replaced where SMALL has it: a field given twice is
        // a serde error).
        let with = |field: &str, value: &str| match SMALL.find(&format!("\"{field}\":")) {
            Some(at) => {
                let end = at + SMALL[at..].find([',', '}']).unwrap();
                SMALL.replace(&SMALL[at..end], &format!("\"{field}\": {value}"))
            }
            None => SMALL.replace("\"name\"", &format!("\"{field}\": {value}, \"name\"")),
        };
        for (field, value, expected) in [
            (
                "pe_alpha",
                "1e300",
                "pe_alpha is 1e300, expected 0 < pe_alpha <= 1000",
            ),
            (
                "pe_alpha",
                "0.0",
                "pe_alpha is 0, expected 0 < pe_alpha <= 1000",
            ),
            ("pe_alpha", "1e39", "pe_alpha is 1e39"),
            (
                "pe_beta",
                "0.5",
                "pe_beta is 0.5, expected 1 <= pe_beta <= 1e6",
            ),
            ("pe_beta", "1e7", "pe_beta is 1e7"),
            (
                "ln_eps",
                "1e300",
                "ln_eps is 1e300, expected 1e-12 <= ln_eps < 1",
            ),
            ("ln_eps", "1.0", "ln_eps is 1, expected 1e-12 <= ln_eps < 1"),
            ("ln_eps", "1e-50", "ln_eps is 1e-50"),
            ("bn_eps", "-1e-5", "bn_eps is -1e-5"),
            ("dropout", "1.0", "dropout is 1, expected 0 <= dropout < 1"),
            (
                "traj_prior_decay",
                "1e300",
                "traj_prior_decay is 1e300, expected 0 <= ",
            ),
            ("traj_prior_decay", "-0.5", "traj_prior_decay is -0.5"),
        ] {
            let text = with(field, value);
            assert_ne!(text, SMALL);
            let err = Config::from_json(&text).unwrap_err().to_string();
            assert!(err.contains(expected), "{field} = {value}: {err}");
        }
        // The ends of each range, and the shipped values (SMALL's: 10, 500, 1e-5).
        for (field, value) in [
            ("pe_alpha", "1000.0"),
            ("pe_alpha", "1e-3"),
            ("pe_beta", "1.0"),
            ("pe_beta", "1e6"),
            ("ln_eps", "1e-12"),
            ("bn_eps", "0.5"),
            ("dropout", "0.0"),
            ("traj_prior_decay", "1.0"),
        ] {
            let cfg = Config::from_json(&with(field, value));
            assert!(cfg.is_ok(), "{field} = {value}: {cfg:?}");
        }
        // Every bound is finite and, for the epsilons, positive in f32.
        for r in [PE_ALPHA, PE_BETA, EPS, UNIT, DROPOUT] {
            assert!(
                (r.lo as f32).is_finite() && (r.hi as f32).is_finite(),
                "{r:?}"
            );
        }
        assert!(EPS.lo as f32 >= f32::MIN_POSITIVE);
    }

    #[test]
    fn rejects_unknown_missing_and_invalid() {
        // (text replaced, its replacement, a word the error must name)
        let cases = [
            ("\"name\"", "\"colour\": 1, \"name\"", "colour"),
            ("\"d_traj\": 32,", "", "d_traj"),
            ("\"heads_pose\": 4", "\"heads_pose\": 3", "heads_pose"),
            ("\"n_joints\": 17", "\"n_joints\": 18", "n_joints"),
            ("\"enc_layers\": 2", "\"enc_layers\": 0", "enc_layers"),
            ("pose_to_traj", "both", "both"),
            ("\"pre\"", "\"middle\"", "middle"),
        ];
        for (from, to, word) in cases {
            let text = SMALL.replace(from, to);
            assert_ne!(text, SMALL, "{from} is not in the config");
            let err = Config::from_json(&text).unwrap_err().to_string();
            assert!(err.contains(word), "{word}: {err}");
        }
        assert!(Config::from_json("not json").is_err());
    }
}
