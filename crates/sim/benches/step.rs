//! Speed of the physics step of the shipped arm alone, and of the closed loop
//! of the `default` scenario (physics, servos, camera, vision, control, IK),
//! with the same integration parameters (1 kHz, one solver iteration).
//!
//! `cargo bench -p servo-sim --bench step`
//!
//! The closed-loop bench prints the real-time factor of each run (simulated
//! servo seconds per wall second, from the summary) and the closed loop's cost
//! per physics step, to compare with the arm-alone step.

use criterion::{criterion_group, criterion_main, Criterion};
use servo_sim::observe::Observer;
use servo_sim::world::{ArmWorld, PhysicsSettings, PlateGeometry};
use servo_sim::{Simulation, StopFlag};

fn arm_alone(c: &mut Criterion) {
    let simulation = Simulation::load("default", &[]).expect("the default scenario loads");
    let config = simulation.config();
    let robot = simulation.robot();
    let chain = simulation.chain();
    let (desired, _) = simulation.configurations();
    let base = robot.link_index(&chain.base).unwrap();
    let tip = robot.link_index(&chain.tip).unwrap();
    let plate = PlateGeometry {
        pose: config.target.pose,
        size_m: config.target.size_m,
        thickness_m: config.target.thickness_m,
    };
    let settings = PhysicsSettings {
        dt_s: config.physics.dt_s,
        solver_iterations: config.physics.solver_iterations,
        gravity_m_s2: config.physics.gravity_m_s2,
    };
    let mut world =
        ArmWorld::build(robot, base, tip, &chain.joints, desired, &plate, settings).unwrap();
    // Motors holding the start, as the servos set them (stiffness, damping of the scenario).
    let targets: Vec<_> = desired
        .iter()
        .zip(&config.servo.stiffness_nm_per_rad)
        .zip(&config.servo.damping_nms_per_rad)
        .map(|((&q, &k), &d)| (q, 0.0, k, d))
        .collect();
    world.set_motors(&targets);
    c.bench_function("arm_alone_physics_step", |b| b.iter(|| world.step()));
}

/// Counts the servo ticks (camera frames) of a run.
struct Ticks(u64);
impl Observer for Ticks {
    fn name(&self) -> &str {
        "ticks"
    }
    fn on_tick(
        &mut self,
        _: &servo_sim::observe::Snapshot,
    ) -> Result<(), servo_sim::observe::ObserverError> {
        self.0 += 1;
        Ok(())
    }
}

fn closed_loop(c: &mut Criterion) {
    let simulation = Simulation::load("default", &[]).expect("the default scenario loads");
    let steps_per_frame = simulation.config().steps_per_frame() as f64;
    let mut group = c.benchmark_group("default_closed_loop");
    group.sample_size(10);
    group.bench_function("run", |b| {
        b.iter(|| {
            let mut ticks = Ticks(0);
            let summary = simulation.run_default(&mut [&mut ticks], &StopFlag::new()).unwrap();
            let steps = ticks.0 as f64 * steps_per_frame;
            eprintln!(
                "  real-time factor {:.1}, closed loop {:.2} us per physics step ({} s simulated, {:.3} s wall)",
                summary.real_time_factor,
                summary.wall_time_s / steps * 1e6,
                summary.sim_time_s,
                summary.wall_time_s
            );
            summary
        })
    });
    group.finish();
}

criterion_group!(benches, arm_alone, closed_loop);
criterion_main!(benches);
