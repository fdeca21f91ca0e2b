//! Speed of the physics step of the shipped arm alone, and of the closed loop
//! of the `default` scenario (physics, servos, camera, vision, control, IK),
//! with the scenario's integration parameters (500 Hz, one solver iteration).
//!
//! `cargo bench -p servo-sim --bench step`
//!
//! The closed-loop bench prints the real-time factor of each run (simulated
//! servo seconds per wall second, from the summary) and the closed loop's cost
//! per physics step, to compare with the arm-alone step.

use criterion::{criterion_group, criterion_main, Criterion};
use servo_sim::bench::arm_at_rest;
use servo_sim::observe::Observer;
use servo_sim::{Simulation, StopFlag};

fn arm_alone(c: &mut Criterion) {
    let simulation = Simulation::load("default", &[]).expect("the default scenario loads");
    // Motors holding the start with the scenario's stiffness and damping.
    let (mut world, _) = arm_at_rest(&simulation).expect("the arm builds");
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
