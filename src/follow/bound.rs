//! The clairvoyant bound: one episode's whole robot trajectory optimised offline, with every
//! person's whole future known, under the drive's limits. It is what a robot could have earned
//! had it known everything in advance; the studies report each method as a fraction of it.
//!
//! The method is the cross-entropy method (Rubinstein, "Optimization of computer simulation
//! models with rare events", EJOR 1997) over sliding windows of the episode's commands, each
//! window's samples scored by the rest of the episode's reward rolled out exactly. It starts
//! from a given trajectory (the studies give the receding-horizon controller's with the true
//! future) and keeps a window's change only when the whole episode scores more, so it never
//! ends below where it started. It is a reachable trajectory, not a proof of optimality.
//!
//! What it maximises is the studies' total with two changes, so that it cannot gain by ending
//! an episode: a collision is forbidden (it costs [`FORBIDDEN`] beside the studies' penalty),
//! and an episode that ends with the robot too far away scores the reward's floor (-1) for
//! every step it did not run.
//!
//! Deterministic: a fixed seed (ChaCha8), sums in step order, strict comparisons.

use nalgebra::Point2;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

use super::diff_drive::{Command, DiffDrive, RobotState};
use super::reward::lbgp_reward;
use super::{count, within, FollowError};

/// What a collision costs the bound's objective, beside the studies' penalty: more than any
/// episode's reward, so no trajectory with a collision beats one without.
pub const FORBIDDEN: f64 = 1e6;

/// The most rollout steps one optimisation may take.
pub const MAX_BOUND_WORK: usize = 2_000_000_000;

/// How an episode is scored, as the studies score it: LBGP's reward each step against the
/// person at that step, the episode ending at a collision (with a penalty) or too far away.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rules {
    /// The wanted bearing around the person, degrees from their heading.
    pub bearing_deg: f64,
    /// Closer than this to anyone (robot centre to hip, m) is a collision.
    pub collision: f64,
    /// Farther than this from the person followed (m) ends the episode.
    pub end: f64,
    /// Added to the total at a collision.
    pub penalty: f64,
}

/// Where everyone is after each control step: the followed person's hip and heading (rad), and
/// every other person's hip, one entry per step.
#[derive(Debug, Clone, Copy)]
pub struct Truth<'a> {
    pub hips: &'a [Point2<f64>],
    pub headings: &'a [f64],
    pub others: &'a [Vec<Point2<f64>>],
}

/// The sliding windows and the cross-entropy method's sampling.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BoundConfig {
    /// Steps per window.
    pub window: usize,
    /// Steps between the starts of consecutive windows.
    pub stride: usize,
    /// Sampled sequences per iteration (the first is the current mean).
    pub samples: usize,
    /// The best samples the next iteration's mean and spread are taken from.
    pub elites: usize,
    /// Iterations per window.
    pub iterations: usize,
    /// Passes over the whole episode.
    pub sweeps: usize,
    /// Steps between the knots the perturbations are drawn at.
    pub knot_every: usize,
    /// The first iteration's spread of the forward speed (m/s) and turn rate (rad/s).
    pub sigma_v: f64,
    pub sigma_omega: f64,
    pub seed: u64,
}

impl BoundConfig {
    pub const DEFAULT: Self = Self {
        window: 20,
        stride: 10,
        samples: 64,
        elites: 8,
        iterations: 4,
        sweeps: 3,
        knot_every: 4,
        sigma_v: 0.4,
        sigma_omega: 0.8,
        seed: 0,
    };

    pub fn check(&self) -> Result<(), FollowError> {
        count("window", self.window, 1, 100_000)?;
        count("stride", self.stride, 1, 100_000)?;
        count("samples", self.samples, 2, 100_000)?;
        count("elites", self.elites, 1, self.samples)?;
        count("iterations", self.iterations, 1, 1_000)?;
        count("sweeps", self.sweeps, 1, 1_000)?;
        count("knot_every", self.knot_every, 1, 100_000)?;
        within("sigma_v", self.sigma_v, 0.0, super::bounds::SPEED)?;
        within("sigma_omega", self.sigma_omega, 0.0, super::bounds::SPEED)?;
        Ok(())
    }
}

default_is_const!(BoundConfig);

/// The state of a rollout before one step: the pose, the last executed command, the reward
/// earned so far and whether the episode has ended.
#[derive(Debug, Clone, Copy)]
struct Before {
    state: RobotState,
    previous: Command,
    earned: f64,
    over: bool,
}

impl Before {
    /// Before the first step: at `start`, at rest, nothing earned.
    fn at_rest(start: RobotState) -> Self {
        Self {
            state: start,
            previous: Command::default(),
            earned: 0.0,
            over: false,
        }
    }
}

/// What an episode is driven and scored on.
struct Course<'a> {
    drive: &'a DiffDrive,
    truth: &'a Truth<'a>,
    rules: &'a Rules,
}

/// Rolls `desired` out from `before` at step `from` to the episode's end, writing the executed
/// commands; the total reward at the end. With `trace`, each step's `Before` is recorded.
fn roll(
    course: &Course,
    from: usize,
    mut at: Before,
    desired: &[Command],
    executed: &mut [Command],
    mut trace: Option<&mut Vec<Before>>,
) -> f64 {
    let Course {
        drive,
        truth,
        rules,
    } = course;
    for n in from..truth.hips.len() {
        if let Some(t) = trace.as_deref_mut() {
            t.push(at);
        }
        if at.over {
            executed[n] = Command::default();
            continue;
        }
        let (s, c) = drive.step(at.state, at.previous, desired[n]);
        executed[n] = c;
        let (dx, dy) = (
            s.position.x - truth.hips[n].x,
            s.position.y - truth.hips[n].y,
        );
        let d = dx.hypot(dy);
        let bearing = wrap_deg((dy.atan2(dx) - truth.headings[n]).to_degrees() - rules.bearing_deg);
        at.earned += lbgp_reward(d, bearing);
        let nearest = truth
            .others
            .iter()
            .map(|o| (s.position - o[n]).norm())
            .fold(f64::INFINITY, f64::min);
        if d < rules.collision || nearest < rules.collision {
            at.earned += rules.penalty - FORBIDDEN;
            at.over = true;
        } else if d > rules.end {
            at.earned -= (truth.hips.len() - n - 1) as f64;
            at.over = true;
        }
        (at.state, at.previous) = (s, c);
    }
    at.earned
}

/// Degrees wrapped to [-180, 180), as the studies wrap them.
fn wrap_deg(a: f64) -> f64 {
    (a + 180.0).rem_euclid(360.0) - 180.0
}

/// The bound's objective (see the module's comment) for `commands` from `start` (the robot at
/// rest before): the studies' total reward when the episode runs to its end without a collision.
pub fn objective(
    drive: &DiffDrive,
    rules: &Rules,
    start: RobotState,
    truth: &Truth,
    commands: &[Command],
) -> Result<f64, FollowError> {
    check_truth(truth, commands.len())?;
    let course = Course {
        drive,
        truth,
        rules,
    };
    let mut out = vec![Command::default(); commands.len()];
    Ok(roll(
        &course,
        0,
        Before::at_rest(start),
        commands,
        &mut out,
        None,
    ))
}

fn check_truth(truth: &Truth, steps: usize) -> Result<(), FollowError> {
    let n = truth.hips.len();
    if n != steps || truth.headings.len() != n || truth.others.iter().any(|o| o.len() != n) {
        return Err(FollowError::Shape(format!(
            "need one hip, heading and bystander position per step ({steps}), got {n} hips, {} \
             headings",
            truth.headings.len()
        )));
    }
    Ok(())
}

/// `init`'s commands improved window by window (see the module's comment); the executed
/// commands and their objective, never below `init`'s.
pub fn optimise(
    drive: &DiffDrive,
    config: &BoundConfig,
    rules: &Rules,
    start: RobotState,
    truth: &Truth,
    init: &[Command],
) -> Result<(Vec<Command>, f64), FollowError> {
    config.check()?;
    start.check()?;
    for c in init {
        c.check()?;
    }
    let n = init.len();
    check_truth(truth, n)?;
    let cfg = config;
    let course = Course {
        drive,
        truth,
        rules,
    };
    let windows = n.div_ceil(cfg.stride);
    let work = cfg.sweeps * windows * cfg.iterations * cfg.samples * n;
    if work > MAX_BOUND_WORK {
        return Err(FollowError::OutOfRange {
            what: "sweeps x windows x iterations x samples x steps".into(),
            rule: format!("at most {MAX_BOUND_WORK}"),
            value: work as f64,
        });
    }
    let mut current = init.to_vec();
    let mut executed = vec![Command::default(); n];
    let mut trace = Vec::with_capacity(n);
    let rest = Before::at_rest(start);
    let mut total = roll(&course, 0, rest, &current, &mut executed, Some(&mut trace));
    // The executed commands are what the drive does with the desired ones: start from them.
    current.copy_from_slice(&executed);
    let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed);
    let mut scratch = vec![Command::default(); n];
    let mut trial = current.clone();
    for _ in 0..cfg.sweeps {
        for s in (0..n).step_by(cfg.stride) {
            if trace[s].over {
                break;
            }
            let w = cfg.window.min(n - s);
            trial.copy_from_slice(&current);
            let knots = (w - 1) / cfg.knot_every + 2;
            let (mut mean, mut sigma) = (
                vec![(0.0, 0.0); knots],
                vec![(cfg.sigma_v, cfg.sigma_omega); knots],
            );
            let mut best: Option<(f64, Vec<Command>)> = None;
            let mut scored: Vec<(f64, Vec<(f64, f64)>)> = Vec::with_capacity(cfg.samples);
            for _ in 0..cfg.iterations {
                scored.clear();
                for i in 0..cfg.samples {
                    let offsets: Vec<(f64, f64)> = (0..knots)
                        .map(|j| {
                            if i == 0 {
                                mean[j]
                            } else {
                                let a: f64 = StandardNormal.sample(&mut rng);
                                let b: f64 = StandardNormal.sample(&mut rng);
                                (mean[j].0 + sigma[j].0 * a, mean[j].1 + sigma[j].1 * b)
                            }
                        })
                        .collect();
                    for k in 0..w {
                        let (j, f) = (k / cfg.knot_every, (k % cfg.knot_every) as f64);
                        let f = f / cfg.knot_every as f64;
                        let (a, b) = (offsets[j], offsets[j + 1]);
                        let base = current[s + k];
                        trial[s + k] = Command::new(
                            base.v + a.0 + f * (b.0 - a.0),
                            base.omega + a.1 + f * (b.1 - a.1),
                        );
                    }
                    let got = roll(&course, s, trace[s], &trial, &mut scratch, None);
                    if best.as_ref().is_none_or(|(b, _)| got > *b) {
                        best = Some((got, scratch[s..].to_vec()));
                    }
                    scored.push((got, offsets));
                }
                // The elites: the best samples, the first of equals first (a stable sort).
                scored.sort_by(|a, b| b.0.total_cmp(&a.0));
                let e = cfg.elites as f64;
                for j in 0..knots {
                    let (mv, mw) = scored[..cfg.elites]
                        .iter()
                        .fold((0.0, 0.0), |(v, w), (_, o)| (v + o[j].0, w + o[j].1));
                    let (mv, mw) = (mv / e, mw / e);
                    let (sv, sw) = scored[..cfg.elites]
                        .iter()
                        .fold((0.0, 0.0), |(v, w), (_, o)| {
                            (v + (o[j].0 - mv).powi(2), w + (o[j].1 - mw).powi(2))
                        });
                    mean[j] = (mv, mw);
                    sigma[j] = ((sv / e).sqrt(), (sw / e).sqrt());
                }
            }
            if let Some((got, commands)) = best {
                if got > total {
                    // Keep the change: the executed commands from here on, and the new trace.
                    current[s..].copy_from_slice(&commands);
                    // The steps before `s` are unchanged, and so is the state there.
                    let at = trace[s];
                    trace.truncate(s);
                    total = roll(&course, s, at, &current, &mut executed, Some(&mut trace));
                    current[s..].copy_from_slice(&executed[s..]);
                }
            }
        }
    }
    Ok((current, total))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::follow::Limits;

    const RULES: Rules = Rules {
        bearing_deg: 0.0,
        collision: 0.3,
        end: 5.0,
        penalty: -0.5,
    };

    /// A person walking along +x at 0.6 m/s for 10 s, then turning left onto +y.
    fn walk(n: usize) -> (Vec<Point2<f64>>, Vec<f64>) {
        (1..=n)
            .map(|k| {
                let t = k as f64 * 0.1;
                if t < 10.0 {
                    (Point2::new(0.6 * t, 0.0), 0.0)
                } else {
                    (
                        Point2::new(6.0, 0.6 * (t - 10.0)),
                        std::f64::consts::FRAC_PI_2,
                    )
                }
            })
            .unzip()
    }

    fn drive() -> DiffDrive {
        DiffDrive::new(Limits::DEFAULT, 0.1).unwrap()
    }

    #[test]
    fn improves_on_its_start_and_never_falls_below_it() {
        let n = 150;
        let (hips, headings) = walk(n);
        let others = Vec::new();
        let truth = Truth {
            hips: &hips,
            headings: &headings,
            others: &others,
        };
        // Beside the person at the start, facing their way, keeping pace beside them (until
        // they turn into the robot at 10 s).
        let start = RobotState::new(0.0, 1.5, 0.0);
        let beside = vec![Command::new(0.6, 0.0); n];
        let before = objective(&drive(), &RULES, start, &truth, &beside).unwrap();
        let (commands, after) = optimise(
            &drive(),
            &BoundConfig::DEFAULT,
            &RULES,
            start,
            &truth,
            &beside,
        )
        .unwrap();
        assert!(after > before + 40.0, "{before} -> {after}");
        // The total it reports is what its commands earn, and they are the drive's own.
        let again = objective(&drive(), &RULES, start, &truth, &commands).unwrap();
        assert_eq!(again, after);
        let mut previous = Command::default();
        for &c in &commands {
            assert_eq!(drive().limit(previous, c), c);
            previous = c;
        }
        // Started from its own answer, it keeps at least that.
        let (_, twice) = optimise(
            &drive(),
            &BoundConfig::DEFAULT,
            &RULES,
            start,
            &truth,
            &commands,
        )
        .unwrap();
        assert!(twice >= after);
    }

    #[test]
    fn same_bits_on_repeat_and_keeps_clear_of_a_bystander() {
        let n = 80;
        let (hips, headings) = walk(n);
        // A bystander standing 0.2 m beside where the robot would be ahead of the person at 4 s.
        let others = vec![vec![Point2::new(3.9, 0.2); n]];
        let truth = Truth {
            hips: &hips,
            headings: &headings,
            others: &others,
        };
        // Keeping pace 1.5 m ahead of the person, the robot runs into the bystander at 4 s.
        let start = RobotState::new(1.5, 0.0, 0.0);
        let init = vec![Command::new(0.6, 0.0); n];
        let cfg = BoundConfig {
            sweeps: 1,
            ..BoundConfig::DEFAULT
        };
        let a = optimise(&drive(), &cfg, &RULES, start, &truth, &init).unwrap();
        let b = optimise(&drive(), &cfg, &RULES, start, &truth, &init).unwrap();
        assert_eq!(a, b);
        let ahead = objective(&drive(), &RULES, start, &truth, &init).unwrap();
        assert!(a.1 > ahead, "{ahead} -> {}", a.1);
        let mut s = start;
        let mut previous = Command::default();
        for (k, &c) in a.0.iter().enumerate() {
            (s, previous) = drive().step(s, previous, c);
            assert!(
                (s.position - others[0][k]).norm() >= RULES.collision,
                "step {k}"
            );
            assert!((s.position - hips[k]).norm() >= RULES.collision, "step {k}");
        }
    }

    #[test]
    fn bad_input_is_an_error() {
        let (hips, headings) = walk(10);
        let others = Vec::new();
        let truth = Truth {
            hips: &hips,
            headings: &headings,
            others: &others,
        };
        let start = RobotState::new(0.0, 0.0, 0.0);
        let short = vec![Command::default(); 9];
        assert!(optimise(
            &drive(),
            &BoundConfig::DEFAULT,
            &RULES,
            start,
            &truth,
            &short
        )
        .is_err());
        let bad = BoundConfig {
            elites: 100,
            ..BoundConfig::DEFAULT
        };
        let init = vec![Command::default(); 10];
        assert!(optimise(&drive(), &bad, &RULES, start, &truth, &init).is_err());
    }
}
