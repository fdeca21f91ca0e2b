//! Tracking over sequences converging to H = I with 0.3 px noise on the current
//! image: no frame fails and every frame's estimate stays within a bound derived
//! from the noise.
//!
//! The bound, frames k >= 1. The tracker minimises `|r(theta)|^2` over the 6
//! parameters `theta = (w, x_h)` with `n*` fixed at the first frame's `n_hat`;
//! residuals are in pixels, and the pixel noise `e` is i.i.d. N(0, sigma^2) per
//! coordinate and independent of `n_hat` (earlier frame). Let `theta_b` be the
//! noise-free optimum of the same problem (same `n_hat`, noise-free pixels): the
//! bias that the error in `n_hat` causes, zero when `n_hat = n*` or `x_h = 0`.
//! Linearised at `theta_b` (the noise is 0.3 px, so second-order terms are
//! negligible), `J (theta_hat - theta_b) = -P e` with `P` the orthogonal
//! projector onto the span of the 6 columns of `J`, and `|P e|^2 / sigma^2` is
//! chi-square with 6 degrees of freedom, above 40 with probability 4.6e-7
//! (`e^-20 (1 + 20 + 200)`). Asserted: `|J (theta_hat - theta_b)| <= sqrt(40) sigma`,
//! and against ground truth, by the triangle inequality,
//! `|w_hat - w_true| <= |w_b - w_true| + sqrt(40) sigma sqrt(lambda_max(C_ww))`
//! (likewise for `x_h`) with `C = (J^T J)^-1`.
//!
//! Frame 0 (free decomposition of the 8-parameter fit): with `J_H` the pixel
//! Jacobian of the residuals with respect to the 9 entries of `H` at the truth
//! (the scale direction is in its null space), `|J_H (H_hat - H)|^2 / sigma^2`
//! is chi-square with 8 degrees of freedom, above 45 with probability 3.7e-7.
//! Asserted: `|J_H (H_hat - H)| <= sqrt(45) sigma`.
//!
//! Over the ~17 000 frames below the chance of a false alarm is below 1%.

use nalgebra::Rotation3;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use servo_geometry::{log_rotation, rotation_angle_between};
use servo_vision::synthetic::{add_noise, normalize, random_scene, SceneConfig};
use servo_vision::{
    fit_fixed_normal, fixed_normal_information, image_plane, HomographyTracker, TrackerConfig,
    View, VisionError,
};

use crate::perturbed_prior;

const SIGMA_PX: f64 = 0.3;
/// chi-square(6) quantile at tail probability 4.6e-7.
const CHI2_6: f64 = 40.0;
/// chi-square(8) quantile at tail probability 3.7e-7.
const CHI2_8: f64 = 45.0;

fn sequences(points: usize, count: usize, seed: u64) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let config = SceneConfig::with_points(points);
    let (mut frames, mut outside_cone_starts) = (0usize, 0usize);
    let (mut worst_ratio, mut worst_rotation_deg, mut worst_x_h) = (0.0f64, 0.0f64, 0.0f64);
    let (mut worst_converged_deg, mut worst_converged_bound_deg, mut worst_converged_ratio) =
        (0.0f64, 0.0f64, 0.0f64);
    let mut run = 0;
    while run < count {
        let start = random_scene(&mut rng, &config);
        let prior = perturbed_prior(&mut rng, &start.normal, 10f64.to_radians());
        let mut tracker = HomographyTracker::from_config(TrackerConfig {
            normal_cone: 30f64.to_radians(),
            noise_px: SIGMA_PX,
            ..TrackerConfig::new(prior, start.intrinsics)
        })
        .unwrap();
        let log_r0 = log_rotation(&start.rotation);
        let centre0 = start.current_centre();
        let desired = start.desired_normalized();
        let desired_2d = image_plane(View::Desired, &desired).unwrap();
        let metric = start.intrinsics.pixel_metric();
        // 70 frames: the pose shrinks geometrically to the goal by frame 60, then sits at H = I.
        for k in 0..70 {
            let s = if k < 60 { 0.88f64.powi(k) } else { 0.0 };
            let rotation = Rotation3::new(log_r0 * s);
            let x_f = -(rotation * (centre0 * s));
            let scene = start.moved_to(rotation, x_f);
            let current = normalize(
                &scene.intrinsics,
                &add_noise(&mut rng, &scene.current_px, SIGMA_PX),
            );
            let estimate = match tracker.update(&desired, &current) {
                Ok(estimate) => estimate,
                // A first frame the prior cannot settle is redrawn and counted: the
                // selection policy's faults, not tracking failures.
                Err(VisionError::NoSolutionInCone { .. }) if k == 0 => {
                    outside_cone_starts += 1;
                    break;
                }
                Err(other) => panic!("sequence {run}, frame {k}: {other}"),
            };
            if k == 0 {
                run += 1;
            }
            frames += 1;
            let current_2d = image_plane(View::Current, &current).unwrap();
            let cost = |h: &nalgebra::Matrix3<f64>| -> f64 {
                desired_2d
                    .iter()
                    .zip(&current_2d)
                    .map(|(s, d)| (metric * (servo_vision::transfer(h, s) - d)).norm_squared())
                    .sum()
            };
            let truth = scene.motion();
            let achieved = cost(&estimate.motion.homography());
            let (reference, quantile) = if k == 0 {
                // 8 parameters: the true H is in the model.
                (cost(&truth.homography()), CHI2_8)
            } else {
                // 6 parameters with n_hat: the noise-free optimum theta_b is the reference.
                let noise_free = image_plane(View::Current, &scene.current_normalized()).unwrap();
                let biased = fit_fixed_normal(
                    &desired_2d,
                    &noise_free,
                    &estimate.motion.normal,
                    &truth.rotation,
                    &truth.x_h,
                    &metric,
                );
                let motion = servo_vision::PlanarMotion {
                    rotation: biased.rotation,
                    x_h: biased.x_h,
                    normal: estimate.motion.normal,
                };
                (cost(&motion.homography()), CHI2_6)
            };
            let statistic = (reference - achieved) / (SIGMA_PX * SIGMA_PX);
            assert!(
                statistic <= quantile,
                "sequence {run}, frame {k}: likelihood-ratio statistic {statistic:.2} > {quantile}"
            );
            worst_ratio = worst_ratio.max(statistic / quantile);
            let w_error = rotation_angle_between(&estimate.motion.rotation, &truth.rotation);
            let x_error = (estimate.motion.x_h - truth.x_h).norm();
            worst_rotation_deg = worst_rotation_deg.max(w_error.to_degrees());
            worst_x_h = worst_x_h.max(x_error);
            if k >= 60 {
                // At H = I the bias of n_hat vanishes (x_h = 0): theta_b is the truth, and the
                // statistic above bounds the error against ground truth directly. Its extent
                // in rotation is sqrt(40) sigma sqrt(lambda_max(C_ww)), C = (J^T J)^-1.
                let information = fixed_normal_information(
                    &desired_2d,
                    &estimate.motion.normal,
                    &truth.rotation,
                    &truth.x_h,
                    &metric,
                );
                let covariance = information
                    .try_inverse()
                    .expect("6 parameters observed by >= 4 points");
                let extent = CHI2_6.sqrt()
                    * SIGMA_PX
                    * covariance
                        .fixed_view::<3, 3>(0, 0)
                        .into_owned()
                        .symmetric_eigen()
                        .eigenvalues
                        .max()
                        .sqrt();
                worst_converged_deg = worst_converged_deg.max(w_error.to_degrees());
                worst_converged_bound_deg = worst_converged_bound_deg.max(extent.to_degrees());
                worst_converged_ratio = worst_converged_ratio.max(w_error / extent);
            }
        }
    }
    println!(
        "tracking, {points} points: {frames} frames in {count} sequences ({outside_cone_starts} outside-the-cone first frames redrawn); \
         worst measured / bound {worst_ratio:.3}, worst rotation error {worst_rotation_deg:.4} deg, worst |x_h error| {worst_x_h:.2e}; \
         at H = I: worst rotation error {worst_converged_deg:.4} deg, largest Wald extent {worst_converged_bound_deg:.4} deg, worst error / extent {worst_converged_ratio:.3}"
    );
}

#[test]
fn four_point_sequences_stay_within_the_noise_bound() {
    sequences(4, 120, 70);
}

#[test]
fn sixteen_point_sequences_stay_within_the_noise_bound() {
    sequences(16, 120, 71);
}
