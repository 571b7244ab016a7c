//! A body tracker's stream -> the model's history. Frames arrive at any rate, with jitter, drops
//! and missing joints; [`Tracker::history_into`] gives the last `history_frames` frames on the model's grid
//! (`dt` apart, the newest frame's time last), interpolated between the frames around each grid
//! time, never extrapolated.
//!
//! Missing joints (non-finite, or a confidence below `min_confidence`) are filled when the frame
//! is pushed, joint by joint from the hip outwards: from the same joint's offset to the hip when it
//! was last seen (if within `hold` seconds), else its mirror image across the body (the hips' or
//! the shoulders' line) if the other side's joint is there, else a standing body's bone from its
//! parent (turned to the body's heading, scaled to its torso when that is seen). A missing hip is the
//! midpoint of the two hip joints when both are there; a frame without a hip, or with more than
//! `max_missing` missing joints, is refused and leaves the buffer as it was.
//!
//! Everything is allocated when the tracker is made: `push` and `history_into` allocate nothing.

use crate::skeleton::{
    HIP, LEFT_HIP, LEFT_SHOULDER, MIRROR_PAIRS, N_JOINTS, PARENTS, RIGHT_HIP, RIGHT_SHOULDER,
    THORAX,
};

/// Values in one frame.
pub const FRAME: usize = N_JOINTS * 3;
/// The rate the buffer keeps frames at, at most: a newest frame less than `1 / KEEP_RATE_HZ`
/// after the one before it is replaced by the next frame instead of kept. Any input rate works; a stream whose
/// frames are at least that far apart (1 kHz with jitter under +-0.25 ms) keeps every frame.
pub const KEEP_RATE_HZ: f64 = 2000.0;
/// The most frames a buffer holds (26 MB of frames), whatever the history: a longer history is
/// kept at a lower rate.
pub const CAPACITY: usize = 1 << 16;
/// Frames beyond the history's span at [`KEEP_RATE_HZ`] a buffer holds: the frame before the
/// oldest grid time, the newest (which may be closer than the keep period to the last kept one)
/// and rounding.
const SLACK: usize = 4;

/// Frames the buffer of a model reading `history_frames` frames `dt` apart holds: its history at
/// [`KEEP_RATE_HZ`] and [`SLACK`] more, at least 512 and at most [`CAPACITY`].
pub fn capacity(history_frames: usize, dt: f64) -> usize {
    let span = (history_frames.saturating_sub(1)) as f64 * dt * KEEP_RATE_HZ;
    (span.ceil() as usize + SLACK).clamp(512, CAPACITY)
}

/// The shortest time (s) between two kept frames of a buffer of `capacity` frames for a history
/// of `span` seconds: `1 / KEEP_RATE_HZ`, longer when the span would not fit.
fn keep_period(span: f64, capacity: usize) -> f64 {
    (1.0 / KEEP_RATE_HZ).max(span / (capacity - SLACK) as f64)
}
/// A grid time this close to a pushed frame's time (s) takes that frame as it is: a stream at
/// exactly the model's rate gives the same bits as the history it is made of.
pub const SNAP_S: f64 = 1e-6;
/// A standing body, each joint's offset from its parent (m) in the body's frame (x forward, y
/// left, z up): a Human3.6M-sized person, the last rule for a joint never seen.
const REST: [[f64; 3]; N_JOINTS] = [
    [0.0, 0.0, 0.0],
    [0.0, -0.13, 0.0],
    [0.0, 0.0, -0.44],
    [0.0, 0.0, -0.44],
    [0.0, 0.13, 0.0],
    [0.0, 0.0, -0.44],
    [0.0, 0.0, -0.44],
    [0.0, 0.0, 0.23],
    [0.0, 0.0, 0.25],
    [0.0, 0.0, 0.11],
    [0.0, 0.0, 0.11],
    [0.0, 0.14, 0.0],
    [0.0, 0.0, -0.28],
    [0.0, 0.0, -0.25],
    [0.0, -0.14, 0.0],
    [0.0, 0.0, -0.28],
    [0.0, 0.0, -0.25],
];
/// The rest pose's hip-to-thorax height (m): the spine's bone and the thorax's.
const REST_TORSO: f64 = REST[PARENTS[THORAX]][2] + REST[THORAX][2];

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackerConfig {
    /// s: a longer pause between two pushed frames restarts the buffer.
    pub max_gap: f64,
    /// Joints with a confidence below this are missing.
    pub min_confidence: f64,
    /// A frame with more missing joints than this (the hip not counted) is refused.
    pub max_missing: usize,
    /// s: a missing joint seen this recently keeps its last offset to the hip.
    pub hold: f64,
}

impl TrackerConfig {
    pub const DEFAULT: TrackerConfig = TrackerConfig {
        max_gap: 0.3,
        min_confidence: 0.3,
        max_missing: 8,
        hold: 1.0,
    };

    pub fn check(&self) -> Result<(), TrackError> {
        let ok = |v: f64, lo: f64, hi: f64| v.is_finite() && v >= lo && v <= hi;
        if !ok(self.max_gap, 0.0, 60.0) || self.max_gap <= 0.0 {
            return Err(TrackError::Config(format!(
                "max_gap must be in (0, 60] s, got {}",
                self.max_gap
            )));
        }
        if !ok(self.min_confidence, 0.0, 1.0) {
            return Err(TrackError::Config(format!(
                "min_confidence must be in [0, 1], got {}",
                self.min_confidence
            )));
        }
        if self.max_missing >= N_JOINTS {
            return Err(TrackError::Config(format!(
                "max_missing must be at most {}, got {}",
                N_JOINTS - 1,
                self.max_missing
            )));
        }
        if !ok(self.hold, 0.0, 3600.0) {
            return Err(TrackError::Config(format!(
                "hold must be in [0, 3600] s, got {}",
                self.hold
            )));
        }
        Ok(())
    }
}

default_is_const!(TrackerConfig);

#[derive(thiserror::Error, Debug, Clone, PartialEq)]
pub enum TrackError {
    #[error("invalid tracker config: {0}")]
    Config(String),
    #[error("invalid tracker window: {0}")]
    Window(String),
    #[error("timestamp {t} is not finite")]
    NonFiniteTime { t: f64 },
    #[error(
        "timestamp {t} s is not after the previous frame's {previous} s (timestamps must increase)"
    )]
    TimeBackwards { t: f64, previous: f64 },
    #[error("frame at {t} s refused: the hip is missing (and not both hip joints are there)")]
    HipMissing { t: f64 },
    #[error("frame at {t} s refused: {missing} joints missing, at most {max} allowed")]
    TooManyMissing { t: f64, missing: usize, max: usize },
    #[error("frame at {t} s refused: coordinate {value} is beyond +-{limit} m")]
    OutOfRange { t: f64, value: f64, limit: f64 },
    #[error("not ready: the buffer spans {have:.3} s, the model's history needs {need:.3} s")]
    NotReady { have: f64, need: f64 },
}

/// What one accepted frame did to the buffer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Pushed {
    /// The pause since the previous frame was longer than `max_gap`: the buffer restarted.
    pub restarted: bool,
    /// Joints that were missing and filled (the hip from the hip joints counts).
    pub filled: usize,
}

#[derive(Debug, Clone)]
pub struct Tracker {
    config: TrackerConfig,
    history_frames: usize,
    dt: f64,
    times: Vec<f64>,
    frames: Vec<f64>,
    /// Ring buffer of `capacity` frames: the oldest frame's slot and the number of frames.
    capacity: usize,
    start: usize,
    len: usize,
    /// s: see [`keep_period`].
    keep: f64,
    /// Per joint: when it was last seen (-inf: never since the last restart) and its offset to
    /// the hip then.
    seen_at: [f64; N_JOINTS],
    offset: [[f64; 3]; N_JOINTS],
    restarts: u64,
}

impl Tracker {
    /// A tracker for a model that reads `history_frames` frames `dt` seconds apart.
    pub fn new(
        history_frames: usize,
        dt: f64,
        config: TrackerConfig,
    ) -> Result<Tracker, TrackError> {
        config.check()?;
        if !(dt.is_finite() && dt > 0.0 && dt <= 10.0) {
            return Err(TrackError::Window(format!(
                "dt must be in (0, 10] s, got {dt}"
            )));
        }
        if !(2..=1000).contains(&history_frames) {
            return Err(TrackError::Window(format!(
                "history_frames must be in [2, 1000], got {history_frames}"
            )));
        }
        if config.max_gap < dt {
            return Err(TrackError::Config(format!(
                "max_gap ({} s) must be at least the model's frame spacing ({dt} s)",
                config.max_gap
            )));
        }
        let ring = capacity(history_frames, dt);
        Ok(Tracker {
            config,
            history_frames,
            dt,
            times: vec![0.0; ring],
            frames: vec![0.0; ring * FRAME],
            capacity: ring,
            keep: keep_period((history_frames - 1) as f64 * dt, ring),
            start: 0,
            len: 0,
            seen_at: [f64::NEG_INFINITY; N_JOINTS],
            offset: [[0.0; 3]; N_JOINTS],
            restarts: 0,
        })
    }

    pub fn config(&self) -> &TrackerConfig {
        &self.config
    }
    pub fn history_frames(&self) -> usize {
        self.history_frames
    }
    pub fn dt(&self) -> f64 {
        self.dt
    }
    /// Frames buffered now.
    pub fn len(&self) -> usize {
        self.len
    }
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }
    /// How often a gap restarted the buffer.
    pub fn restarts(&self) -> u64 {
        self.restarts
    }
    /// Seconds of history the model reads: `(history_frames - 1) * dt`.
    pub fn span(&self) -> f64 {
        (self.history_frames - 1) as f64 * self.dt
    }
    /// Seconds between the oldest and the newest buffered frame.
    pub fn buffered(&self) -> f64 {
        if self.len == 0 {
            0.0
        } else {
            self.time(self.len - 1) - self.time(0)
        }
    }
    /// The newest frame's time (None: empty).
    pub fn last_time(&self) -> Option<f64> {
        (self.len > 0).then(|| self.time(self.len - 1))
    }
    pub fn ready(&self) -> bool {
        self.len > 0 && self.buffered() >= self.span() - SNAP_S
    }

    /// Forget every frame (a new person, a new session).
    pub fn reset(&mut self) {
        self.start = 0;
        self.len = 0;
        self.seen_at = [f64::NEG_INFINITY; N_JOINTS];
    }

    fn slot(&self, i: usize) -> usize {
        (self.start + i) % self.capacity
    }
    fn time(&self, i: usize) -> f64 {
        self.times[self.slot(i)]
    }
    fn frame(&self, i: usize) -> &[f64] {
        let s = self.slot(i) * FRAME;
        &self.frames[s..s + FRAME]
    }

    /// Add the frame seen at `t` seconds (any clock, increasing): `joints` are 17 x 3 world
    /// coordinates (NaN where a joint is missing), `confidence` optional per joint.
    pub fn push(
        &mut self,
        t: f64,
        joints: &[f64; FRAME],
        confidence: Option<&[f64; N_JOINTS]>,
    ) -> Result<Pushed, TrackError> {
        if !t.is_finite() {
            return Err(TrackError::NonFiniteTime { t });
        }
        let previous = self.last_time();
        if let Some(p) = previous {
            if t <= p {
                return Err(TrackError::TimeBackwards { t, previous: p });
            }
        }
        let mut frame = [0.0; FRAME];
        frame.copy_from_slice(joints);
        let mut present = [true; N_JOINTS];
        for (j, ok) in present.iter_mut().enumerate() {
            let p = &frame[3 * j..3 * j + 3];
            let confident = confidence.is_none_or(|c| c[j] >= self.config.min_confidence);
            *ok = confident && p.iter().all(|v| v.is_finite());
        }
        for (j, v) in frame.iter().enumerate() {
            if present[j / 3] && v.abs() > crate::skeleton::MAX_COORDINATE {
                return Err(TrackError::OutOfRange {
                    t,
                    value: *v,
                    limit: crate::skeleton::MAX_COORDINATE,
                });
            }
        }
        if !present[HIP] {
            if !(present[RIGHT_HIP] && present[LEFT_HIP]) {
                return Err(TrackError::HipMissing { t });
            }
            for k in 0..3 {
                frame[3 * HIP + k] = 0.5 * (frame[3 * RIGHT_HIP + k] + frame[3 * LEFT_HIP + k]);
            }
        }
        let missing = present[1..].iter().filter(|p| !**p).count();
        let filled = missing + usize::from(!present[HIP]);
        if missing > self.config.max_missing {
            return Err(TrackError::TooManyMissing {
                t,
                missing,
                max: self.config.max_missing,
            });
        }
        // Accepted: a long pause starts a new history (the old frames say nothing of now).
        let restarted = previous.is_some_and(|p| t - p > self.config.max_gap);
        if restarted {
            self.reset();
            self.restarts += 1;
        }
        self.fill(t, &mut frame, &present);
        // The newest frame came too soon after the one before: this one takes its place, so
        // every frame but the newest is `keep` after the one before it and the ring covers the
        // history at any input rate.
        if self.len >= 2 && self.time(self.len - 1) - self.time(self.len - 2) < self.keep {
            self.len -= 1;
        }
        if self.len == self.capacity {
            // Only when the history is longer than the ring at `keep` (never, by `capacity`).
            self.start = (self.start + 1) % self.capacity;
            self.len -= 1;
        }
        let s = self.slot(self.len);
        self.times[s] = t;
        self.frames[s * FRAME..(s + 1) * FRAME].copy_from_slice(&frame);
        self.len += 1;
        self.drop_old();
        Ok(Pushed { restarted, filled })
    }

    /// Fill the missing joints of `frame` (parents come before children in the joint order) and
    /// remember the seen ones' offsets.
    fn fill(&mut self, t: f64, frame: &mut [f64; FRAME], present: &[bool; N_JOINTS]) {
        let hip = [frame[0], frame[1], frame[2]];
        let at = |f: &[f64; FRAME], j: usize| [f[3 * j], f[3 * j + 1], f[3 * j + 2]];
        for (j, _) in present.iter().enumerate().skip(1).filter(|(_, p)| **p) {
            let p = at(frame, j);
            self.offset[j] = [p[0] - hip[0], p[1] - hip[1], p[2] - hip[2]];
            self.seen_at[j] = t;
        }
        // The body's left-right axis on the ground: right hip -> left hip, else the shoulders.
        let axis = [(RIGHT_HIP, LEFT_HIP), (RIGHT_SHOULDER, LEFT_SHOULDER)]
            .iter()
            .filter(|(r, l)| present[*r] && present[*l])
            .find_map(|&(r, l)| {
                let (r, l) = (at(frame, r), at(frame, l));
                let (ax, ay) = (l[0] - r[0], l[1] - r[1]);
                let norm = (ax * ax + ay * ay).sqrt();
                (norm > 1e-6).then(|| [ax / norm, ay / norm])
            });
        // The standing body's size: this torso (hip to thorax) over the rest pose's.
        let scale = if present[THORAX] {
            let q = at(frame, THORAX);
            let d = ((q[0] - hip[0]).powi(2) + (q[1] - hip[1]).powi(2) + (q[2] - hip[2]).powi(2))
                .sqrt();
            (d / REST_TORSO).clamp(0.5, 2.0)
        } else {
            1.0
        };
        for j in 1..N_JOINTS {
            if present[j] {
                continue;
            }
            let v = if t - self.seen_at[j] <= self.config.hold {
                let o = self.offset[j];
                [hip[0] + o[0], hip[1] + o[1], hip[2] + o[2]]
            } else if let (Some(n), Some(m)) = (axis, mirror_of(j).filter(|m| present[*m])) {
                // Reflect the other side's offset to the hip across the plane normal to the axis.
                let q = at(frame, m);
                let o = [q[0] - hip[0], q[1] - hip[1], q[2] - hip[2]];
                let d = o[0] * n[0] + o[1] * n[1];
                [
                    hip[0] + o[0] - 2.0 * d * n[0],
                    hip[1] + o[1] - 2.0 * d * n[1],
                    hip[2] + o[2],
                ]
            } else {
                // The rest pose's bone from the (filled) parent: forward = the left axis turned
                // -90 degrees; without an axis, the world's +x.
                let [lx, ly] = axis.unwrap_or([0.0, 1.0]);
                let (fx, fy) = (ly, -lx);
                let r = REST[j];
                let p = at(frame, PARENTS[j]);
                [
                    p[0] + scale * (r[0] * fx + r[1] * lx),
                    p[1] + scale * (r[0] * fy + r[1] * ly),
                    p[2] + scale * r[2],
                ]
            };
            frame[3 * j..3 * j + 3].copy_from_slice(&v);
        }
    }

    /// Keep the frames the next history can need: every frame newer than the oldest grid time,
    /// and the one before it.
    fn drop_old(&mut self) {
        let oldest = self.time(self.len - 1) - self.span() - SNAP_S;
        while self.len >= 2 && self.time(1) <= oldest {
            self.start = (self.start + 1) % self.capacity;
            self.len -= 1;
        }
    }

    /// The last `history_frames` frames on the model's grid, the newest frame last, into `out`
    /// (`history_frames * 17 * 3` values, the layout of [`crate::Model::predict`]'s history).
    pub fn history_into(&self, out: &mut [f64]) -> Result<(), TrackError> {
        if !self.ready() {
            return Err(TrackError::NotReady {
                have: self.buffered(),
                need: self.span(),
            });
        }
        if out.len() != self.history_frames * FRAME {
            return Err(TrackError::Window(format!(
                "the history buffer has {} values, expected {}",
                out.len(),
                self.history_frames * FRAME
            )));
        }
        let newest = self.time(self.len - 1);
        // Walk the grid from the oldest time, the buffer with it (both increase).
        let mut i = 0;
        for (g, dst) in out.chunks_exact_mut(FRAME).enumerate() {
            let tg = newest - (self.history_frames - 1 - g) as f64 * self.dt;
            while i + 1 < self.len && self.time(i + 1) <= tg + SNAP_S {
                i += 1;
            }
            let ti = self.time(i);
            if (ti - tg).abs() <= SNAP_S || i + 1 == self.len {
                dst.copy_from_slice(self.frame(i));
            } else if tg < ti {
                // Before the oldest frame by less than SNAP_S (ready() allows it): that frame.
                dst.copy_from_slice(self.frame(i));
            } else {
                let (a, b) = (self.frame(i), self.frame(i + 1));
                let w = (tg - ti) / (self.time(i + 1) - ti);
                for ((d, x), y) in dst.iter_mut().zip(a).zip(b) {
                    *d = x + (y - x) * w;
                }
            }
        }
        Ok(())
    }
}

fn mirror_of(j: usize) -> Option<usize> {
    MIRROR_PAIRS.iter().find_map(|&(a, b)| {
        if a == j {
            Some(b)
        } else if b == j {
            Some(a)
        } else {
            None
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn walker(t: f64) -> [f64; FRAME] {
        // A rigid body walking at 1.2 m/s along +x, facing +x (left hip at +y).
        let mut f = [0.0; FRAME];
        for j in 0..N_JOINTS {
            f[3 * j] = 1.2 * t + 0.01 * (j % 3) as f64; // the same for both sides
            f[3 * j + 1] = match j {
                4..=6 | 11..=13 => 0.1 + 0.01 * j as f64,
                1..=3 | 14..=16 => -0.1 - 0.01 * j as f64,
                _ => 0.0,
            };
            f[3 * j + 2] = 1.0 + 0.02 * j as f64;
        }
        f
    }

    fn tracker() -> Tracker {
        Tracker::new(5, 0.1, TrackerConfig::DEFAULT).unwrap()
    }

    /// A tracker that holds nothing (`hold` 0) and a frame without the left wrist (13).
    fn forgetful_without_left_wrist() -> (Tracker, [f64; FRAME]) {
        let config = TrackerConfig {
            hold: 0.0,
            ..TrackerConfig::DEFAULT
        };
        let mut f = walker(0.0);
        f[39..42].copy_from_slice(&[f64::NAN; 3]);
        (Tracker::new(5, 0.1, config).unwrap(), f)
    }

    #[test]
    fn exactly_the_models_rate_gives_the_frames_themselves() {
        let mut tr = tracker();
        let mut expected = Vec::new();
        for k in 0..12 {
            let t = 100.0 + k as f64 / 10.0;
            tr.push(t, &walker(t), None).unwrap();
            if k >= 7 {
                expected.extend_from_slice(&walker(t));
            }
        }
        let mut out = vec![0.0; 5 * FRAME];
        tr.history_into(&mut out).unwrap();
        assert_eq!(out, expected);
    }

    #[test]
    fn faster_jittered_input_is_interpolated_on_the_grid() {
        let mut tr = tracker();
        let mut t = 5.0;
        let mut k = 0u64;
        while t < 6.0 {
            k += 1;
            tr.push(t, &walker(t), None).unwrap();
            // 30 Hz with +-5 ms jitter (a fixed pattern).
            t += 1.0 / 30.0 + 0.005 * (((k * 7919) % 11) as f64 / 5.0 - 1.0);
        }
        let newest = tr.last_time().unwrap();
        let mut out = vec![0.0; 5 * FRAME];
        tr.history_into(&mut out).unwrap();
        for g in 0..5 {
            let want = walker(newest - (4 - g) as f64 * 0.1);
            for (a, b) in out[g * FRAME..(g + 1) * FRAME].iter().zip(&want) {
                assert!((a - b).abs() < 1e-9, "grid {g}: {a} vs {b}");
            }
        }
        assert!(tr.len() <= 15, "old frames are dropped: {}", tr.len());
    }

    #[test]
    fn not_ready_until_the_span_is_buffered() {
        let mut tr = tracker();
        for k in 0..4 {
            tr.push(k as f64 * 0.1, &walker(0.0), None).unwrap();
            assert!(!tr.ready());
        }
        let mut out = vec![0.0; 5 * FRAME];
        assert!(matches!(
            tr.history_into(&mut out),
            Err(TrackError::NotReady { .. })
        ));
        tr.push(0.4, &walker(0.0), None).unwrap();
        assert!(tr.ready());
        tr.history_into(&mut out).unwrap();
    }

    #[test]
    fn time_must_increase_and_gaps_restart() {
        let mut tr = tracker();
        tr.push(1.0, &walker(1.0), None).unwrap();
        let err = tr.push(1.0, &walker(1.0), None).unwrap_err();
        assert!(matches!(err, TrackError::TimeBackwards { .. }), "{err}");
        assert!(tr.push(0.5, &walker(0.5), None).is_err());
        assert!(tr.push(f64::NAN, &walker(0.5), None).is_err());
        assert_eq!(tr.len(), 1);
        let p = tr.push(1.5, &walker(1.5), None).unwrap();
        assert!(p.restarted && tr.len() == 1 && tr.restarts() == 1);
    }

    #[test]
    fn missing_joints_are_filled_by_the_documented_rules() {
        let mut tr = tracker();
        tr.push(0.0, &walker(0.0), None).unwrap();
        // The left wrist (13) vanishes: it keeps its offset to the hip (which moved on).
        let mut f = walker(0.1);
        f[39..42].copy_from_slice(&[f64::NAN; 3]);
        assert_eq!(tr.push(0.1, &f, None).unwrap().filled, 1);
        let mut out = vec![0.0; 5 * FRAME];
        let _ = tr.history_into(&mut out);
        let last = tr.frame(tr.len() - 1);
        let w = walker(0.1);
        for k in 0..3 {
            assert!((last[39 + k] - w[39 + k]).abs() < 1e-12);
        }
        // Never seen within `hold`: the mirror of the right wrist (16) across the hips' line.
        let (mut tr, f) = forgetful_without_left_wrist();
        tr.push(0.0, &f, None).unwrap();
        let got = tr.frame(0);
        let (right, hip) = (&walker(0.0)[48..51], &walker(0.0)[0..3]);
        assert!((got[39] - right[0]).abs() < 1e-12);
        assert!((got[40] - hip[1] + (right[1] - hip[1])).abs() < 1e-12);
        assert!((got[41] - right[2]).abs() < 1e-12);
        // Both wrists gone and never seen: the rest pose's forearm down from the elbow, scaled
        // to this torso.
        let (mut tr, mut f) = forgetful_without_left_wrist();
        f[48..51].copy_from_slice(&[f64::NAN; 3]);
        tr.push(0.0, &f, None).unwrap();
        let (got, w) = (&tr.frame(0)[39..42], walker(0.0));
        let torso =
            ((w[24] - w[0]).powi(2) + (w[25] - w[1]).powi(2) + (w[26] - w[2]).powi(2)).sqrt();
        let drop = (torso / 0.48).clamp(0.5, 2.0) * 0.25;
        assert!((got[0] - w[36]).abs() < 1e-12 && (got[1] - w[37]).abs() < 1e-12);
        assert!((got[2] - (w[38] - drop)).abs() < 1e-12, "{got:?}");
    }

    #[test]
    fn low_confidence_is_missing_and_the_hip_or_too_many_are_refused() {
        let mut tr = tracker();
        let mut conf = [1.0; N_JOINTS];
        conf[0] = 0.1;
        // The hip from the two hip joints.
        tr.push(0.0, &walker(0.0), Some(&conf)).unwrap();
        let w = walker(0.0);
        for k in 0..3 {
            assert!((tr.frame(0)[k] - 0.5 * (w[3 + k] + w[12 + k])).abs() < 1e-12);
        }
        conf[1] = 0.0;
        let err = tr.push(0.1, &walker(0.1), Some(&conf)).unwrap_err();
        assert!(matches!(err, TrackError::HipMissing { .. }), "{err}");
        let mut f = walker(0.1);
        for v in f[3 * 8..].iter_mut() {
            *v = f64::NAN;
        }
        let err = tr.push(0.1, &f, None).unwrap_err();
        assert!(
            matches!(err, TrackError::TooManyMissing { missing: 9, .. }),
            "{err}"
        );
        assert_eq!(tr.len(), 1, "refused frames leave the buffer alone");
    }

    #[test]
    fn a_full_buffer_at_a_high_rate_still_covers_the_history() {
        // 5 frames (0.4 s), and a second of history (the bundled model's 10 frames, 0.9 s).
        for history_frames in [5, 10] {
            let mut tr = Tracker::new(history_frames, 0.1, TrackerConfig::DEFAULT).unwrap();
            for k in 0..3000 {
                let t = k as f64 / 1000.0;
                tr.push(t, &walker(t), None).unwrap();
            }
            assert!(
                tr.ready() && tr.len() <= capacity(history_frames, 0.1),
                "history_frames {history_frames}"
            );
            let mut out = vec![0.0; history_frames * FRAME];
            tr.history_into(&mut out).unwrap();
            let oldest = 2.999 - (history_frames - 1) as f64 * 0.1;
            assert!(
                (out[0] - walker(oldest)[0]).abs() < 1e-9,
                "history_frames {history_frames}"
            );
        }
    }

    #[test]
    fn any_input_rate_covers_the_history() {
        // Above the keep rate frames are merged, so the ring never runs short of the span (it
        // held 0.9 s at exactly 1 kHz, and lost readiness at 1002 Hz and above).
        for rate in [
            1000.0, 1001.0, 1002.0, 1010.0, 2000.0, 2001.0, 10_000.0, 100_000.0,
        ] {
            for jitter in [0.0, 0.1e-3, 0.4 / rate] {
                let mut tr = Tracker::new(10, 0.1, TrackerConfig::DEFAULT).unwrap();
                let mut out = vec![0.0; 10 * FRAME];
                let n = (3.0 * rate) as u64;
                for k in 0..n {
                    // A fixed pattern of +-jitter around the nominal time.
                    let wobble = jitter * (((k * 7919) % 11) as f64 / 5.0 - 1.0);
                    let t = k as f64 / rate + wobble.clamp(-0.45 / rate, 0.45 / rate);
                    tr.push(t, &walker(t), None).unwrap();
                    if t >= 0.9 + 1.0 / rate {
                        assert!(tr.ready(), "{rate} Hz, jitter {jitter}: not ready at {t} s");
                    }
                }
                assert!(tr.len() < tr.capacity, "{rate} Hz: {} frames", tr.len());
                tr.history_into(&mut out).unwrap();
                let newest = tr.last_time().unwrap();
                for g in [0, 5, 9] {
                    let want = walker(newest - (9 - g) as f64 * 0.1)[0];
                    let got = out[g * FRAME];
                    assert!(
                        (got - want).abs() < 1e-9,
                        "{rate} Hz grid {g}: {got} vs {want}"
                    );
                }
            }
        }
    }

    #[test]
    fn a_repeated_stamp_is_refused_and_leaves_the_buffer() {
        let mut tr = tracker();
        for k in 0..5 {
            let t = k as f64 * 0.1;
            tr.push(t, &walker(t), None).unwrap();
            assert!(tr.push(t, &walker(t), None).is_err());
        }
        assert!(tr.ready() && tr.len() == 5 && tr.restarts() == 0);
    }

    #[test]
    fn a_filled_hip_counts_as_filled() {
        let mut conf = [1.0; N_JOINTS];
        conf[HIP] = 0.0;
        conf[12] = 0.0;
        let p = tracker().push(0.0, &walker(0.0), Some(&conf)).unwrap();
        assert_eq!(p.filled, 2);
    }

    #[test]
    fn bad_configs_are_refused() {
        for c in [
            TrackerConfig {
                max_gap: 0.0,
                ..TrackerConfig::DEFAULT
            },
            TrackerConfig {
                max_gap: 0.05,
                ..TrackerConfig::DEFAULT
            },
            TrackerConfig {
                min_confidence: f64::NAN,
                ..TrackerConfig::DEFAULT
            },
            TrackerConfig {
                max_missing: 17,
                ..TrackerConfig::DEFAULT
            },
            TrackerConfig {
                hold: -1.0,
                ..TrackerConfig::DEFAULT
            },
        ] {
            assert!(Tracker::new(5, 0.1, c).is_err(), "{c:?}");
        }
        assert!(Tracker::new(1, 0.1, TrackerConfig::DEFAULT).is_err());
        assert!(Tracker::new(5, 0.0, TrackerConfig::DEFAULT).is_err());
    }
}
