//! A/B of the physics options on the shipped arm of `default`, in one process,
//! interleaved (every round steps every variant once, in turn): the physics
//! rate (1 kHz, 500 Hz) and Rapier's `IntegrationParameters` that matter for a
//! contact-free multibody arm (solver iterations, internal stabilization
//! iterations, CCD substeps, joint warm-starting). For each variant: the
//! median step time over the rounds (wall clock, noisy on a shared VM), the
//! hold error at rest (max |q_ref - q| after one second holding the desired
//! configuration under gravity) and the following error of a standard move
//! (every joint ramped at its acceleration limit to 0.3 rad/s for 0.5 s and
//! back to rest: max |q_ref - q| on the way).
//!
//! `cargo bench -p servo-sim --bench physics_options`

use std::time::Instant;

use servo_sim::bench::arm_at_rest;
use servo_sim::plant::servo::JointServos;
use servo_sim::plant::world::ArmWorld;
use servo_sim::Simulation;

struct Variant {
    name: &'static str,
    rate_hz: f64,
    iterations: usize,
    stabilization: usize,
    ccd_substeps: usize,
    warmstart_joints: bool,
}

const BASE: Variant = Variant {
    name: "1 kHz, as shipped before (1 iteration, 1 stabilization, CCD 1)",
    rate_hz: 1000.0,
    iterations: 1,
    stabilization: 1,
    ccd_substeps: 1,
    warmstart_joints: false,
};

fn variants() -> Vec<Variant> {
    vec![
        BASE,
        Variant {
            name: "500 Hz",
            rate_hz: 500.0,
            ..BASE
        },
        Variant {
            name: "500 Hz, 2 iterations",
            rate_hz: 500.0,
            iterations: 2,
            ..BASE
        },
        Variant {
            name: "500 Hz, 0 stabilization iterations",
            rate_hz: 500.0,
            stabilization: 0,
            ..BASE
        },
        Variant {
            name: "500 Hz, CCD off",
            rate_hz: 500.0,
            ccd_substeps: 0,
            ..BASE
        },
        Variant {
            name: "500 Hz, joints warm-started",
            rate_hz: 500.0,
            warmstart_joints: true,
            ..BASE
        },
    ]
}

fn build(variant: &Variant) -> (ArmWorld, JointServos, f64) {
    let rate = format!("physics.rate_hz={}", variant.rate_hz);
    let simulation = Simulation::load("default", &[rate]).expect("default loads");
    let (mut world, mut servos) = arm_at_rest(&simulation).expect("the arm builds");
    let p = &mut world.physics.integration_parameters;
    p.num_solver_iterations = variant.iterations;
    p.num_internal_stabilization_iterations = variant.stabilization;
    p.max_ccd_substeps = variant.ccd_substeps;
    p.warmstart_joints = variant.warmstart_joints;
    let dt = 1.0 / variant.rate_hz;
    servos.hold(&world.positions());
    (world, servos, dt)
}

/// Steps `seconds` under the servos following `qdot(t)`; the largest |q_ref - q|.
fn drive(
    world: &mut ArmWorld,
    servos: &mut JointServos,
    dt: f64,
    seconds: f64,
    qdot: impl Fn(f64) -> Vec<f64>,
) -> f64 {
    let mut commands = Vec::new();
    let mut worst = 0.0_f64;
    let steps = (seconds / dt).round() as usize;
    for k in 0..steps {
        let q = world.positions();
        let _ = servos.step(&qdot(k as f64 * dt), &q, dt, &mut commands);
        world.set_motors(&commands);
        world.step();
        let q = world.positions();
        for (r, m) in servos.reference().iter().zip(&q) {
            worst = worst.max((r - m).abs());
        }
    }
    worst
}

fn outcomes(variant: &Variant) -> (f64, f64) {
    let (mut world, mut servos, dt) = build(variant);
    let n = world.dof();
    drive(&mut world, &mut servos, dt, 1.0, |_| vec![0.0; n]);
    // The hold error at rest: the last step's |q_ref - q| after the settle.
    let hold = drive(&mut world, &mut servos, dt, dt, |_| vec![0.0; n]);
    servos.release(&world.positions());
    let following = drive(&mut world, &mut servos, dt, 1.5, |t| {
        vec![if t < 0.5 { 0.3 } else { 0.0 }; n]
    });
    (hold, following)
}

fn main() {
    let variants = variants();
    let rounds = 9;
    let steps = 2000;
    let mut worlds: Vec<_> = variants.iter().map(build).collect();
    let mut times: Vec<Vec<f64>> = vec![Vec::new(); variants.len()];
    for _ in 0..rounds {
        for (i, (world, servos, dt)) in worlds.iter_mut().enumerate() {
            let mut commands = Vec::new();
            let zero = vec![0.0; world.dof()];
            let start = Instant::now();
            for _ in 0..steps {
                let q = world.positions();
                let _ = servos.step(&zero, &q, *dt, &mut commands);
                world.set_motors(&commands);
                world.step();
            }
            times[i].push(start.elapsed().as_secs_f64() / steps as f64 * 1e6);
        }
    }
    println!("| variant | step, us (median of {rounds} interleaved rounds, min-max) | per simulated second, ms | hold error at rest, rad | following error of the move, rad |");
    println!("| --- | --- | --- | --- | --- |");
    for (variant, t) in variants.iter().zip(&mut times) {
        t.sort_by(f64::total_cmp);
        let median = t[t.len() / 2];
        let (hold, following) = outcomes(variant);
        println!(
            "| {} | {:.2} ({:.2}-{:.2}) | {:.2} | {:.2e} | {:.2e} |",
            variant.name,
            median,
            t[0],
            t[t.len() - 1],
            median * variant.rate_hz / 1e3,
            hold,
            following
        );
    }
}
