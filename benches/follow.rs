//! criterion benches of the follow-ahead side of a control step, on the `small` model's
//! prediction for a bench history: the goal computation (`goal_pose`, ahead) and one step of
//! the receding-horizon controller (`Controller::control` with the default config, warm-started
//! from its own previous solution, alone and with two bystanders).
//!
//!     cargo bench --bench follow
//!
//! Weights: see `benches/common.rs` ($STPOTR_BENCH_DIR, default /tmp/stpotr-paper).

mod common;

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion};
use nalgebra::{Point2, Point3};
use stpotr::follow::{
    goal::goal_pose, Command, Controller, ControllerConfig, DiffDrive, GoalConfig, HeadingConfig,
    Joints, Person, RobotState, HIP, N_JOINTS,
};

fn follow(c: &mut Criterion) {
    let (model, pool) = common::model("small", 1);
    let predicted = model.predict(&pool, 1, 1).expect("predict");
    let frames: Vec<Joints> = predicted
        .chunks_exact(N_JOINTS * 3)
        .map(|f| std::array::from_fn(|j| Point3::new(f[3 * j], f[3 * j + 1], f[3 * j + 2])))
        .collect();
    let cfg = GoalConfig::default();
    c.bench_function("follow/goal_pose", |b| {
        b.iter(|| goal_pose(black_box(&frames), &cfg, Some(0.1)).unwrap())
    });

    let goal = goal_pose(&frames, &cfg, None).unwrap();
    let humans: Vec<Point2<f64>> = frames
        .iter()
        .map(|f| Point2::new(f[HIP].x, f[HIP].y))
        .collect();
    // The robot 1 m behind the human's first predicted position, facing the same way.
    let start = RobotState::new(humans[0].x - 1.0, humans[0].y, goal.theta);
    let controller = Controller::new(DiffDrive::default(), ControllerConfig::default()).unwrap();
    let person = Person::followed(&frames, humans[0], None, &HeadingConfig::default());
    let warm = controller
        .control(
            start,
            Command::new(0.3, 0.0),
            std::slice::from_ref(&person),
            None,
        )
        .unwrap()
        .commands;
    c.bench_function("follow/control", |b| {
        b.iter(|| {
            controller
                .control(
                    black_box(start),
                    Command::new(0.3, 0.0),
                    std::slice::from_ref(&person),
                    Some(&warm),
                )
                .unwrap()
        })
    });
    // Two bystanders standing 3 m to either side.
    let bystander = |dy: f64| Person {
        positions: humans.iter().map(|h| Point2::new(h.x, h.y + dy)).collect(),
        headings: Vec::new(),
        now: Point2::new(humans[0].x, humans[0].y + dy),
        velocity: nalgebra::Vector2::zeros(),
        margins: Vec::new(),
    };
    let crowd = [person.clone(), bystander(3.0), bystander(-3.0)];
    c.bench_function("follow/control_two_bystanders", |b| {
        b.iter(|| {
            controller
                .control(
                    black_box(start),
                    Command::new(0.3, 0.0),
                    &crowd,
                    Some(&warm),
                )
                .unwrap()
        })
    });
}

criterion_group!(benches, follow);
criterion_main!(benches);
