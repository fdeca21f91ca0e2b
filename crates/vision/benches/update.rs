//! The tracker's per-frame update after the first frame (the fixed-normal fit,
//! confirmed state, one hypothesis), at 4, 8 and 16 points, 0.3 px noise, the
//! camera one servo step (1.2% of the way) away from the previous frame; and the
//! first frame (16 points).
//!
//! Run: `cargo bench -p servo-vision --bench update`

use criterion::{criterion_group, criterion_main, BatchSize, Criterion};
use nalgebra::{Rotation3, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use servo_geometry::log_rotation;
use servo_vision::synthetic::{add_noise, normalize, random_scene, Scene, SceneConfig};
use servo_vision::{HomographyTracker, NormalStatus, TrackerConfig};
use std::hint::black_box;

const SIGMA_PX: f64 = 0.3;

/// The scene's current camera moved a fraction `s` of the way from the goal.
fn at(scene: &Scene, s: f64) -> Scene {
    let rotation = Rotation3::new(log_rotation(&scene.rotation) * s);
    scene.moved_to(rotation, -(rotation * (scene.current_centre() * s)))
}

fn observed(rng: &mut ChaCha8Rng, scene: &Scene) -> Vec<Vector3<f64>> {
    normalize(
        &scene.intrinsics,
        &add_noise(rng, &scene.current_px, SIGMA_PX),
    )
}

fn bench(c: &mut Criterion) {
    for points in [4usize, 8, 16] {
        let mut rng = ChaCha8Rng::seed_from_u64(12);
        let scene = random_scene(&mut rng, &SceneConfig::with_points(points));
        let desired = scene.desired_normalized();
        let first = observed(&mut rng, &at(&scene, 0.5));
        let previous = observed(&mut rng, &at(&scene, 0.45));
        let next = observed(&mut rng, &at(&scene, 0.445));
        // The true normal as the prior with a narrow cone: one hypothesis, confirmed.
        let config = TrackerConfig {
            normal_cone: 0.6,
            noise_px: SIGMA_PX,
            ..TrackerConfig::new(scene.normal, scene.intrinsics)
        };
        let mut tracker = HomographyTracker::from_config(config.clone()).unwrap();
        tracker.update(&desired, &first).unwrap();
        let status = tracker.update(&desired, &previous).unwrap().normal_status;
        assert_eq!(status, NormalStatus::Confirmed);
        c.bench_function(&format!("tracker/{points}pts/update"), |b| {
            b.iter_batched_ref(
                || tracker.clone(),
                |t| t.update(black_box(&desired), black_box(&next)).unwrap(),
                BatchSize::SmallInput,
            )
        });
        if points == 16 {
            let fresh = HomographyTracker::from_config(config).unwrap();
            c.bench_function(&format!("tracker/{points}pts/first_frame"), |b| {
                b.iter_batched_ref(
                    || fresh.clone(),
                    |t| t.update(black_box(&desired), black_box(&first)).unwrap(),
                    BatchSize::SmallInput,
                )
            });
        }
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
