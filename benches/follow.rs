//! criterion benches of the follow-ahead side of a control step, on the `small` model's
//! prediction for a bench history: the goal computation (`goal_pose`, ahead) and one planner
//! step (`Planner::plan` with the default sampling, against the predicted hip path).
//!
//!     cargo bench --bench follow
//!
//! Weights: see `benches/common.rs` ($STPOTR_BENCH_DIR, default /tmp/stpotr-paper).

mod common;

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion};
use nalgebra::{Point2, Point3};
use stpotr::follow::{
    goal::goal_pose, Command, DiffDrive, GoalConfig, Joints, Planner, PlannerConfig, RobotState,
    HIP, N_JOINTS,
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
    let planner = Planner::new(DiffDrive::default(), PlannerConfig::default()).unwrap();
    // The robot 1 m behind the human's first predicted position, facing the same way.
    let start = RobotState::new(humans[0].x - 1.0, humans[0].y, goal.theta);
    c.bench_function("follow/plan", |b| {
        b.iter(|| {
            planner
                .plan(
                    black_box(start),
                    Command::new(0.3, 0.0),
                    &humans,
                    goal.position,
                    goal.theta,
                    humans.len() - 1,
                )
                .unwrap()
        })
    });
}

criterion_group!(benches, follow);
criterion_main!(benches);
