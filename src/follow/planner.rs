//! The local planner: sample target commands over the whole velocity box, roll each out over
//! the prediction horizon under the acceleration limits, score it against the goal pose and the
//! clearance from the human predicted *for the same step*, and send the first command of the
//! best. Deterministic: a fixed candidate order and strict comparisons (the first best wins).

use nalgebra::Point2;

use super::diff_drive::{exact_step, Command, DiffDrive, RobotState};
use super::{at_least, bounds, count, finite_result, within, wrap_angle, FollowError};

/// The most rollout steps one plan call may take (`v_samples * omega_samples * horizon`; the
/// default is 3300): about a second on a laptop core.
pub const MAX_PLAN_WORK: usize = 4_000_000;

/// Sampling, horizon and cost weights.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlannerConfig {
    /// Rollout steps of the drive's `dt` (20 x 0.1 s = the 2 s prediction).
    pub horizon: usize,
    /// Target forward speeds sampled evenly over [v_min, v_max] (>= 2).
    pub v_samples: usize,
    /// Target turn rates sampled evenly over [-omega_max, omega_max] (>= 2).
    pub omega_samples: usize,
    /// Hard limit: a rollout that comes closer than this (robot centre to human hip, m) to the
    /// human of the same step is rejected.
    pub min_clearance: f64,
    /// Soft limit: closer than this is penalised quadratically.
    pub safe_clearance: f64,
    /// Both clearances grow by this much per second of look-ahead (m/s): the further ahead, the
    /// less the human's predicted position can be trusted, and a human predicted to stand still
    /// may walk on. 0 trusts the prediction completely.
    pub clearance_growth: f64,
    /// Cost per metre of distance to the goal position.
    pub w_position: f64,
    /// Cost per radian of heading error against the goal's orientation (faded with the distance
    /// to the goal d: 1 / (1 + 25 d^2)).
    pub w_heading: f64,
    /// Cost per m^2 of intrusion below `safe_clearance`.
    pub w_clearance: f64,
    /// Cost per (m/s)^2 + (rad/s)^2 of change from the previous command (damps chattering).
    pub w_smooth: f64,
    /// Also try each target held for only a half and a quarter of the horizon, then braking to
    /// a stop: a held command alone cannot stop on a goal that is off its arc.
    pub brake_candidates: bool,
}

impl PlannerConfig {
    /// The default (a `const`, so the Python bindings' defaults are this one value).
    pub const DEFAULT: Self = Self {
        horizon: 20,
        v_samples: 11,
        omega_samples: 15,
        min_clearance: 0.7,
        safe_clearance: 1.0,
        clearance_growth: 0.3,
        w_position: 1.0,
        w_heading: 0.2,
        w_clearance: 4.0,
        w_smooth: 0.05,
        brake_candidates: true,
    };
}

default_is_const!(PlannerConfig);

impl PlannerConfig {
    pub fn check(&self) -> Result<(), FollowError> {
        count("horizon", self.horizon, 1, 10_000)?;
        count("v_samples", self.v_samples, 2, 10_000)?;
        count("omega_samples", self.omega_samples, 2, 10_000)?;
        // Memory is bounded by design (candidates are scored as they are made); the work of one
        // plan call is bounded here, so no setting can stall a control loop for minutes.
        let work = self.v_samples * self.omega_samples * self.horizon;
        if work > MAX_PLAN_WORK {
            return Err(FollowError::OutOfRange {
                what: "v_samples x omega_samples x horizon".into(),
                rule: format!("at most {MAX_PLAN_WORK}"),
                value: work as f64,
            });
        }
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
        for (what, w) in [
            ("w_position", self.w_position),
            ("w_heading", self.w_heading),
            ("w_clearance", self.w_clearance),
            ("w_smooth", self.w_smooth),
        ] {
            within(what, w, 0.0, bounds::WEIGHT)?;
        }
        Ok(())
    }
}

/// The chosen command and why.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Plan {
    /// The command to send now (reachable from the previous one).
    pub command: Command,
    /// The target the rollout ramps to, and for how many steps before braking.
    pub target: Command,
    pub hold: usize,
    pub cost: f64,
    /// Smallest robot-human distance over the rollout, m, less the clearance growth of each step
    /// (so it compares with `min_clearance` directly).
    pub min_clearance: f64,
    /// False when every candidate broke the hard clearance (the safest one was taken).
    pub feasible: bool,
}

/// What one plan call scores against.
struct Scene<'a> {
    humans: &'a [Point2<f64>],
    goal: Point2<f64>,
    goal_theta: f64,
    first_goal: usize,
}

/// A rollout in progress: where it is and its running scores.
#[derive(Debug, Clone, Copy)]
struct Rollout {
    state: RobotState,
    command: Command,
    first: Command,
    pos_err: f64,
    head_err: f64,
    intrusion: f64,
    clearance: f64,
}

impl Rollout {
    fn start(state: RobotState, previous: Command) -> Self {
        Self {
            state,
            command: previous,
            first: previous,
            pos_err: 0.0,
            head_err: 0.0,
            intrusion: 0.0,
            clearance: f64::INFINITY,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Planner {
    pub drive: DiffDrive,
    pub config: PlannerConfig,
}

impl Planner {
    pub fn new(drive: DiffDrive, config: PlannerConfig) -> Result<Self, FollowError> {
        drive.limits.check()?;
        within("dt", drive.dt, bounds::DT.0, bounds::DT.1)?;
        config.check()?;
        Ok(Self { drive, config })
    }

    /// How long each target is held before braking, longest first: the whole horizon, and with
    /// `brake_candidates` a half and a quarter of it.
    fn holds(&self) -> Vec<usize> {
        let h = self.config.horizon;
        if self.config.brake_candidates && h >= 4 {
            vec![h, h / 2, h / 4]
        } else {
            vec![h]
        }
    }

    /// The target commands in their fixed order: v, then omega, both ascending. The candidates
    /// are every target with every hold, hold length outer (longest first).
    fn targets(&self) -> impl Iterator<Item = Command> + '_ {
        let l = &self.drive.limits;
        let (nv, nw) = (self.config.v_samples, self.config.omega_samples);
        let lerp =
            |lo: f64, hi: f64, i: usize, n: usize| lo + (hi - lo) * i as f64 / (n - 1) as f64;
        (0..nv).flat_map(move |i| {
            (0..nw).map(move |j| {
                Command::new(
                    lerp(l.v_min, l.v_max, i, nv),
                    lerp(-l.omega_max, l.omega_max, j, nw),
                )
            })
        })
    }

    /// Steps `from..to` of a rollout towards `target`, adding to its running scores.
    fn advance(
        &self,
        mut r: Rollout,
        from: usize,
        to: usize,
        target: Command,
        scene: &Scene,
    ) -> Rollout {
        let cfg = &self.config;
        for k in from..to {
            r.command = self.drive.limit(r.command, target);
            if k == 0 {
                r.first = r.command;
            }
            r.state = exact_step(r.state, r.command, self.drive.dt);
            let human = scene.humans[k.min(scene.humans.len() - 1)];
            let grown = cfg.clearance_growth * (k + 1) as f64 * self.drive.dt;
            let d = (r.state.position - human).norm() - grown;
            r.clearance = r.clearance.min(d);
            r.intrusion += (cfg.safe_clearance - d).max(0.0).powi(2);
            if k >= scene.first_goal {
                let w = (k + 1 - scene.first_goal) as f64;
                let miss = (r.state.position - scene.goal).norm();
                r.pos_err += w * miss;
                // Orientation only matters near the goal: far away it would trap the robot
                // facing the goal's way but beside it.
                r.head_err += w * wrap_angle(r.state.theta - scene.goal_theta).abs()
                    / (1.0 + 25.0 * miss * miss);
            }
        }
        r
    }

    /// States after each of `horizon` steps when ramping from `previous` to `target` under the
    /// acceleration limits (and to a stop after `hold` steps), with the command of each step.
    pub fn rollout(
        &self,
        state: RobotState,
        previous: Command,
        target: Command,
        hold: usize,
    ) -> Vec<(RobotState, Command)> {
        let mut out = Vec::with_capacity(self.config.horizon);
        let (mut s, mut c) = (state, previous);
        for k in 0..self.config.horizon {
            c = self
                .drive
                .limit(c, if k < hold { target } else { Command::default() });
            s = exact_step(s, c, self.drive.dt);
            out.push((s, c));
        }
        out
    }

    /// Picks the command for this control period.
    ///
    /// `humans`: the predicted human (hip, ground plane) for steps 1, 2, ...; a shorter list holds
    /// its last entry (one entry = a human assumed to stand still). `goal_step` (1-based): the step
    /// the goal pose is meant for; the goal cost averages over that step and every later one, so
    /// a goal for "now" (step 1) is reached as soon as possible and then held.
    pub fn plan(
        &self,
        state: RobotState,
        previous: Command,
        humans: &[Point2<f64>],
        goal: Point2<f64>,
        goal_theta: f64,
        goal_step: usize,
    ) -> Result<Plan, FollowError> {
        state.check()?;
        previous.check()?;
        let p = bounds::POSITION;
        within("goal x", goal.x, -p, p)?;
        within("goal y", goal.y, -p, p)?;
        within("goal theta", goal_theta, -p, p)?;
        if humans.is_empty() {
            return Err(FollowError::Shape(
                "need at least one predicted human position".into(),
            ));
        }
        if let Some(i) = humans
            .iter()
            .position(|h| !(h.x.abs() <= p && h.y.abs() <= p))
        {
            return Err(FollowError::Shape(format!(
                "human position {i} is not finite or beyond +-{p:e} m"
            )));
        }
        let cfg = &self.config;
        let first_goal = goal_step.clamp(1, cfg.horizon) - 1;
        // Later steps weigh more (1, 2, 3, ...): the robot should end on the goal, not just pass it.
        let n_goal = (cfg.horizon - first_goal) as f64;
        let goal_weight = n_goal * (n_goal + 1.0) / 2.0;
        let scene = Scene {
            humans,
            goal,
            goal_theta,
            first_goal,
        };
        // A candidate held for `hold` steps shares its first `hold` steps with the same target
        // held throughout, so every target is rolled out once, with snapshots at the shorter
        // holds. Each is scored as it is made and only the best (and the safest) of each hold
        // length is kept, so memory does not grow with the sample counts; comparing the holds'
        // winners in hold order afterwards gives the first best of the fixed candidate order
        // (hold length outer, longest first; then the targets), as if all were listed.
        let holds = self.holds();
        let mut best: Vec<Option<Plan>> = vec![None; holds.len()];
        let mut safest: Vec<Option<Plan>> = vec![None; holds.len()];
        for target in self.targets() {
            let mut r = Rollout::start(state, previous);
            let mut done = 0;
            for (i, &hold) in holds.iter().enumerate().rev() {
                // Shortest hold first: advance the shared prefix, then finish a copy braking.
                r = self.advance(r, done, hold, target, &scene);
                done = hold;
                let braked = self.advance(r, hold, cfg.horizon, Command::default(), &scene);
                let plan = self.score(braked, target, hold, previous, goal_weight);
                keep(&mut best[i], &mut safest[i], plan);
            }
        }
        let (mut winner, mut fallback) = (None, None);
        for (b, s) in best.into_iter().zip(safest) {
            for plan in b.into_iter().chain(s) {
                keep(&mut winner, &mut fallback, plan);
            }
        }
        // There is always a candidate (v_samples, omega_samples >= 2), so one of the two is set.
        let plan = winner
            .or(fallback)
            .ok_or_else(|| FollowError::Shape("planner produced no candidate".into()))?;
        finite_result(
            "plan",
            &[
                plan.command.v,
                plan.command.omega,
                plan.cost,
                plan.min_clearance,
            ],
        )?;
        Ok(plan)
    }

    fn score(
        &self,
        r: Rollout,
        target: Command,
        hold: usize,
        previous: Command,
        goal_weight: f64,
    ) -> Plan {
        let cfg = &self.config;
        let smooth = (r.first.v - previous.v).powi(2) + (r.first.omega - previous.omega).powi(2);
        let cost = cfg.w_position * r.pos_err / goal_weight
            + cfg.w_heading * r.head_err / goal_weight
            + cfg.w_clearance * r.intrusion / cfg.horizon as f64
            + cfg.w_smooth * smooth;
        Plan {
            command: r.first,
            target,
            hold,
            cost,
            min_clearance: r.clearance,
            feasible: r.clearance >= cfg.min_clearance,
        }
    }
}

/// Keeps `plan` if it is the first cheapest feasible one (`best`) or, infeasible, the first
/// safest (largest clearance, then cheapest) so far.
fn keep(best: &mut Option<Plan>, safest: &mut Option<Plan>, plan: Plan) {
    if plan.feasible {
        if best.is_none_or(|b| plan.cost < b.cost) {
            *best = Some(plan);
        }
    } else if safest.is_none_or(|b| {
        plan.min_clearance > b.min_clearance
            || (plan.min_clearance == b.min_clearance && plan.cost < b.cost)
    }) {
        *safest = Some(plan);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::follow::Limits;

    fn planner() -> Planner {
        Planner::new(DiffDrive::default(), PlannerConfig::default()).unwrap()
    }

    /// Closed loop: plan, execute the first command, repeat.
    fn drive_to(
        p: &Planner,
        mut s: RobotState,
        humans: impl Fn(usize) -> Vec<Point2<f64>>,
        goal: Point2<f64>,
        theta: f64,
        steps: usize,
    ) -> (RobotState, f64) {
        let mut c = Command::default();
        let mut min_d = f64::INFINITY;
        for t in 0..steps {
            // humans(t) is the human at t+1, t+2, ...: the first entry is where it is after this step.
            let h = humans(t);
            let plan = p.plan(s, c, &h, goal, theta, 1).unwrap();
            let (ns, nc) = p.drive.step(s, c, plan.command);
            s = ns;
            c = nc;
            min_d = min_d.min((s.position - h[0]).norm());
        }
        (s, min_d)
    }

    #[test]
    fn drives_to_a_static_goal() {
        let p = planner();
        let far = vec![Point2::new(50.0, 50.0)];
        for (goal, theta) in [
            (Point2::new(2.0, 1.0), 0.0),
            (Point2::new(-1.0, 1.5), 2.0),
            (Point2::new(3.0, -2.0), -1.0),
        ] {
            let (s, _) = drive_to(
                &p,
                RobotState::new(0.0, 0.0, 0.0),
                |_| far.clone(),
                goal,
                theta,
                150,
            );
            // Held-command rollouts cannot parallel-park: the last decimetres sideways stay.
            assert!(
                (s.position - goal).norm() < 0.3,
                "{goal:?} {:?}",
                s.position
            );
            assert!(
                wrap_angle(s.theta - theta).abs() < 0.5,
                "{theta} {}",
                s.theta
            );
        }
    }

    #[test]
    fn never_violates_clearance_around_a_human_in_the_way() {
        // The human stands on the straight line to the goal and then walks across it.
        let p = planner();
        let human = |t: usize| {
            (1..=20)
                .map(|k| Point2::new(1.5, ((t + k) as f64 * 0.1 - 3.0).clamp(-1.0, 1.0) * 0.5))
                .collect::<Vec<_>>()
        };
        let goal = Point2::new(3.0, 0.0);
        let (s, min_d) = drive_to(&p, RobotState::new(0.0, 0.0, 0.0), human, goal, 0.0, 150);
        assert!(min_d >= p.config.min_clearance - 1e-9, "{min_d}");
        assert!((s.position - goal).norm() < 0.3, "{:?}", s.position);
    }

    #[test]
    fn clearance_grows_with_look_ahead() {
        // A standing human 1.2 m ahead, the goal beyond it: without growth the robot may plan to
        // stop 0.7 m short; with 0.3 m/s growth every rollout step k must keep 0.7 + 0.03 k.
        let human = [Point2::new(1.2, 0.0)];
        let goal = Point2::new(1.2, 0.0);
        let s = RobotState::new(0.0, 0.0, 0.0);
        for growth in [0.0, 0.3] {
            let p = Planner::new(
                DiffDrive::default(),
                PlannerConfig {
                    clearance_growth: growth,
                    ..PlannerConfig::default()
                },
            )
            .unwrap();
            let plan = p.plan(s, Command::default(), &human, goal, 0.0, 1).unwrap();
            assert!(
                plan.feasible && plan.min_clearance >= 0.7 - 1e-12,
                "{plan:?}"
            );
            let rollout = p.rollout(s, Command::default(), plan.target, plan.hold);
            for (k, (state, _)) in rollout.iter().enumerate() {
                let d = (state.position - human[0]).norm();
                assert!(
                    d >= 0.7 + growth * 0.1 * (k + 1) as f64 - 1e-9,
                    "{growth} {k} {d}"
                );
            }
            if growth > 0.0 {
                let last = rollout.last().unwrap().0.position;
                assert!((last - human[0]).norm() >= 1.3 - 1e-9, "{last:?}");
            }
        }
        let bad = PlannerConfig {
            clearance_growth: -0.1,
            ..PlannerConfig::default()
        };
        assert!(Planner::new(DiffDrive::default(), bad).is_err());
    }

    #[test]
    fn infeasible_everywhere_takes_the_safest() {
        let p = planner();
        // The human is on top of the robot: every rollout starts inside the hard limit.
        let s = RobotState::new(0.0, 0.0, 0.0);
        let plan = p
            .plan(
                s,
                Command::default(),
                &[Point2::new(0.1, 0.0)],
                Point2::new(1.0, 0.0),
                0.0,
                1,
            )
            .unwrap();
        assert!(!plan.feasible);
        assert!(plan.command.v <= 0.0, "backs away: {:?}", plan.command);
    }

    #[test]
    fn deterministic_and_reachable() {
        let p = planner();
        let s = RobotState::new(0.2, -0.4, 0.3);
        let prev = Command::new(0.3, -0.2);
        let h: Vec<_> = (0..20)
            .map(|k| Point2::new(1.0 + 0.05 * k as f64, 0.5))
            .collect();
        let a = p.plan(s, prev, &h, Point2::new(3.0, 0.5), 0.0, 20).unwrap();
        let b = p.plan(s, prev, &h, Point2::new(3.0, 0.5), 0.0, 20).unwrap();
        assert_eq!(a, b);
        let l: Limits = p.drive.limits;
        assert!((a.command.v - prev.v).abs() <= l.accel_max * 0.1 + 1e-12);
        assert!((a.command.omega - prev.omega).abs() <= l.alpha_max * 0.1 + 1e-12);
    }

    #[test]
    fn bad_config_is_rejected() {
        let c = PlannerConfig {
            v_samples: 1,
            ..PlannerConfig::default()
        };
        assert!(Planner::new(DiffDrive::default(), c).is_err());
        let c = PlannerConfig {
            safe_clearance: 0.1,
            ..PlannerConfig::default()
        };
        assert!(Planner::new(DiffDrive::default(), c).is_err());
        let p = planner();
        let s = RobotState::new(0.0, 0.0, 0.0);
        assert!(p
            .plan(s, Command::default(), &[], Point2::origin(), 0.0, 1)
            .is_err());
        let bad = RobotState::new(f64::NAN, 0.0, 0.0);
        assert!(p
            .plan(
                bad,
                Command::default(),
                &[Point2::origin()],
                Point2::origin(),
                0.0,
                1
            )
            .is_err());
    }
}
