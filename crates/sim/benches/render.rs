//! Speed of the rendered camera: rendering a full 640x480 frame of the
//! `rendered` scenario at its desired pose (plate, 8 markers, links), the
//! intensity noise, and the detector on it; and the real-time factor of the
//! whole `rendered` run (printed once).
//!
//! `cargo bench -p servo-sim --bench render`

use criterion::{criterion_group, criterion_main, Criterion};
use servo_sim::observe::Observer;
use servo_sim::{Simulation, StopFlag};
use servo_vision::detect::{Detector, DetectorConfig, ExpectedMarker};

fn frame(c: &mut Criterion) {
    let simulation = Simulation::load("rendered", &[]).expect("the rendered scenario loads");
    let view = simulation.camera_view().expect("the view builds");
    let (desired, _) = simulation.configurations();
    let (camera, links) = simulation.poses_at(desired);
    let image = view.render(&camera, &links);
    let detector = Detector::new(DetectorConfig::default()).unwrap();
    // Expected areas: what the detector measures, so that every marker is detected.
    let wide: Vec<ExpectedMarker> = (0..8)
        .map(|id| ExpectedMarker { id, area_px: 1e9 })
        .collect();
    let expected: Vec<ExpectedMarker> = detector
        .detect(&image.view(), &wide)
        .unwrap()
        .iter()
        .map(|r| match r.status {
            servo_vision::MarkerStatus::PartlyHidden { visible_fraction } => ExpectedMarker {
                id: r.id,
                area_px: visible_fraction * 1e9,
            },
            ref other => panic!("marker {} at the desired pose: {other:?}", r.id),
        })
        .collect();
    let posed = view.links().at(&links);
    c.bench_function("render_640x480", |b| {
        b.iter(|| view.renderer().render(&camera, &posed))
    });
    c.bench_function("detect_640x480", |b| {
        b.iter(|| detector.detect(&image.view(), &expected).unwrap())
    });
    c.bench_function("render_and_detect_640x480", |b| {
        b.iter(|| {
            let image = view.renderer().render(&camera, &posed);
            detector.detect(&image.view(), &expected).unwrap()
        })
    });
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
