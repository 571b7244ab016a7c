//! The receding-horizon follow-ahead controller: model predictive path integral control (MPPI;
//! Williams, Aldrich and Theodorou, "Model predictive path integral control: from theory to
//! parallel computation", JGCD 2017, the method of the ROS 2 navigation stack's MPPI controller).
//!
//! Every control period it perturbs a nominal command sequence over the horizon (warm-started
//! from the previous period's solution, shifted by one step), rolls each perturbed sequence out
//! through the differential drive and its limits, scores every step against where the robot
//! should be around the person *predicted for that step* (distance band, bearing, LBGP's reward
//! itself), with a hard clearance from every predicted person at every step and from every
//! person as observed now (over the first steps, grown by their reach should they speed up, and
//! a soft one too), and replaces the nominal sequence by the samples' exponentially
//! weighted mean. The perturbations are drawn at knots and interpolated between them, so every
//! sampled sequence is smooth before the acceleration limits clip it.
//!
//! Deterministic: a fixed seed per call (ChaCha8, portable across platforms), every sum in a
//! fixed order, strict comparisons (the first best wins). Bounded: `samples x horizon x
//! iterations x people` is capped by [`MAX_CONTROL_WORK`], and memory is one command per sample
//! and step.

use nalgebra::{Point2, Vector2};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

use super::diff_drive::{exact_step, turn_factors, Command, DiffDrive, RobotState};
use super::goal::{heading, path_speed, GoalConfig, HeadingConfig, Joints};
use super::{at_least, bounds, count, finite_result, within, FollowError, HIP};

/// The most rollout steps one control call may take, over all iterations and people.
pub const MAX_CONTROL_WORK: usize = 4_000_000;

/// Samples rolled out side by side (`Controller::rollout`).
const LANES: usize = 4;

/// Cost per metre a sequence falls short of the hard clearance, when no sample keeps it: the
/// mean then moves towards the safest samples.
const INFEASIBLE: f64 = 1e3;

/// Horizon, sampling and the cost of each step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControllerConfig {
    /// Steps of the drive's `dt` (20 x 0.1 s = the 2 s prediction).
    pub horizon: usize,
    /// Sampled command sequences per iteration (>= 2; two are the nominal and braking).
    pub samples: usize,
    /// MPPI iterations per call (>= 1).
    pub iterations: usize,
    /// Steps between the knots the perturbations are drawn at (1 = every step).
    pub knot_every: usize,
    /// Standard deviation of the forward-speed perturbation, m/s.
    pub sigma_v: f64,
    /// Standard deviation of the turn-rate perturbation, rad/s.
    pub sigma_omega: f64,
    /// MPPI's temperature: a sample's weight is exp(-(cost - best cost) / temperature).
    pub temperature: f64,
    /// Wanted distance from the person's hip, m (plus `speed_gain` x the person's speed).
    pub distance: f64,
    /// Extra metres per m/s of the person's mean predicted speed.
    pub speed_gain: f64,
    /// The wanted distance is clamped to this band, m.
    pub min_distance: f64,
    pub max_distance: f64,
    /// Wanted bearing around the person, rad counter-clockwise from their heading (0 = ahead).
    pub bearing: f64,
    /// Cost per m^2 of distance error, each step.
    pub w_distance: f64,
    /// Cost per unit of (1 - cos bearing error), each step.
    pub w_bearing: f64,
    /// Cost per unit of LBGP's reward lost below its best (1), each step.
    pub w_reward: f64,
    /// Cost per unit of (1 - cos) between the robot's heading and the person's, each step.
    pub w_heading: f64,
    /// Cost per (m/s)^2 + (rad/s)^2 of change between consecutive commands.
    pub w_smooth: f64,
    /// Cost per m^2 of intrusion below `safe_clearance`, each step.
    pub w_clearance: f64,
    /// Each later step's cost weighs this much times the one before (1 = all alike).
    pub discount: f64,
    /// Hard limit: a sequence that comes closer than this (robot centre to a person's hip, m)
    /// to a person predicted for the same step is rejected.
    pub min_clearance: f64,
    /// Soft limit: closer than this is penalised.
    pub safe_clearance: f64,
    /// Both clearances grow by this much per second of look-ahead (m/s): a stand-in for the
    /// prediction's uncertainty.
    pub clearance_growth: f64,
    /// For this many first steps the sequence must also keep `min_clearance` from every person
    /// where they are observed now: a wrong prediction cannot drive the robot into them.
    pub now_steps: usize,
    /// Over those steps the person observed now may speed up by this much (m/s^2) in any
    /// direction: the hard clearance from them grows by half of it times the look-ahead squared
    /// (a person who starts walking at the robot is seen before their velocity shows it).
    pub now_accel: f64,
    /// Cost per m^2 of intrusion below `safe_clearance` from every person as observed now
    /// (moving on, less `now_accel`'s reach), over those steps.
    pub w_now: f64,
    /// The seed of the perturbations (fixed, so one input gives one output).
    pub seed: usize,
    /// Threads the samples' rollouts are split over (at most the CPUs there are). Each sample
    /// is rolled out whole by one thread and every sum is taken after, in sample order: the
    /// same bits for every thread count.
    pub threads: usize,
}

impl ControllerConfig {
    /// The default (a `const`, so the Python bindings' defaults are this one value).
    pub const DEFAULT: Self = Self {
        horizon: 20,
        samples: 256,
        iterations: 2,
        knot_every: 4,
        sigma_v: 0.4,
        sigma_omega: 0.8,
        temperature: 0.5,
        // The follow pose's defaults are the goal's.
        distance: GoalConfig::DEFAULT.distance,
        speed_gain: GoalConfig::DEFAULT.speed_gain,
        min_distance: GoalConfig::DEFAULT.min_distance,
        max_distance: GoalConfig::DEFAULT.max_distance,
        bearing: 0.0,
        w_distance: 4.0,
        w_bearing: 4.0,
        w_reward: 1.0,
        w_heading: 0.2,
        w_smooth: 0.2,
        w_clearance: 20.0,
        discount: 1.0,
        min_clearance: 0.7,
        safe_clearance: 1.0,
        clearance_growth: 0.1,
        now_steps: 10,
        // Both chosen on the validation walkers for fewer collisions (docs/results/selection.md,
        // rounds GG and HH).
        now_accel: 0.5,
        w_now: 20.0,
        seed: 0,
        threads: 1,
    };
}

default_is_const!(ControllerConfig);

impl ControllerConfig {
    pub fn check(&self) -> Result<(), FollowError> {
        count("horizon", self.horizon, 1, 10_000)?;
        count("samples", self.samples, 2, 100_000)?;
        count("iterations", self.iterations, 1, 100)?;
        count("knot_every", self.knot_every, 1, 10_000)?;
        count("now_steps", self.now_steps, 0, 10_000)?;
        count("threads", self.threads, 1, crate::pool::MAX_THREADS)?;
        let work = self.samples * self.horizon * self.iterations;
        if work > MAX_CONTROL_WORK {
            return Err(FollowError::OutOfRange {
                what: "samples x horizon x iterations".into(),
                rule: format!("at most {MAX_CONTROL_WORK}"),
                value: work as f64,
            });
        }
        within("sigma_v", self.sigma_v, 0.0, bounds::SPEED)?;
        within("sigma_omega", self.sigma_omega, 0.0, bounds::SPEED)?;
        at_least("temperature", self.temperature, 0.0, true)?;
        within("temperature", self.temperature, 0.0, bounds::WEIGHT)?;
        at_least("distance", self.distance, 0.0, true)?;
        within("distance", self.distance, 0.0, bounds::DISTANCE)?;
        within("speed_gain", self.speed_gain, 0.0, bounds::DISTANCE)?;
        within("min_distance", self.min_distance, 0.0, bounds::DISTANCE)?;
        at_least("max_distance", self.max_distance, self.min_distance, false)?;
        within("max_distance", self.max_distance, 0.0, bounds::DISTANCE)?;
        within("bearing", self.bearing, -bounds::DISTANCE, bounds::DISTANCE)?;
        for (what, w) in [
            ("w_distance", self.w_distance),
            ("w_bearing", self.w_bearing),
            ("w_reward", self.w_reward),
            ("w_heading", self.w_heading),
            ("w_smooth", self.w_smooth),
            ("w_clearance", self.w_clearance),
            ("w_now", self.w_now),
        ] {
            within(what, w, 0.0, bounds::WEIGHT)?;
        }
        at_least("discount", self.discount, 0.0, true)?;
        within("discount", self.discount, 0.0, 1.0)?;
        within("min_clearance", self.min_clearance, 0.0, bounds::DISTANCE)?;
        at_least(
            "safe_clearance",
            self.safe_clearance,
            self.min_clearance,
            false,
        )?;
        within("safe_clearance", self.safe_clearance, 0.0, bounds::DISTANCE)?;
        within(
            "clearance_growth",
            self.clearance_growth,
            0.0,
            bounds::SPEED,
        )?;
        within("now_accel", self.now_accel, 0.0, bounds::SPEED)?;
        Ok(())
    }
}

/// Frames of observed history a person's velocity now is measured over (0.5 s at 10 Hz).
pub const NOW_VELOCITY_FRAMES: usize = 5;

/// Where a person is observed now and how fast they move, from their hips on the ground (oldest
/// first, `dt` apart): the newest hip and its velocity over the last `frames` frames (m/s; zero
/// with one hip or `frames` 0). `Person::now` and `Person::velocity`.
pub fn observed_now(
    hips: &[Point2<f64>],
    frames: usize,
    dt: f64,
) -> Result<(Point2<f64>, Vector2<f64>), FollowError> {
    let Some(&hip) = hips.last() else {
        return Err(FollowError::Shape(
            "an observed person needs at least one frame".into(),
        ));
    };
    let f = frames.min(hips.len() - 1);
    let velocity = if f > 0 {
        let (old, span) = (hips[hips.len() - 1 - f], f as f64 * dt);
        Vector2::new((hip.x - old.x) / span, (hip.y - old.y) / span)
    } else {
        Vector2::zeros()
    };
    if !(hip.coords.iter().chain(velocity.iter())).all(|v| v.is_finite()) {
        return Err(FollowError::Shape(
            "observed hips of the last frames must be finite".into(),
        ));
    }
    Ok((hip, velocity))
}

/// A person as the controller sees them: where they are predicted for steps 1, 2, ... (a
/// shorter list holds its last entry), which way they face then (only the followed person's
/// headings are used), where they are observed now and how fast they are observed to move
/// (m/s; zero: held where they are). Over the first `now_steps` the observed person, carried on
/// at that velocity, is kept clear of whatever the prediction says. `margins`: extra clearance
/// (m) per step from how unsure the prediction is (its spread at a chosen risk), added to the
/// config's growth (a shorter list holds its last entry; empty: none).
#[derive(Debug, Clone, PartialEq)]
pub struct Person {
    pub positions: Vec<Point2<f64>>,
    pub headings: Vec<f64>,
    pub now: Point2<f64>,
    pub velocity: Vector2<f64>,
    pub margins: Vec<f64>,
}

impl Person {
    /// The followed person from their predicted frames (steps 1, 2, ...): the hip on the ground
    /// and the heading of every frame (`heading`, each frame falling back on the one before,
    /// the first on `previous_heading`).
    pub fn followed(
        frames: &[Joints],
        now: Point2<f64>,
        previous_heading: Option<f64>,
        cfg: &HeadingConfig,
    ) -> Self {
        let mut prev = previous_heading;
        let headings = (0..frames.len())
            .map(|k| {
                let h = heading(frames, k, prev, cfg).0;
                prev = Some(h);
                h
            })
            .collect();
        Self {
            positions: frames
                .iter()
                .map(|f| Point2::new(f[HIP].x, f[HIP].y))
                .collect(),
            headings,
            now,
            velocity: Vector2::zeros(),
            margins: Vec::new(),
        }
    }

    /// Checks the lists: non-empty, finite, within range; headings as many as positions (or
    /// none, for a bystander).
    pub fn check(&self, what: &str) -> Result<(), FollowError> {
        let p = bounds::POSITION;
        if self.positions.is_empty() {
            return Err(FollowError::Shape(format!(
                "{what}: need at least one predicted position"
            )));
        }
        if !self.headings.is_empty() && self.headings.len() != self.positions.len() {
            return Err(FollowError::Shape(format!(
                "{what}: {} headings for {} positions",
                self.headings.len(),
                self.positions.len()
            )));
        }
        let ok = |v: f64| v.abs() <= p;
        if let Some(i) = self.positions.iter().position(|h| !(ok(h.x) && ok(h.y))) {
            return Err(FollowError::Shape(format!(
                "{what}: position {i} is not finite or beyond +-{p:e} m"
            )));
        }
        if let Some(i) = self.headings.iter().position(|&h| !ok(h)) {
            return Err(FollowError::Shape(format!(
                "{what}: heading {i} is not finite or beyond +-{p:e}"
            )));
        }
        if !(ok(self.now.x) && ok(self.now.y)) {
            return Err(FollowError::Shape(format!(
                "{what}: the position observed now is not finite or beyond +-{p:e} m"
            )));
        }
        let fast = |v: f64| v.abs() <= bounds::SPEED;
        if !(fast(self.velocity.x) && fast(self.velocity.y)) {
            return Err(FollowError::Shape(format!(
                "{what}: the velocity observed now is not finite or beyond +-{} m/s",
                bounds::SPEED
            )));
        }
        if !self
            .margins
            .iter()
            .all(|m| (0.0..=bounds::DISTANCE).contains(m))
        {
            return Err(FollowError::Shape(format!(
                "{what}: margins must be finite, from 0 to {} m",
                bounds::DISTANCE
            )));
        }
        Ok(())
    }

    fn margin_at(&self, k: usize) -> f64 {
        self.margins
            .get(k.min(self.margins.len().saturating_sub(1)))
            .copied()
            .unwrap_or(0.0)
    }

    fn at(&self, k: usize) -> Point2<f64> {
        self.positions[k.min(self.positions.len() - 1)]
    }

    fn heading_at(&self, k: usize) -> f64 {
        self.headings[k.min(self.headings.len() - 1)]
    }
}

/// The controller's answer for this period.
#[derive(Debug, Clone, PartialEq)]
pub struct Solution {
    /// The command to send now (reachable from the previous one).
    pub command: Command,
    /// The whole planned command sequence, one per step (the next call's warm start).
    pub commands: Vec<Command>,
    /// The robot's planned poses after each step.
    pub path: Vec<RobotState>,
    pub cost: f64,
    /// Smallest robot-person distance over the plan, m, less each step's clearance growth (so
    /// it compares with `min_clearance` directly).
    pub min_clearance: f64,
    /// False when no sampled sequence kept the hard clearance (the safest one was taken).
    pub feasible: bool,
}

/// Scores of one rolled-out sequence.
#[derive(Debug, Clone, Copy)]
struct Score {
    cost: f64,
    clearance: f64,
    feasible: bool,
}

impl Score {
    /// Feasible and cheaper; or, both infeasible, safer (then cheaper).
    fn better_than(&self, other: &Score) -> bool {
        match (self.feasible, other.feasible) {
            (true, false) => true,
            (false, true) => false,
            (true, true) => self.cost < other.cost,
            (false, false) => {
                self.clearance > other.clearance
                    || (self.clearance == other.clearance && self.cost < other.cost)
            }
        }
    }
}

/// What one call scores against, resolved once: per step, every person's position (the
/// followed person first) and the unit vectors of the wanted bearing and of the followed
/// person's heading.
struct Scene<'a> {
    people: &'a [Person],
    distance: f64,
    steps: Vec<Step>,
    /// `horizon x people` positions, step-major.
    positions: Vec<Point2<f64>>,
    /// Each person's extra clearance at each step, in the same order.
    margins: Vec<f64>,
}

struct Step {
    wanted: (f64, f64),
    facing: (f64, f64),
}

impl<'a> Scene<'a> {
    fn new(people: &'a [Person], distance: f64, bearing: f64, horizon: usize) -> Self {
        let followed = &people[0];
        let steps = (0..horizon)
            .map(|k| {
                let psi = followed.heading_at(k);
                let (ws, wc) = (psi + bearing).sin_cos();
                let (fs, fc) = psi.sin_cos();
                Step {
                    wanted: (wc, ws),
                    facing: (fc, fs),
                }
            })
            .collect();
        let positions = (0..horizon)
            .flat_map(|k| people.iter().map(move |p| p.at(k)))
            .collect();
        let margins = (0..horizon)
            .flat_map(|k| people.iter().map(move |p| p.margin_at(k)))
            .collect();
        Self {
            people,
            distance,
            steps,
            positions,
            margins,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Controller {
    pub drive: DiffDrive,
    pub config: ControllerConfig,
}

impl Controller {
    pub fn new(drive: DiffDrive, config: ControllerConfig) -> Result<Self, FollowError> {
        drive.limits.check()?;
        within("dt", drive.dt, bounds::DT.0, bounds::DT.1)?;
        config.check()?;
        Ok(Self { drive, config })
    }

    /// Rolls `L` command sequences out from `state` after `previous`, through the drive's
    /// limits: `desired` and `executed` hold `L` sequences of `horizon` commands one after the
    /// other; the executed commands are written and each sequence's score returned. The lanes
    /// advance side by side (one step of every lane, then the next step), so the long chains of
    /// dependent arithmetic of independent samples overlap; each lane's numbers are what one
    /// lane alone would give.
    ///
    /// The pose advances as `exact_step` does, with the heading carried as its cosine and sine
    /// and the turn's factors from their series (`turn`): the same arcs to within rounding,
    /// without a library call in the loop, so the lanes' arithmetic overlaps. The plan's
    /// reported path is `exact_step`'s own (`Controller::path`).
    #[inline(always)]
    fn rollout<const L: usize>(
        &self,
        state: RobotState,
        previous: Command,
        desired: &[Command],
        scene: &Scene,
        executed: &mut [Command],
    ) -> [Score; L] {
        let cfg = &self.config;
        let lim = &self.drive.limits;
        let (dt, h) = (self.drive.dt, cfg.horizon);
        let (sin0, cos0) = state.theta.sin_cos();
        let (mut x, mut y) = ([state.position.x; L], [state.position.y; L]);
        let (mut sin_t, mut cos_t) = ([sin0; L], [cos0; L]);
        let (mut v, mut w) = ([previous.v; L], [previous.omega; L]);
        let mut cost = [0.0; L];
        let mut clearance = [f64::INFINITY; L];
        let mut weight = 1.0;
        let people = scene.people.len();
        // Each step runs as short loops over the lanes without library calls or data-dependent
        // branches, which the compiler may turn into vector instructions (a rare wide turn is
        // redone after).
        for k in 0..h {
            let st = &scene.steps[k];
            let at = &scene.positions[k * people..][..people];
            let margin = &scene.margins[k * people..][..people];
            let hip = at[0];
            let grown = cfg.clearance_growth * (k + 1) as f64 * dt;
            let (mut a, mut b, mut sin_p, mut cos_p) = ([0.0; L], [0.0; L], [0.0; L], [0.0; L]);
            let mut c = [0.0; L];
            for l in 0..L {
                let next = lim.reachable(Command::new(v[l], w[l]), desired[l * h + k], dt);
                let (nv, nw) = (next.v, next.omega);
                c[l] = cfg.w_smooth * ((nv - v[l]).powi(2) + (nw - w[l]).powi(2));
                (v[l], w[l]) = (nv, nw);
                (a[l], b[l], sin_p[l], cos_p[l]) = turn_series(nw * dt);
            }
            for l in 0..L {
                if (w[l] * dt).abs() >= SERIES_TURN {
                    (a[l], b[l], sin_p[l], cos_p[l]) = turn(w[l] * dt);
                }
                executed[l * h + k] = Command::new(v[l], w[l]);
            }
            let mut d = [0.0; L];
            for l in 0..L {
                let (bx, by) = (v[l] * dt * a[l], v[l] * dt * b[l]);
                x[l] += cos_t[l] * bx - sin_t[l] * by;
                y[l] += sin_t[l] * bx + cos_t[l] * by;
                (cos_t[l], sin_t[l]) = (
                    cos_t[l] * cos_p[l] - sin_t[l] * sin_p[l],
                    sin_t[l] * cos_p[l] + cos_t[l] * sin_p[l],
                );
                // Where the robot stands around the followed person predicted for this step.
                let (rx, ry) = (x[l] - hip.x, y[l] - hip.y);
                d[l] = (rx * rx + ry * ry).sqrt();
                let along = rx * st.wanted.0 + ry * st.wanted.1;
                let cos_beta = if d[l] > 0.0 { along / d[l] } else { 1.0 };
                let facing = cos_t[l] * st.facing.0 + sin_t[l] * st.facing.1;
                c[l] += weight
                    * (cfg.w_distance * (d[l] - scene.distance).powi(2)
                        + cfg.w_bearing * (1.0 - cos_beta)
                        + cfg.w_heading * (1.0 - facing));
                if cfg.w_reward > 0.0 {
                    let across = st.wanted.0 * ry - st.wanted.1 * rx;
                    let beta = abs_atan2(across.abs(), along).to_degrees();
                    c[l] += weight * cfg.w_reward * (1.0 - lbgp_reward_select(d[l], beta));
                }
            }
            // Clearance from every person, predicted for this step (grown with look-ahead)
            // and, over the first steps, as observed now. (`hypot` is exact but several times
            // slower than the square root.) The followed person's distance is `d`.
            let with_now = k < cfg.now_steps;
            let ahead = (k + 1) as f64 * dt;
            let reach = 0.5 * cfg.now_accel * ahead * ahead;
            for (j, p) in at.iter().enumerate() {
                let person = &scene.people[j];
                let now = person.now + person.velocity * ahead;
                for l in 0..L {
                    let dj = if j == 0 {
                        d[l]
                    } else {
                        ((x[l] - p.x).powi(2) + (y[l] - p.y).powi(2)).sqrt()
                    };
                    let dk = dj - grown - margin[j];
                    let mut near = dk;
                    if with_now {
                        let dn = ((x[l] - now.x).powi(2) + (y[l] - now.y).powi(2)).sqrt() - reach;
                        near = near.min(dn);
                        c[l] += weight * cfg.w_now * (cfg.safe_clearance - dn).max(0.0).powi(2);
                    }
                    clearance[l] = clearance[l].min(near);
                    c[l] += weight * cfg.w_clearance * (cfg.safe_clearance - dk).max(0.0).powi(2);
                }
            }
            for l in 0..L {
                cost[l] += c[l];
            }
            weight *= cfg.discount;
        }
        std::array::from_fn(|l| Score {
            cost: cost[l],
            clearance: clearance[l],
            feasible: clearance[l] >= cfg.min_clearance,
        })
    }

    /// `rollout::<LANES>`, compiled for AVX2 where the CPU has it (its lanes then run as 4-wide
    /// vectors). Without FMA, so every operation rounds as the portable build's: the same bits.
    fn rollout_lanes(
        &self,
        state: RobotState,
        previous: Command,
        desired: &[Command],
        scene: &Scene,
        executed: &mut [Command],
    ) -> [Score; LANES] {
        #[cfg(target_arch = "x86_64")]
        if std::is_x86_feature_detected!("avx2") {
            #[target_feature(enable = "avx2")]
            fn avx2(
                c: &Controller,
                state: RobotState,
                previous: Command,
                desired: &[Command],
                scene: &Scene,
                executed: &mut [Command],
            ) -> [Score; LANES] {
                c.rollout::<LANES>(state, previous, desired, scene, executed)
            }
            // SAFETY: the CPU has AVX2 (detected just above); `avx2` is safe code otherwise.
            return unsafe { avx2(self, state, previous, desired, scene, executed) };
        }
        self.rollout::<LANES>(state, previous, desired, scene, executed)
    }

    /// Every sample of `desired` rolled out (`samples x horizon` commands), its executed
    /// commands into `executed` and its score appended to `scores`, in sample order. Split into
    /// contiguous runs of whole lane groups over `threads` threads when there are enough.
    fn roll_all(
        &self,
        state: RobotState,
        previous: Command,
        desired: &[Command],
        scene: &Scene,
        executed: &mut [Command],
        scores: &mut Vec<Score>,
    ) {
        let h = self.config.horizon;
        let n = desired.len() / h;
        let run = |d: &[Command], out: &mut [Command]| -> Vec<Score> {
            let m = d.len() / h;
            let mut got = Vec::with_capacity(m);
            let lanes = m / LANES * LANES;
            for i in (0..lanes).step_by(LANES) {
                let (d, out) = (&d[i * h..][..LANES * h], &mut out[i * h..][..LANES * h]);
                got.extend(self.rollout_lanes(state, previous, d, scene, out));
            }
            for i in lanes..m {
                let (d, out) = (&d[i * h..][..h], &mut out[i * h..][..h]);
                got.extend(self.rollout::<1>(state, previous, d, scene, out));
            }
            got
        };
        let threads = self
            .config
            .threads
            .min(crate::pool::cpus())
            .min(n / LANES)
            .max(1);
        let pool = (threads > 1).then(|| crate::pool::get(threads)).flatten();
        let Some(pool) = pool else {
            scores.extend(run(desired, executed));
            return;
        };
        // Contiguous runs of whole lane groups, one per thread.
        let per = n.div_ceil(threads).div_ceil(LANES) * LANES * h;
        let parts: Vec<Vec<Score>> = pool.install(|| {
            use rayon::prelude::*;
            desired
                .par_chunks(per)
                .zip(executed.par_chunks_mut(per))
                .map(|(d, out)| run(d, out))
                .collect()
        });
        scores.extend(parts.into_iter().flatten());
    }

    /// The poses after each of `commands`, as the drive moves (`exact_step`).
    pub fn path(&self, state: RobotState, commands: &[Command]) -> Vec<RobotState> {
        let mut s = state;
        commands
            .iter()
            .map(|&c| {
                s = exact_step(s, c, self.drive.dt);
                s
            })
            .collect()
    }

    /// The command for this period. `people[0]` is the person followed (with headings), the
    /// others are kept clear of. `previous`: the command executed in the last period. `warm`:
    /// the last period's `Solution::commands` (shifted by one step here), or none.
    pub fn control(
        &self,
        state: RobotState,
        previous: Command,
        people: &[Person],
        warm: Option<&[Command]>,
    ) -> Result<Solution, FollowError> {
        state.check()?;
        previous.check()?;
        let Some(followed) = people.first() else {
            return Err(FollowError::Shape(
                "need the followed person's prediction".into(),
            ));
        };
        if followed.headings.is_empty() {
            return Err(FollowError::Shape(
                "the followed person needs a heading per predicted position".into(),
            ));
        }
        for (i, p) in people.iter().enumerate() {
            p.check(&if i == 0 {
                "followed person".to_string()
            } else {
                format!("person {i}")
            })?;
        }
        let cfg = &self.config;
        let work = cfg.samples * cfg.horizon * cfg.iterations * people.len();
        if work > MAX_CONTROL_WORK {
            return Err(FollowError::OutOfRange {
                what: "samples x horizon x iterations x people".into(),
                rule: format!("at most {MAX_CONTROL_WORK}"),
                value: work as f64,
            });
        }
        if let Some(w) = warm {
            for c in w {
                c.check()?;
            }
        }
        let h = cfg.horizon;
        let distance = (cfg.distance
            + cfg.speed_gain * path_speed(&followed.positions, self.drive.dt))
        .clamp(cfg.min_distance, cfg.max_distance);
        let scene = Scene::new(people, distance, cfg.bearing, h);

        // The nominal sequence: the last solution moved on by one step, its last command held.
        let mut nominal: Vec<Command> = match warm {
            Some(w) if !w.is_empty() => (0..h).map(|k| w[(k + 1).min(w.len() - 1)]).collect(),
            _ => vec![previous; h],
        };
        let knots = (h - 1) / cfg.knot_every + 2;
        let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed as u64);
        let n = cfg.samples;
        let mut desired = vec![Command::default(); n * h];
        let mut executed = vec![Command::default(); n * h];
        let mut scores = Vec::with_capacity(n);
        let mut noise = vec![(0.0, 0.0); knots];
        let mut best: Option<(Score, Vec<Command>)> = None;
        let mut keep = |score: Score, commands: &[Command]| {
            if best.as_ref().is_none_or(|(b, _)| score.better_than(b)) {
                best = Some((score, commands.to_vec()));
            }
        };
        for _ in 0..cfg.iterations {
            // Sample 0 is the nominal sequence itself, sample 1 brakes to a stop, the others
            // perturb the nominal by noise drawn at the knots and interpolated between them.
            for (i, seq) in desired.chunks_exact_mut(h).enumerate() {
                if i == 1 {
                    seq.fill(Command::default());
                    continue;
                }
                for n in noise.iter_mut() {
                    *n = if i == 0 {
                        (0.0, 0.0)
                    } else {
                        let a: f64 = StandardNormal.sample(&mut rng);
                        let b: f64 = StandardNormal.sample(&mut rng);
                        (cfg.sigma_v * a, cfg.sigma_omega * b)
                    };
                }
                // Knot j covers steps j * knot_every.. (walked in order: no division per step).
                let span = 1.0 / cfg.knot_every as f64;
                for (j, run) in seq.chunks_mut(cfg.knot_every).enumerate() {
                    let (a, b) = (noise[j], noise[j + 1]);
                    for (f, c) in run.iter_mut().enumerate() {
                        let k = j * cfg.knot_every + f;
                        let f = f as f64 * span;
                        *c = Command::new(
                            nominal[k].v + a.0 + f * (b.0 - a.0),
                            nominal[k].omega + a.1 + f * (b.1 - a.1),
                        );
                    }
                }
            }
            scores.clear();
            self.roll_all(
                state,
                previous,
                &desired,
                &scene,
                &mut executed,
                &mut scores,
            );
            for (i, score) in scores.iter().enumerate() {
                keep(*score, &executed[i * h..][..h]);
            }
            // The exponentially weighted mean of the feasible samples' executed commands (all
            // of them when none is feasible, weighed by their safety instead).
            let any_feasible = scores.iter().any(|s| s.feasible);
            let energy = |s: &Score| {
                if any_feasible {
                    s.feasible.then_some(s.cost)
                } else {
                    Some(s.cost + INFEASIBLE * (cfg.min_clearance - s.clearance))
                }
            };
            let low = scores
                .iter()
                .filter_map(energy)
                .fold(f64::INFINITY, f64::min);
            let weights: Vec<f64> = scores
                .iter()
                .map(|s| energy(s).map_or(0.0, |e| (-(e - low) / cfg.temperature).exp()))
                .collect();
            let total: f64 = weights.iter().sum();
            for (k, n) in nominal.iter_mut().enumerate() {
                let (mut v, mut w) = (0.0, 0.0);
                for (i, wt) in weights.iter().enumerate() {
                    let c = executed[i * h + k];
                    v += wt * c.v;
                    w += wt * c.omega;
                }
                *n = Command::new(v / total, w / total);
            }
            // The new mean is a candidate too (it is what MPPI sends).
            let out = &mut executed[..h];
            let [score] = self.rollout::<1>(state, previous, &nominal, &scene, out);
            keep(score, out);
        }
        let (score, commands) =
            best.ok_or_else(|| FollowError::Shape("controller produced no candidate".into()))?;
        let path = self.path(state, &commands);
        let solution = Solution {
            command: commands[0],
            commands,
            path,
            cost: score.cost,
            min_clearance: score.clearance,
            feasible: score.feasible,
        };
        finite_result(
            "control",
            &[
                solution.command.v,
                solution.command.omega,
                solution.cost,
                solution.min_clearance,
            ],
        )?;
        Ok(solution)
    }
}

/// Below this |omega dt| the rollout's turn factors come from their series (`turn`).
const SERIES_TURN: f64 = 0.5;

/// `sin(phi) / phi`, `(1 - cos(phi)) / phi`, `sin(phi)` and `cos(phi)` for one step's turn.
/// Below `SERIES_TURN` from Taylor series to `phi^14` (the first term left out is below 1e-16
/// there), else from the library.
#[inline(always)]
fn turn(phi: f64) -> (f64, f64, f64, f64) {
    if phi.abs() < SERIES_TURN {
        turn_series(phi)
    } else {
        let (sin_p, cos_p) = phi.sin_cos();
        let (a, b) = turn_factors(phi, sin_p, cos_p);
        (a, b, sin_p, cos_p)
    }
}

/// `turn`'s series, valid below `SERIES_TURN`.
#[inline(always)]
fn turn_series(phi: f64) -> (f64, f64, f64, f64) {
    {
        let p2 = phi * phi;
        // sin(phi) / phi = sum (-p2)^n / (2n + 1)!, (1 - cos(phi)) / phi = phi sum (-p2)^n / (2n + 2)!
        let a = 1.0
            - p2 * (1.0 / 6.0)
                * (1.0
                    - p2 * (1.0 / 20.0)
                        * (1.0
                            - p2 * (1.0 / 42.0)
                                * (1.0
                                    - p2 * (1.0 / 72.0)
                                        * (1.0
                                            - p2 * (1.0 / 110.0) * (1.0 - p2 * (1.0 / 156.0))))));
        let b = phi
            * 0.5
            * (1.0
                - p2 * (1.0 / 12.0)
                    * (1.0
                        - p2 * (1.0 / 30.0)
                            * (1.0
                                - p2 * (1.0 / 56.0)
                                    * (1.0
                                        - p2 * (1.0 / 90.0)
                                            * (1.0
                                                - p2 * (1.0 / 132.0)
                                                    * (1.0 - p2 * (1.0 / 182.0)))))));
        (a, b, phi * a, 1.0 - phi * b)
    }
}

/// `atan2(y, x)` for `y >= 0`, in [0, pi], to within 1e-9 rad (the bearing in the reward's
/// cost, where a millionth of a degree does not matter): the octant reduced to |u| <=
/// tan(pi / 8), then atan's series to `u^21`.
#[inline(always)]
fn abs_atan2(y: f64, x: f64) -> f64 {
    use std::f64::consts::{FRAC_PI_2, FRAC_PI_4, PI};
    // 1 / (2n + 1), n = 0..=10: multiplications, not divisions, in the series.
    const ODD: [f64; 11] = {
        let mut r = [0.0; 11];
        let mut n = 0;
        while n < 11 {
            r[n] = 1.0 / (2 * n + 1) as f64;
            n += 1;
        }
        r
    };
    // Written with selects, not branches, so a loop over lanes can run it as vectors.
    let (ax, ay) = (x.abs(), y);
    let (lo, hi) = (ax.min(ay), ax.max(ay));
    // t = min / max in [0, 1]; above tan(pi / 8) use atan(t) = pi / 4 + atan((t - 1) / (t + 1)).
    let t = if hi > 0.0 { lo / hi } else { 0.0 };
    let reduce = t > 0.414_213_562_373_095_1;
    let u = if reduce { (t - 1.0) / (t + 1.0) } else { t };
    let base = if reduce { FRAC_PI_4 } else { 0.0 };
    let u2 = u * u;
    let mut series = ODD[10];
    for inv in ODD[..10].iter().rev() {
        series = inv - u2 * series;
    }
    let a = base + u * series;
    let a = if ay > ax { FRAC_PI_2 - a } else { a };
    if x < 0.0 {
        PI - a
    } else {
        a
    }
}

/// `lbgp_reward`, its branches written as selects (the same numbers; a test checks it).
#[inline(always)]
fn lbgp_reward_select(d: f64, bearing_deg: f64) -> f64 {
    let off = (d - 1.5).abs();
    let band = off < 0.5;
    let r = if d < 0.5 {
        -1.3
    } else if band {
        0.5 * (0.5 - off)
    } else if d >= 2.0 {
        -(0.25 * (d - 2.0))
    } else if d < 1.0 {
        -(1.0 - d)
    } else {
        0.0
    };
    let b = bearing_deg.abs();
    let zone = b < super::reward::ZONE_BEARING_DEG;
    let r = r + if zone {
        0.5 * (super::reward::ZONE_BEARING_DEG - b) / super::reward::ZONE_BEARING_DEG
    } else {
        -(0.25 * b / 180.0)
    };
    let r = r + if band && zone { 0.25 } else { 0.0 };
    r.clamp(-1.0, 1.0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::follow::reward::{in_zone, lbgp_reward};
    use crate::follow::{wrap_angle, Limits};

    #[test]
    fn observed_now_is_the_newest_hip_and_its_velocity_over_the_last_frames() {
        let hips: Vec<Point2<f64>> = (0..10)
            .map(|i| Point2::new(0.12 * i as f64, -0.05 * i as f64))
            .collect();
        let (now, v) = observed_now(&hips, NOW_VELOCITY_FRAMES, 0.1).unwrap();
        assert_eq!(now, hips[9]);
        assert!((v - Vector2::new(1.2, -0.5)).norm() < 1e-12);
        assert_eq!(
            observed_now(&hips[..1], 5, 0.1).unwrap().1,
            Vector2::zeros()
        );
        assert_eq!(observed_now(&hips, 0, 0.1).unwrap().1, Vector2::zeros());
        assert!(observed_now(&[], 5, 0.1).is_err());
        let lost = [Point2::new(f64::NAN, 0.0), Point2::new(0.0, 0.0)];
        assert!(observed_now(&lost, 5, 0.1).is_err());
    }

    fn fast() -> DiffDrive {
        DiffDrive::new(
            Limits {
                v_max: 1.8,
                v_min: -0.3,
                omega_max: 2.5,
                accel_max: 1.5,
                alpha_max: 3.0,
                radius: 0.25,
            },
            0.1,
        )
        .unwrap()
    }

    /// The person's true path: position and heading at time t (s).
    type Walk = dyn Fn(f64) -> (Point2<f64>, f64);

    /// The person's true future (the oracle) for the 20 steps after time t.
    fn future(walk: &Walk, t: f64, now: bool) -> Person {
        let (positions, headings) = (1..=20).map(|k| walk(t + 0.1 * k as f64)).unzip();
        let now = if now { walk(t).0 } else { walk(t + 0.1).0 };
        Person {
            positions,
            headings,
            now,
            velocity: Vector2::zeros(),
            margins: Vec::new(),
        }
    }

    /// Closed loop from `start`; returns the share of steps in the zone from `settle` seconds on
    /// and the smallest distance to the person.
    fn follow(
        c: &Controller,
        walk: &Walk,
        start: RobotState,
        settle: f64,
        seconds: f64,
    ) -> (f64, f64) {
        let (mut s, mut u) = (start, Command::default());
        let mut warm: Option<Vec<Command>> = None;
        let (mut zone, mut counted, mut closest) = (0, 0, f64::INFINITY);
        let steps = (seconds * 10.0) as usize;
        for n in 0..steps {
            let t = n as f64 * 0.1;
            let person = future(walk, t, true);
            let sol = c.control(s, u, &[person], warm.as_deref()).unwrap();
            (s, u) = c.drive.step(s, u, sol.command);
            warm = Some(sol.commands);
            let (p, psi) = walk(t + 0.1);
            let rel = s.position - p;
            closest = closest.min(rel.norm());
            if t >= settle {
                let bearing = wrap_angle(rel.y.atan2(rel.x) - psi).to_degrees();
                zone += in_zone(rel.norm(), bearing) as usize;
                counted += 1;
            }
        }
        (zone as f64 / counted as f64, closest)
    }

    fn controller() -> Controller {
        Controller::new(fast(), ControllerConfig::default()).unwrap()
    }

    #[test]
    fn holds_the_pose_ahead_of_a_straight_walker_from_every_side() {
        let c = controller();
        let walk = |t: f64| (Point2::new(1.3 * t, 0.0), 0.0);
        for (x, y) in [(1.5, 0.0), (-1.75, 0.0), (0.0, 1.75), (0.0, -1.75)] {
            // From behind, a base 0.5 m/s faster than the walker needs about 7 s to pass.
            let (zone, closest) = follow(&c, &walk, RobotState::new(x, y, 0.0), 10.0, 25.0);
            assert!(zone > 0.9, "start ({x}, {y}): in the zone {zone}");
            assert!(closest > 0.6, "start ({x}, {y}): {closest} m");
        }
    }

    #[test]
    fn follows_a_turning_stopping_and_returning_walker() {
        let c = controller();
        // Walks 4 s, turns left through 90 degrees over 3 s, stops for 3 s, turns back on the
        // spot and walks back.
        let walk = |t: f64| {
            let v = 1.2;
            if t < 4.0 {
                (Point2::new(v * t, 0.0), 0.0)
            } else if t < 7.0 {
                let r = v * 3.0 / std::f64::consts::FRAC_PI_2;
                let a = (t - 4.0) / 3.0 * std::f64::consts::FRAC_PI_2;
                (Point2::new(4.8 + r * a.sin(), r * (1.0 - a.cos())), a)
            } else {
                let r = v * 3.0 / std::f64::consts::FRAC_PI_2;
                let corner = Point2::new(4.8 + r, r);
                if t < 10.0 {
                    (corner, std::f64::consts::FRAC_PI_2)
                } else if t < 11.0 {
                    let a = std::f64::consts::FRAC_PI_2 + (t - 10.0) * std::f64::consts::PI;
                    (corner, a)
                } else {
                    let back = corner - nalgebra::Vector2::new(0.0, v * (t - 11.0));
                    (back, -std::f64::consts::FRAC_PI_2)
                }
            }
        };
        let (zone, closest) = follow(&c, &walk, RobotState::new(1.5, 0.0, 0.0), 0.0, 18.0);
        assert!(zone > 0.6, "in the zone {zone}");
        assert!(closest > 0.6, "{closest} m");
    }

    #[test]
    fn never_plans_into_a_predicted_person() {
        let c = controller();
        // The robot behind the followed person; a bystander crosses between them.
        let walk = |t: f64| (Point2::new(1.0 * t, 0.0), 0.0);
        let mut s = RobotState::new(-1.75, 0.0, 0.0);
        let mut u = Command::default();
        let mut warm: Option<Vec<Command>> = None;
        for n in 0..80 {
            let t = n as f64 * 0.1;
            let followed = future(&walk, t, true);
            let cross = |t: f64| Point2::new(1.0 + 0.3 * t, -3.0 + 1.0 * t);
            let bystander = Person {
                positions: (1..=20).map(|k| cross(t + 0.1 * k as f64)).collect(),
                headings: vec![],
                now: cross(t),
                velocity: Vector2::zeros(),
                margins: Vec::new(),
            };
            let people = [followed.clone(), bystander.clone()];
            let sol = c.control(s, u, &people, warm.as_deref()).unwrap();
            if sol.feasible {
                for (k, p) in sol.path.iter().enumerate() {
                    for person in &people {
                        let d = (p.position - person.at(k)).norm();
                        assert!(d >= 0.7 + 0.01 * (k + 1) as f64 - 1e-9, "{n} {k} {d}");
                    }
                }
            }
            (s, u) = c.drive.step(s, u, sol.command);
            warm = Some(sol.commands);
            assert!((s.position - walk(t + 0.1).0).norm() > 0.5);
            assert!((s.position - cross(t + 0.1)).norm() > 0.5);
        }
    }

    #[test]
    fn the_clearance_from_the_person_observed_now_grows_by_their_reach() {
        // A person standing 0.9 m behind a TurtleBot2-class robot at rest: kept clear of as they
        // stand, but not if they may speed up at 3 m/s^2 (1.5 m in the first second, more than
        // the robot can open by then).
        let slow = DiffDrive::new(Limits::default(), 0.1).unwrap();
        let person = Person {
            positions: vec![Point2::origin()],
            headings: vec![0.0],
            now: Point2::origin(),
            velocity: Vector2::zeros(),
            margins: Vec::new(),
        };
        let state = RobotState::new(0.9, 0.0, 0.0);
        let solve = |now_accel: f64| {
            let config = ControllerConfig {
                now_accel,
                ..ControllerConfig::DEFAULT
            };
            Controller::new(slow, config)
                .unwrap()
                .control(
                    state,
                    Command::default(),
                    std::slice::from_ref(&person),
                    None,
                )
                .unwrap()
        };
        let (still, reaching) = (solve(0.0), solve(3.0));
        assert!(still.feasible && !reaching.feasible);
        assert!(reaching.min_clearance < still.min_clearance - 0.5);
        let bad = ControllerConfig {
            now_accel: f64::NAN,
            ..ControllerConfig::DEFAULT
        };
        assert!(Controller::new(slow, bad).is_err());
    }

    #[test]
    fn same_bits_on_repeat_and_across_threads() {
        let c = controller();
        let walk = |t: f64| (Point2::new(1.1 * t, 0.2 * t), 0.18);
        let person = future(&walk, 0.0, true);
        let s = RobotState::new(-0.5, 1.5, 0.3);
        let u = Command::new(0.4, -0.2);
        let a = c
            .control(s, u, std::slice::from_ref(&person), None)
            .unwrap();
        let threads: Vec<_> = (0..4)
            .map(|_| {
                let p = person.clone();
                std::thread::spawn(move || c.control(s, u, &[p], None).unwrap())
            })
            .collect();
        for t in threads {
            assert_eq!(t.join().unwrap(), a);
        }
        // Split over any number of threads, the same bits.
        for threads in [1, 3, 8] {
            let cfg = ControllerConfig {
                threads,
                samples: 99,
                ..c.config
            };
            let one = Controller::new(c.drive, ControllerConfig { threads: 1, ..cfg }).unwrap();
            let many = Controller::new(c.drive, cfg).unwrap();
            let p = std::slice::from_ref(&person);
            assert_eq!(one.control(s, u, p, None), many.control(s, u, p, None));
        }
        let l = c.drive.limits;
        assert!((a.command.v - u.v).abs() <= l.accel_max * 0.1 + 1e-12);
        assert!((a.command.omega - u.omega).abs() <= l.alpha_max * 0.1 + 1e-12);
        assert_eq!(a.commands.len(), 20);
        assert_eq!(a.path.len(), 20);
    }

    #[test]
    fn series_match_the_library() {
        for i in -2000..=2000 {
            let phi = i as f64 * 0.5e-3;
            let (a, b, s, c) = turn(phi);
            assert!(
                (s - phi.sin()).abs() < 1e-15 && (c - phi.cos()).abs() < 1e-15,
                "{phi}"
            );
            let (ea, eb) = if phi == 0.0 {
                (1.0, 0.0)
            } else {
                (phi.sin() / phi, (1.0 - phi.cos()) / phi)
            };
            assert!((a - ea).abs() < 1e-12 && (b - eb).abs() < 1e-12, "{phi}");
        }
        for i in 0..=720 {
            let angle = i as f64 * std::f64::consts::PI / 720.0;
            for r in [1e-6, 0.3, 2.0] {
                let (y, x) = (r * angle.sin(), r * angle.cos());
                let got = abs_atan2(y.abs(), x);
                assert!((got - y.abs().atan2(x)).abs() < 1e-9, "{angle} {got}");
            }
        }
        assert_eq!(abs_atan2(0.0, 0.0), 0.0);
        for i in 0..=400 {
            for j in 0..=360 {
                let (d, b) = (i as f64 * 0.0125, j as f64 * 0.5);
                assert_eq!(lbgp_reward_select(d, b), lbgp_reward(d, b), "{d} {b}");
            }
        }
    }

    #[test]
    fn rollout_moves_as_the_drive_does() {
        // The rollout's incremental heading against `exact_step`, over sharp and gentle turns.
        let c = controller();
        let walk = |t: f64| (Point2::new(t, 0.0), 0.0);
        let person = future(&walk, 0.0, true);
        let people = [person];
        let scene = Scene::new(&people, 1.5, 0.0, 20);
        let desired: Vec<Command> = (0..20)
            .map(|k| Command::new(1.5 - 0.1 * k as f64, 2.4 * (k as f64 * 0.7).sin()))
            .collect();
        let start = RobotState::new(0.3, -0.2, 2.9);
        let mut executed = vec![Command::default(); 20];
        let [score] = c.rollout::<1>(start, Command::default(), &desired, &scene, &mut executed);
        // Side by side with other lanes, a lane's numbers are its own.
        let four: Vec<Command> = (0..4).flat_map(|_| desired.iter().copied()).collect();
        let mut out4 = vec![Command::default(); 80];
        let scores = c.rollout::<4>(start, Command::default(), &four, &scene, &mut out4);
        assert!(scores
            .iter()
            .all(|s| s.cost == score.cost && s.clearance == score.clearance));
        assert_eq!(&out4[60..], &executed[..]);
        let path = c.path(start, &executed);
        // The scored clearance is the exact path's, to within rounding.
        let growth = c.config.clearance_growth * c.drive.dt;
        let exact = path
            .iter()
            .enumerate()
            .map(|(k, s)| (s.position - people[0].at(k)).norm() - growth * (k + 1) as f64)
            .chain(path[..10].iter().enumerate().map(|(k, s)| {
                let ahead = (k + 1) as f64 * c.drive.dt;
                let reach = 0.5 * c.config.now_accel * ahead * ahead;
                (s.position - people[0].now).norm() - reach
            }))
            .fold(f64::INFINITY, f64::min);
        assert!(
            (score.clearance - exact).abs() < 1e-9,
            "{} {exact}",
            score.clearance
        );
    }

    #[test]
    fn bad_config_and_input_are_rejected() {
        for bad in [
            ControllerConfig {
                samples: 1,
                ..ControllerConfig::DEFAULT
            },
            ControllerConfig {
                temperature: 0.0,
                ..ControllerConfig::DEFAULT
            },
            ControllerConfig {
                sigma_v: f64::NAN,
                ..ControllerConfig::DEFAULT
            },
            ControllerConfig {
                safe_clearance: 0.5,
                ..ControllerConfig::DEFAULT
            },
            ControllerConfig {
                w_now: -1.0,
                ..ControllerConfig::DEFAULT
            },
            ControllerConfig {
                samples: 100_000,
                horizon: 1000,
                ..ControllerConfig::DEFAULT
            },
        ] {
            assert!(Controller::new(fast(), bad).is_err(), "{bad:?}");
        }
        let c = controller();
        let s = RobotState::new(0.0, 0.0, 0.0);
        let u = Command::default();
        assert!(c.control(s, u, &[], None).is_err());
        let nan = Person {
            positions: vec![Point2::new(f64::NAN, 0.0)],
            headings: vec![0.0],
            now: Point2::origin(),
            velocity: Vector2::zeros(),
            margins: Vec::new(),
        };
        assert!(c.control(s, u, &[nan], None).is_err());
        let headless = Person {
            positions: vec![Point2::new(1.0, 0.0)],
            headings: vec![],
            now: Point2::origin(),
            velocity: Vector2::zeros(),
            margins: Vec::new(),
        };
        assert!(c.control(s, u, &[headless], None).is_err());
        let ok = Person {
            positions: vec![Point2::new(3.0, 0.0)],
            headings: vec![0.0],
            now: Point2::new(3.0, 0.0),
            velocity: Vector2::zeros(),
            margins: Vec::new(),
        };
        let warm = [Command::new(f64::INFINITY, 0.0)];
        assert!(c.control(s, u, &[ok], Some(&warm)).is_err());
    }
}
