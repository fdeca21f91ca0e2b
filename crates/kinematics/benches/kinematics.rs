//! One control tick's kinematics on the UR5-class arm: FK, Jacobian, the
//! resolved-rate solve, and a pose IK solve from a nearby seed.
//!
//! `cargo bench -p servo-kinematics --bench kinematics`

#[path = "../tests/common/mod.rs"]
mod common;

use criterion::{criterion_group, criterion_main, Criterion};
use nalgebra::{Matrix6xX, Vector3, Vector6};
use servo_kinematics::{
    damped_least_squares, singularity_measures, Damping, PoseIk, PoseIkConfig, ResolvedRate,
};
use std::hint::black_box;

fn ticks(c: &mut Criterion) {
    let chain = common::ur5();
    let q = [0.3, -1.2, 1.4, -1.6, -1.2, 0.5];
    let twist = Vector6::new(0.05, -0.02, 0.03, 0.1, 0.0, -0.2);
    let mut frames = Vec::with_capacity(7);
    let mut jacobian = Matrix6xX::zeros(6);
    let mut rate = ResolvedRate::new(chain.clone(), Damping::default(), 0.01).unwrap();

    c.bench_function("tip_pose", |b| {
        b.iter(|| chain.tip_pose(black_box(&q)).unwrap())
    });
    c.bench_function("link_frames", |b| {
        b.iter(|| chain.link_frames(black_box(&q), &mut frames).unwrap())
    });
    c.bench_function("jacobian", |b| {
        b.iter(|| {
            chain
                .jacobian(black_box(&q), &Vector3::zeros(), &mut jacobian)
                .unwrap()
        })
    });
    // The pieces of the solve: the 6 x 6 symmetric eigenvalues dominate.
    chain
        .jacobian(&q, &Vector3::zeros(), &mut jacobian)
        .unwrap();
    c.bench_function("singularity_measures", |b| {
        b.iter(|| singularity_measures(black_box(&jacobian)).unwrap())
    });
    let mut qdot = [0.0; 6];
    let damping = Damping::default();
    c.bench_function("damped_least_squares", |b| {
        b.iter(|| damped_least_squares(black_box(&jacobian), &twist, &damping, &mut qdot).unwrap())
    });
    // What the control tick runs: the solve computes FK and the Jacobian itself.
    c.bench_function("resolved_rate_tick (FK + Jacobian + DLS + limits)", |b| {
        b.iter(|| rate.solve(black_box(&q), black_box(&twist)).unwrap().scale)
    });

    let mut pose_ik = PoseIk::new(chain.clone(), PoseIkConfig::default()).unwrap();
    let target = chain.tip_pose(&q).unwrap();
    let seed: Vec<f64> = q.iter().map(|v| v + 0.1).collect();
    c.bench_function("pose_ik (seed 0.1 rad off per joint, to 1e-9)", |b| {
        b.iter(|| pose_ik.solve(black_box(&target), black_box(&seed)).unwrap())
    });
}

criterion_group!(benches, ticks);
criterion_main!(benches);
