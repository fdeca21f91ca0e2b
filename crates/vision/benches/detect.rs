//! Render and detect one 640 x 480 frame of the 8-marker plate (mixed lens), one core.
//!
//! `cargo bench -p servo-vision --bench detect`

#[path = "../examples/common/mod.rs"]
#[allow(dead_code)]
mod common;

use criterion::{criterion_group, criterion_main, Criterion};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use servo_vision::detect::{Detector, DetectorConfig, ExpectedMarker};

fn frame(c: &mut Criterion) {
    let renderers = common::renderers();
    let renderer = &renderers[3];
    let detector = Detector::new(DetectorConfig::default()).expect("defaults");
    let case = common::random_case(&mut ChaCha8Rng::seed_from_u64(7), 3);
    let expected: Vec<ExpectedMarker> = (0..8)
        .map(|id| ExpectedMarker { id, area_px: 1.0 })
        .collect();
    let image = renderer
        .scene(&case.plate, &case.pose)
        .expect("valid")
        .render();
    c.bench_function("render 640x480", |b| {
        b.iter(|| {
            renderer
                .scene(&case.plate, &case.pose)
                .expect("valid")
                .render()
        })
    });
    c.bench_function("detect 640x480", |b| {
        b.iter(|| detector.detect(&image.view(), &expected).expect("valid"))
    });
    c.bench_function("render + detect 640x480", |b| {
        b.iter(|| {
            let image = renderer
                .scene(&case.plate, &case.pose)
                .expect("valid")
                .render();
            detector.detect(&image.view(), &expected).expect("valid")
        })
    });
}

criterion_group!(benches, frame);
criterion_main!(benches);
