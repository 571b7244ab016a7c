//! Property-based fuzzing (proptest; `cargo fuzz` needs a nightly toolchain this project does not
//! use) of the weights parser and the predict / goal / control entry points: whatever the bytes or
//! numbers, the result is an `Err` or finite, never a panic, a hang or a NaN.

use nalgebra::{Point2, Point3};
use proptest::prelude::*;
use stpotr::follow::{
    goal::goal_pose, Command, Controller, ControllerConfig, DiffDrive, GoalConfig, GoalMode,
    HeadingConfig, Joints, Limits, Person, RobotState,
};
use stpotr::tracker::{Tracker, TrackerConfig};
use stpotr::Model;

const FIXTURE: &[u8] = include_bytes!("fixtures/frame_priors.safetensors");

fn model() -> &'static Model {
    static MODEL: std::sync::OnceLock<Model> = std::sync::OnceLock::new();
    MODEL.get_or_init(|| Model::from_bytes(FIXTURE).expect("the fixture loads"))
}

/// Any f64, weighted towards the awkward ones.
fn number() -> impl Strategy<Value = f64> {
    prop_oneof![
        4 => -3.0..3.0f64,
        1 => -1e12..1e12f64,
        1 => any::<f64>(),
        1 => Just(f64::NAN),
        1 => Just(f64::INFINITY),
        1 => Just(1e308),
        1 => Just(-1e-320),
        1 => Just(0.0),
    ]
}

proptest! {
    // A fixed seed: CI sees the same cases every run (a failure is reproducible).
    #![proptest_config(ProptestConfig {
        cases: 2000,
        rng_seed: proptest::test_runner::RngSeed::Fixed(0x5707),
        failure_persistence: None,
        ..ProptestConfig::default()
    })]

    /// Bytes flipped anywhere, most of them in the header (length, JSON, metadata), or cut short.
    #[test]
    fn weights_parser_never_panics(
        flips in prop::collection::vec((0usize..4096, any::<u8>()), 1..12),
        far in prop::collection::vec((any::<usize>(), any::<u8>()), 0..4),
        cut in prop::option::of(any::<usize>()),
    ) {
        let mut bytes = FIXTURE.to_vec();
        let n = bytes.len();
        for (i, b) in flips.into_iter().chain(far) {
            bytes[i % n] ^= b.max(1);
        }
        if let Some(c) = cut {
            bytes.truncate(c % n);
        }
        // Sealed again too: most flips break the digest, and the checks behind it must hold
        // without it.
        let resealed = stpotr::weights::seal(&bytes).ok();
        for bytes in std::iter::once(bytes).chain(resealed) {
            if let Ok(m) = Model::from_bytes(&bytes) {
                // A file that still parses must predict finite numbers or refuse.
                let h = vec![0.1; m.history_frames() * 17 * 3];
                if let Ok(out) = m.predict(&h, 1, 1) {
                    prop_assert!(out.iter().all(|v| v.is_finite()));
                }
            }
        }
    }

    #[test]
    fn predict_is_finite_or_an_error(
        values in prop::collection::vec(number(), 5 * 17 * 3..=5 * 17 * 3),
        scale in prop_oneof![Just(1.0), Just(1e6), Just(1e9), Just(1e20)],
        threads in 1usize..4,
    ) {
        let h: Vec<f64> = values.iter().map(|v| v * scale).collect();
        match model().predict(&h, 1, threads) {
            Ok(out) => prop_assert!(out.iter().all(|v| v.is_finite())),
            Err(e) => prop_assert!(!e.to_string().is_empty()),
        }
    }

    #[test]
    fn goal_is_finite_or_an_error(
        coords in prop::collection::vec(number(), 2 * 17 * 3..=2 * 17 * 3),
        distance in number(), speed_gain in number(), dt in number(), angle in number(),
    ) {
        let frames: Vec<Joints> = coords
            .chunks_exact(17 * 3)
            .map(|f| std::array::from_fn(|j| Point3::new(f[3 * j], f[3 * j + 1], f[3 * j + 2])))
            .collect();
        let cfg = GoalConfig {
            distance,
            speed_gain,
            mode: GoalMode::Angle(angle),
            heading: HeadingConfig { dt, ..HeadingConfig::default() },
            ..GoalConfig::default()
        };
        if let Ok(g) = goal_pose(&frames, &cfg, None) {
            prop_assert!([g.position.x, g.position.y, g.theta, g.speed, g.distance].iter().all(|v| v.is_finite()));
        }
    }

    #[test]
    fn control_is_finite_or_an_error(
        limits in prop::collection::vec(number(), 6..=6),
        state in prop::collection::vec(number(), 3..=3),
        previous in prop::collection::vec(number(), 2..=2),
        person in prop::collection::vec(number(), 3..12),
        bystander in prop::collection::vec(number(), 2..6),
        knobs in prop::collection::vec(number(), 4..=4),
        sizes in (2usize..12, 1usize..25, 1usize..3, 1usize..6),
    ) {
        let limits = Limits {
            v_max: limits[0], v_min: limits[1], omega_max: limits[2],
            accel_max: limits[3], alpha_max: limits[4], radius: limits[5],
        };
        let config = ControllerConfig {
            samples: sizes.0, horizon: sizes.1, iterations: sizes.2, knot_every: sizes.3,
            sigma_v: knobs[0], temperature: knobs[1], distance: knobs[2], bearing: knobs[3],
            ..ControllerConfig::default()
        };
        let Ok(drive) = DiffDrive::new(limits, 0.1) else { return Ok(()) };
        let Ok(controller) = Controller::new(drive, config) else { return Ok(()) };
        let rows: Vec<&[f64]> = person.chunks_exact(3).collect();
        let followed = Person {
            positions: rows.iter().map(|p| Point2::new(p[0], p[1])).collect(),
            headings: rows.iter().map(|p| p[2]).collect(),
            now: Point2::new(person[0], person[1]),
            velocity: nalgebra::Vector2::new(knobs[0], knobs[1]),
            margins: vec![knobs[0].abs()],
        };
        let other = Person {
            positions: bystander.chunks_exact(2).map(|p| Point2::new(p[0], p[1])).collect(),
            headings: Vec::new(),
            now: Point2::new(bystander[0], bystander[1]),
            velocity: nalgebra::Vector2::zeros(),
            margins: Vec::new(),
        };
        let result = controller.control(
            RobotState::new(state[0], state[1], state[2]),
            Command::new(previous[0], previous[1]),
            &[followed, other],
            None,
        );
        if let Ok(s) = result {
            prop_assert!([s.command.v, s.command.omega, s.cost, s.min_clearance].iter().all(|v| v.is_finite()));
            prop_assert!(s.path.iter().all(|p| p.position.x.is_finite() && p.theta.is_finite()));
        }
    }

    #[test]
    fn tracker_is_finite_or_an_error(
        steps in prop::collection::vec((number(), 0.0..1.0f64, prop::collection::vec(number(), 51..=51)), 1..40),
        dt in prop_oneof![Just(0.1), number()],
        gap in prop_oneof![Just(0.3), number()],
        hold in prop_oneof![Just(1.0), number()],
    ) {
        let config = TrackerConfig { max_gap: gap, hold, ..TrackerConfig::DEFAULT };
        let Ok(mut tracker) = Tracker::new(5, dt, config) else { return Ok(()) };
        let mut t = 0.0;
        let mut out = vec![0.0; 5 * 51];
        for (step, conf, values) in &steps {
            // Mostly increasing times, sometimes anything.
            t = if step.abs() < 1.0 { t + step.abs() * 0.2 } else { *step };
            let frame: [f64; 51] = values.as_slice().try_into().unwrap();
            let confidence = [*conf; 17];
            let _ = tracker.push(t, &frame, Some(&confidence));
            if tracker.history_into(&mut out).is_ok() {
                prop_assert!(out.iter().all(|v| v.is_finite()), "{out:?}");
                prop_assert!(tracker.len() <= stpotr::tracker::CAPACITY);
            }
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig {
        cases: 200,
        rng_seed: proptest::test_runner::RngSeed::Fixed(0x5708),
        failure_persistence: None,
        ..ProptestConfig::default()
    })]

    /// Rates from 1 Hz to 10 kHz, jitter up to 45 % of the period, stamps sent twice: once the
    /// stream spans the history the tracker is ready, and stays so; a repeated stamp is refused
    /// and changes nothing.
    #[test]
    fn tracker_is_ready_at_any_rate(
        log_rate in 0.0..4.0f64,
        jitter in 0.0..0.45f64,
        repeat in 0.0..0.5f64,
        n_in in prop_oneof![Just(5usize), Just(10usize)],
        seed in any::<u64>(),
    ) {
        let rate = 10f64.powf(log_rate);
        let period = 1.0 / rate;
        // The longest pause between two frames is 1.9 periods: no gap restarts the buffer.
        let config = TrackerConfig { max_gap: (2.0 * period).max(0.3), ..TrackerConfig::DEFAULT };
        let mut tracker = Tracker::new(n_in, 0.1, config).unwrap();
        let span = tracker.span();
        let mut rng = seed;
        let mut uniform = || {
            // SplitMix64: enough randomness for jitter, no dependency.
            rng = rng.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = rng;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
        };
        let frame = [0.5; 51];
        let mut first = None;
        let mut out = vec![0.0; n_in * 51];
        let frames = ((span + 3.0 * period) * rate).ceil() as u64;
        for k in 0..frames {
            let t = 1000.0 + (k as f64 + jitter * (2.0 * uniform() - 1.0)) * period;
            tracker.push(t, &frame, None).unwrap();
            let t0 = *first.get_or_insert(t);
            if uniform() < repeat {
                let len = tracker.len();
                prop_assert!(tracker.push(t, &frame, None).is_err());
                prop_assert_eq!(tracker.len(), len);
            }
            if t - t0 >= span + 1e-9 {
                prop_assert!(tracker.ready(), "{rate} Hz: not ready {} s in", t - t0);
                prop_assert!(tracker.history_into(&mut out).is_ok());
            }
        }
        prop_assert!(tracker.ready() && tracker.restarts() == 0);
    }
}
