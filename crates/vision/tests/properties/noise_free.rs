//! Noise-free scenes: R, x_h, alpha within 1e-9, n* within 1e-9 where
//! |x_h| >= 1e-3, and the prior selector never returns a wrong solution.

use nalgebra::Vector2;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use servo_vision::synthetic::{random_scene, SceneConfig};
use servo_vision::{
    decompose, estimate_homography, euclidean_homography, image_plane, select_by_prior, Method,
    View, VisionError,
};

use crate::{closest_candidate, motion_error, perturbed_prior, SCENES};

/// The noise-free accuracy bound. Round-off alone is about 1e-13 here
/// (a few hundred flops on O(1) numbers, condition of the 8x8 system ~1e2-1e3).
const TOLERANCE: f64 = 1e-9;

/// Which input path the homography comes from.
#[derive(Debug, Clone, Copy)]
enum Input {
    /// Normalized image-plane coordinates give H directly.
    Normalized,
    /// Pixels give G, then H = A^-1 G A (eq. 12).
    Pixels,
}

fn check(points: usize, method: Method, input: Input, seed: u64) -> f64 {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let config = SceneConfig::with_points(points);
    let cone = 30f64.to_radians();
    let mut ambiguous = 0;
    let mut worst_rcond = f64::INFINITY;
    for index in 0..SCENES {
        let scene = random_scene(&mut rng, &config);
        let desired = scene.desired_normalized();
        let current = scene.current_normalized();
        let h = match input {
            Input::Normalized => {
                let src = image_plane(View::Desired, &desired).unwrap();
                let dst = image_plane(View::Current, &current).unwrap();
                let estimate = estimate_homography(&src, &dst, method).unwrap();
                worst_rcond = worst_rcond.min(estimate.rcond);
                estimate.matrix
            }
            Input::Pixels => {
                let px = |m: &nalgebra::Vector3<f64>| -> Vector2<f64> {
                    scene.intrinsics.normalized_to_pixel(m)
                };
                let src: Vec<_> = desired.iter().map(px).collect();
                let dst: Vec<_> = current.iter().map(px).collect();
                let estimate = estimate_homography(&src, &dst, method).unwrap();
                worst_rcond = worst_rcond.min(estimate.rcond);
                euclidean_homography(&estimate.matrix, &scene.intrinsics)
            }
        };
        let decomposition = decompose(&h, &desired, &current).unwrap();
        // The truth is among the valid candidates.
        let truth = closest_candidate(&decomposition.candidates, &scene);
        assert!(
            truth.valid,
            "scene {index}: the true solution is marked invalid"
        );
        let error = motion_error(&truth.motion(&scene.normal), &scene);
        assert!(
            error.rotation <= TOLERANCE,
            "scene {index}: R off by {:e} rad",
            error.rotation
        );
        assert!(
            error.x_h <= TOLERANCE,
            "scene {index}: x_h off by {:e}",
            error.x_h
        );
        if scene.x_h().norm() >= 1e-3 {
            assert!(
                error.normal <= TOLERANCE,
                "scene {index}: n* off by {:e} rad",
                error.normal
            );
        }
        for (k, (estimated, exact)) in decomposition
            .alpha(&desired)
            .iter()
            .zip(scene.alpha())
            .enumerate()
        {
            assert!(
                (estimated - exact).abs() <= TOLERANCE * exact,
                "scene {index}: alpha_{k} = {estimated} vs {exact}"
            );
        }
        // The selector with a prior up to 10 deg off and a 30 deg cone: the truth or "ambiguous".
        let prior = perturbed_prior(&mut rng, &scene.normal, 10f64.to_radians());
        match select_by_prior(&decomposition, &prior, cone) {
            Ok(selection) => {
                let error = motion_error(&selection.motion, &scene);
                assert!(
                    error.rotation <= TOLERANCE && error.x_h <= TOLERANCE,
                    "scene {index}: the selector returned a wrong solution ({error:?})"
                );
            }
            Err(VisionError::Ambiguous { .. }) => ambiguous += 1,
            Err(other) => panic!("scene {index}: the selector failed: {other}"),
        }
    }
    let rate = ambiguous as f64 / SCENES as f64;
    println!("{points} points, {method:?}, {input:?}: ambiguous rate {:.1}%, smallest rcond {worst_rcond:.1e}", 100.0 * rate);
    rate
}

#[test]
fn four_points_exact_solve_normalized() {
    check(4, Method::Exact4, Input::Normalized, 11);
}

#[test]
fn four_points_exact_solve_through_pixels() {
    check(4, Method::Exact4, Input::Pixels, 12);
}

#[test]
fn sixteen_points_refined_normalized() {
    check(16, Method::Refined, Input::Normalized, 13);
}

#[test]
fn eight_points_dlt_through_pixels() {
    check(8, Method::Dlt, Input::Pixels, 14);
}
