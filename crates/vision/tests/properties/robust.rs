//! Robust mode: 16 points, 20% gross outliers (> 30 px), inliers with 0.5 px
//! noise on both images: the inlier mask is exact and the rotation is as good as
//! the refined fit on the true inliers, each in at least 99% of the scenes.

use nalgebra::Vector2;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use servo_geometry::rotation_angle_between;
use servo_vision::synthetic::{add_noise, random_scene, random_unit, SceneConfig};
use servo_vision::{decompose, estimate_homography, euclidean_homography, Method, RobustOptions};

use crate::{closest_candidate, SCENES};

/// 20% of 16, rounded up.
const OUTLIERS: usize = 4;
/// The reprojection error of an inlier in the current image carries the current
/// noise plus the desired noise magnified by the local scale of G (up to about 3
/// here, where the current camera is 3x closer): sigma_eff <= 0.5 sqrt(1 + 9) = 1.6 px,
/// and 8 px is 5 sigma_eff; a gross outlier (>= 30 px off) cannot fall below it.
const THRESHOLD_PX: f64 = 8.0;

#[test]
fn ransac_finds_the_outliers_and_matches_the_inlier_fit() {
    let mut rng = ChaCha8Rng::seed_from_u64(60);
    let config = SceneConfig::with_points(16);
    let (mut exact_masks, mut good_rotations) = (0, 0);
    let mut worst_ratio = 0.0f64;
    for index in 0..SCENES {
        let scene = random_scene(&mut rng, &config);
        let desired = add_noise(&mut rng, &scene.desired_px, 0.5);
        let mut current = add_noise(&mut rng, &scene.current_px, 0.5);
        let mut truth = vec![true; 16];
        let mut placed = 0;
        while placed < OUTLIERS {
            let k = rng.random_range(0..16);
            if truth[k] {
                truth[k] = false;
                let direction = random_unit(&mut rng);
                let offset = Vector2::new(direction.x, direction.y).normalize()
                    * rng.random_range(30.0..120.0);
                current[k] += offset;
                placed += 1;
            }
        }
        let options = RobustOptions::new(THRESHOLD_PX, index as u64);
        let robust = estimate_homography(&desired, &current, Method::Robust(options)).unwrap();
        if robust.inliers == truth {
            exact_masks += 1;
        }
        let inlier_desired: Vec<_> = desired
            .iter()
            .zip(&truth)
            .filter(|(_, &t)| t)
            .map(|(p, _)| *p)
            .collect();
        let inlier_current: Vec<_> = current
            .iter()
            .zip(&truth)
            .filter(|(_, &t)| t)
            .map(|(p, _)| *p)
            .collect();
        let reference =
            estimate_homography(&inlier_desired, &inlier_current, Method::Refined).unwrap();
        let rotation_error = |g: &nalgebra::Matrix3<f64>| {
            let h = euclidean_homography(g, &scene.intrinsics);
            let desired_m = servo_vision::synthetic::normalize(&scene.intrinsics, &desired);
            let current_m = servo_vision::synthetic::normalize(&scene.intrinsics, &current);
            let d = decompose(&h, &desired_m, &current_m).unwrap();
            rotation_angle_between(
                &closest_candidate(&d.candidates, &scene).rotation,
                &scene.rotation,
            )
        };
        let (ours, best) = (
            rotation_error(&robust.matrix),
            rotation_error(&reference.matrix),
        );
        if ours <= 1.1 * best + 0.01f64.to_radians() {
            good_rotations += 1;
        }
        worst_ratio = worst_ratio.max(ours / best);
    }
    println!(
        "robust: exact mask {:.1}%, rotation within 1.1x (+0.01 deg) {:.1}%, worst ratio {worst_ratio:.3}",
        100.0 * exact_masks as f64 / SCENES as f64,
        100.0 * good_rotations as f64 / SCENES as f64
    );
    assert!(
        exact_masks * 100 >= 99 * SCENES,
        "exact masks in {exact_masks} of {SCENES}"
    );
    assert!(
        good_rotations * 100 >= 99 * SCENES,
        "good rotations in {good_rotations} of {SCENES}"
    );
}

#[test]
fn ransac_is_reproducible_for_a_seed() {
    let mut rng = ChaCha8Rng::seed_from_u64(61);
    let scene = random_scene(&mut rng, &SceneConfig::with_points(16));
    let mut current = add_noise(&mut rng, &scene.current_px, 0.5);
    current[3] += Vector2::new(50.0, -40.0);
    let run = |seed| {
        estimate_homography(
            &scene.desired_px,
            &current,
            Method::Robust(RobustOptions::new(3.0, seed)),
        )
        .unwrap()
    };
    assert_eq!(run(9), run(9));
    assert!(!run(9).inliers[3]);
}
