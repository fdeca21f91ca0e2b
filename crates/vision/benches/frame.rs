//! One frame of the vision pipeline on normalized coordinates: estimate +
//! decompose + select + alpha + u*theta, for 4 and 16 points (0.5 px noise),
//! and the split into DLT / refinement / decomposition.
//!
//! Run: `cargo bench -p servo-vision --bench frame`

use criterion::{criterion_group, criterion_main, Criterion};
use nalgebra::{Unit, Vector2};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use servo_geometry::log_rotation;
use servo_vision::synthetic::{add_noise, normalize, random_scene, SceneConfig};
use servo_vision::{
    decompose, estimate_homography, image_plane, refine, select_by_prior, Method, View,
};
use std::hint::black_box;

struct Frame {
    desired: Vec<nalgebra::Vector3<f64>>,
    current: Vec<nalgebra::Vector3<f64>>,
    desired_2d: Vec<Vector2<f64>>,
    current_2d: Vec<Vector2<f64>>,
    prior: Unit<nalgebra::Vector3<f64>>,
}

fn frame(points: usize, seed: u64) -> Frame {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let config = SceneConfig::with_points(points);
    let scene = random_scene(&mut rng, &config);
    let desired = normalize(
        &scene.intrinsics,
        &add_noise(&mut rng, &scene.desired_px, 0.5),
    );
    let current = normalize(
        &scene.intrinsics,
        &add_noise(&mut rng, &scene.current_px, 0.5),
    );
    Frame {
        desired_2d: image_plane(View::Desired, &desired).unwrap(),
        current_2d: image_plane(View::Current, &current).unwrap(),
        desired,
        current,
        prior: scene.normal,
    }
}

fn full_frame(f: &Frame) -> f64 {
    let estimate = estimate_homography(&f.desired_2d, &f.current_2d, Method::Refined).unwrap();
    let decomposition = decompose(&estimate.matrix, &f.desired, &f.current).unwrap();
    let alpha = decomposition.alpha(&f.desired);
    let theta_u = match select_by_prior(&decomposition, &f.prior, 30f64.to_radians()) {
        Ok(selection) => log_rotation(&selection.motion.rotation),
        Err(_) => log_rotation(&decomposition.candidates[0].rotation),
    };
    alpha[0] + theta_u.x
}

fn bench(c: &mut Criterion) {
    for points in [4usize, 16] {
        let f = frame(points, 7);
        c.bench_function(&format!("frame/{points}pts/full"), |b| {
            b.iter(|| full_frame(black_box(&f)))
        });
        c.bench_function(&format!("frame/{points}pts/dlt"), |b| {
            b.iter(|| {
                estimate_homography(black_box(&f.desired_2d), &f.current_2d, Method::Dlt).unwrap()
            })
        });
        let dlt = estimate_homography(&f.desired_2d, &f.current_2d, Method::Dlt).unwrap();
        if points > 4 {
            c.bench_function(&format!("frame/{points}pts/refinement"), |b| {
                b.iter(|| refine(black_box(&dlt.matrix), &f.desired_2d, &f.current_2d))
            });
        }
        let h = estimate_homography(&f.desired_2d, &f.current_2d, Method::Refined).unwrap();
        c.bench_function(
            &format!("frame/{points}pts/decomposition+select+alpha+log"),
            |b| {
                b.iter(|| {
                    let d = decompose(black_box(&h.matrix), &f.desired, &f.current).unwrap();
                    let alpha = d.alpha(&f.desired);
                    let sel = select_by_prior(&d, &f.prior, 30f64.to_radians());
                    (alpha, sel.map(|s| log_rotation(&s.motion.rotation)))
                })
            },
        );
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
