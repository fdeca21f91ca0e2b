//! Speed of the rendered camera: rendering a full 640x480 frame of the
//! `rendered` scenario at its desired pose (links posed, then plate, 8 markers
//! and links drawn), and the detector on it, with the fixture `servo bench`
//! times; render, read noise of 0-8 DN and detection together; and the real-time factor of the whole `rendered` run (printed once).
//!
//! `cargo bench -p servo-sim --bench render`

use criterion::{criterion_group, criterion_main, Criterion};
use rand::SeedableRng;
use servo_sim::bench::RenderedFrame;
use servo_sim::observe::Observer;
use servo_sim::sensor::image_effects::{ImageEffect, IntensityNoise, NoiseRng};
use servo_sim::{Simulation, StopFlag};

fn frame(c: &mut Criterion) {
    let simulation = Simulation::load("rendered", &[]).expect("the rendered scenario loads");
    let frame = RenderedFrame::at_desired(&simulation).expect("the view builds");
    let image = frame.render();
    c.bench_function("render_640x480", |b| b.iter(|| frame.render()));
    c.bench_function("detect_640x480", |b| b.iter(|| frame.detect(&image)));
    c.bench_function("render_and_detect_640x480", |b| {
        b.iter(|| frame.detect(&frame.render()))
    });
    // Issue 23's budget: render plus detect at 8 DN of read noise at most 1.2x
    // its cost at 0 DN (the noise drawn as a run draws it).
    let mut group = c.benchmark_group("render_noise_detect_640x480");
    for sigma in [0.0, 2.0, 5.0, 8.0] {
        let mut noise = IntensityNoise::new(sigma, NoiseRng::seed_from_u64(1));
        group.bench_function(format!("{sigma}DN"), |b| {
            b.iter(|| {
                let mut image = frame.render();
                if sigma > 0.0 {
                    noise.apply(&mut image);
                }
                frame.detect(&image)
            })
        });
    }
    group.finish();
}

struct Nothing;
impl Observer for Nothing {
    fn name(&self) -> &str {
        "nothing"
    }
}

fn real_time_factor(_: &mut Criterion) {
    let simulation = Simulation::load("rendered", &[]).expect("the rendered scenario loads");
    let summary = simulation
        .run_default(&mut [&mut Nothing], &StopFlag::new())
        .expect("the run starts");
    println!(
        "rendered: {:?} at {:.2} s sim in {:.2} s wall: real-time factor {:.2}",
        summary.stop_reason, summary.sim_time_s, summary.wall_time_s, summary.real_time_factor
    );
}

criterion_group!(benches, frame, real_time_factor);
criterion_main!(benches);
