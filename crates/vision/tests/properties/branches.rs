//! The branch rule, the residual gate and the tracker's failure modes, on
//! sequences where the camera moves from a start pose to the goal.

use nalgebra::{Rotation3, Unit, Vector2, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use servo_geometry::{log_rotation, rotation_angle_between, vector_angle};
use servo_vision::synthetic::{add_noise, normalize, random_scene, Scene, SceneConfig};
use servo_vision::{
    fit_fixed_normal, image_plane, normal_standard_error, HomographyTracker, NormalStatus,
    TrackerConfig, View, VisionError, DEFAULT_NORMAL_CONE_DEG,
};

const SIGMA_PX: f64 = 0.3;
/// `sqrt(chi-square(2) quantile at 1e-4) = sqrt(-2 ln 1e-4)`: a 2D normal error
/// exceeds this many standard errors with probability 1e-4.
const NORMAL_ERROR_SIGMAS: f64 = 4.29;

/// The start scene's camera a fraction `s` of the way from the goal (rotation
/// and camera centre shrink together), as the loop would move it.
fn towards_goal(start: &Scene, s: f64) -> Scene {
    let rotation = Rotation3::new(log_rotation(&start.rotation) * s);
    start.moved_to(rotation, -(rotation * (start.current_centre() * s)))
}

fn noisy(rng: &mut ChaCha8Rng, scene: &Scene) -> Vec<Vector3<f64>> {
    normalize(
        &scene.intrinsics,
        &add_noise(rng, &scene.current_px, SIGMA_PX),
    )
}

fn default_tracker(scene: &Scene) -> HomographyTracker {
    HomographyTracker::from_config(TrackerConfig {
        noise_px: SIGMA_PX,
        ..TrackerConfig::new(Unit::new_normalize(Vector3::z()), scene.intrinsics)
    })
    .unwrap()
}

/// 70 frames: the pose shrinks geometrically to the goal by frame 60, then sits there.
fn schedule(k: i32) -> f64 {
    if k < 60 {
        0.88f64.powi(k)
    } else {
        0.0
    }
}

#[test]
fn sequences_confirm_the_true_normal_with_the_default_prior_and_cone() {
    let mut rng = ChaCha8Rng::seed_from_u64(90);
    let (mut sequences, mut wrong_first, mut revised, mut redrawn) = (0, 0, 0, 0);
    let mut worst_ratio = 0.0f64;
    let mut confirmation_frames = Vec::new();
    while sequences < 60 {
        let points = if sequences % 2 == 0 { 8 } else { 16 };
        // Desired views tilted 0-40 deg from the plane normal about a random axis.
        let config = SceneConfig {
            max_view_angle: 40f64.to_radians(),
            ..SceneConfig::with_points(points)
        };
        let start = random_scene(&mut rng, &config);
        let desired = start.desired_normalized();
        let desired_2d = image_plane(View::Desired, &desired).unwrap();
        let mut tracker = default_tracker(&start);
        let first = match tracker.update(&desired, &noisy(&mut rng, &start)) {
            Ok(first) => first,
            // The true normal outside the default cone after first-frame noise: not this test's case.
            Err(VisionError::NoSolutionInCone { .. }) => {
                redrawn += 1;
                continue;
            }
            Err(other) => panic!("sequence {sequences}: first frame: {other}"),
        };
        sequences += 1;
        // The frozen normal is the first frame's estimate: its error is within
        // NORMAL_ERROR_SIGMAS standard errors of that frame's geometry.
        let standard_error = normal_standard_error(
            &desired_2d,
            &start.normal,
            &start.rotation,
            &start.x_h(),
            &start.intrinsics.pixel_metric(),
            SIGMA_PX,
        );
        let tolerance = NORMAL_ERROR_SIGMAS * standard_error;
        let leader_right = vector_angle(&first.motion.normal, &start.normal) <= tolerance;
        if let NormalStatus::Tentative { rival, .. } = &first.normal_status {
            // The two branches are told apart at this tolerance.
            assert!(vector_angle(rival, &start.normal) > tolerance || leader_right);
        }
        wrong_first += usize::from(!leader_right);
        let mut confirmed_at = matches!(first.normal_status, NormalStatus::Confirmed).then_some(0);
        let mut was_revised = false;
        let mut last_status = first.normal_status.clone();
        for k in 1..70 {
            let scene = towards_goal(&start, schedule(k));
            let estimate = tracker
                .update(&desired, &noisy(&mut rng, &scene))
                .unwrap_or_else(|e| panic!("sequence {sequences}, frame {k}: {e}"));
            match estimate.normal_status {
                NormalStatus::Confirmed => {
                    confirmed_at.get_or_insert(k);
                }
                NormalStatus::Revised { .. } => {
                    assert!(confirmed_at.is_none(), "revised after confirmation");
                    was_revised = true;
                    confirmed_at = Some(k);
                }
                NormalStatus::Tentative { .. } => {
                    assert!(confirmed_at.is_none(), "tentative after confirmation")
                }
                NormalStatus::Prior => panic!("sequence {sequences}: the start is observable"),
            }
            last_status = estimate.normal_status.clone();
            let error = vector_angle(&estimate.motion.normal, &start.normal);
            if confirmed_at.is_some() {
                assert!(
                    error <= tolerance,
                    "sequence {sequences}, frame {k}: confirmed on a normal {:.2} deg off (tolerance {:.2} deg)",
                    error.to_degrees(),
                    tolerance.to_degrees()
                );
                worst_ratio = worst_ratio.max(error / tolerance);
            }
        }
        let confirmed_at = confirmed_at
            .unwrap_or_else(|| {
                panic!("sequence {sequences} ({points} points) never confirmed its normal: last {last_status:?}, first leader right {leader_right}, tolerance {:.2} deg", tolerance.to_degrees())
            });
        confirmation_frames.push(confirmed_at);
        if !leader_right {
            assert!(
                was_revised,
                "sequence {sequences}: wrong first leader never revised"
            );
        }
        revised += usize::from(was_revised);
    }
    // The prior [0, 0, 1] must prefer the wrong branch in some of these sequences.
    assert!(wrong_first > 0 && revised >= wrong_first);
    confirmation_frames.sort();
    println!(
        "branches: 60 sequences (8 and 16 points, {redrawn} redrawn with the true normal outside the {DEFAULT_NORMAL_CONE_DEG} deg cone): \
         {wrong_first} started on the wrong branch, {revised} revised; confirmed by frame {} (median {}); worst normal error / tolerance {worst_ratio:.3}",
        confirmation_frames.last().unwrap(),
        confirmation_frames[confirmation_frames.len() / 2]
    );
}

/// Displaces 5% of the points (at least one per frame in expectation over frames)
/// uniformly within a disk of 20 px; returns the outlier mask (`true` = outlier).
fn inject_outliers(rng: &mut ChaCha8Rng, pixels: &mut [Vector2<f64>]) -> Vec<bool> {
    pixels
        .iter_mut()
        .map(|p| {
            let outlier = rng.random_bool(0.05);
            if outlier {
                let (radius, angle) = (
                    20.0 * rng.random_range(0.0f64..1.0).sqrt(),
                    rng.random_range(0.0..std::f64::consts::TAU),
                );
                *p += Vector2::new(angle.cos(), angle.sin()) * radius;
            }
            outlier
        })
        .collect()
}

fn percentile(values: &mut [f64], q: f64) -> f64 {
    values.sort_by(f64::total_cmp);
    values[((values.len() - 1) as f64 * q).round() as usize]
}

/// 5% outliers of up to 20 px on 0.3 px noise, in the confirmed state.
///
/// Expected: an outlier displaced by less than the gate (4 robust sigmas, about
/// 1.2 px, shrunk further by the leverage the fit gives it) cannot be told from
/// noise, which is `(1.2 / 20)^2 = 0.4%` of a uniform disk: the catch rate should
/// be about 99%; an inlier exceeds the gate with probability `exp(-8) = 3.4e-4`
/// (more where the robust scale is below the true one on a few points).
/// The uncaught outliers sit within the gate, so they act as noise of at most
/// 4 sigma on 5% of the points: the estimate's error quantiles should be within
/// a few percent of those of the fit on the true inliers only; asserted within 25%
/// (the sampling error of a 95th percentile over these frames is about 10%).
fn outlier_frames(points: usize, seed: u64) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let config = SceneConfig::with_points(points);
    let (mut outliers, mut caught, mut inliers, mut rejected) = (0usize, 0usize, 0usize, 0usize);
    let (mut gated_rotation, mut clean_rotation, mut gated_x_h, mut clean_x_h) =
        (vec![], vec![], vec![], vec![]);
    for _ in 0..150 {
        let start = random_scene(&mut rng, &config);
        let desired = start.desired_normalized();
        let desired_2d = image_plane(View::Desired, &desired).unwrap();
        let metric = start.intrinsics.pixel_metric();
        // The true normal with a narrow cone: one hypothesis, confirmed from the first frame.
        let mut tracker = HomographyTracker::from_config(TrackerConfig {
            normal_cone: 20f64.to_radians(),
            noise_px: SIGMA_PX,
            ..TrackerConfig::new(start.normal, start.intrinsics)
        })
        .unwrap();
        match tracker.update(&desired, &noisy(&mut rng, &start)) {
            Ok(first) if first.normal_status == NormalStatus::Confirmed => {}
            _ => continue,
        }
        for k in 1..10 {
            let scene = towards_goal(&start, 0.97f64.powi(k));
            let mut pixels = add_noise(&mut rng, &scene.current_px, SIGMA_PX);
            let truth = inject_outliers(&mut rng, &mut pixels);
            let previous = tracker.motion().unwrap();
            let current = normalize(&scene.intrinsics, &pixels);
            let estimate = tracker.update(&desired, &current).unwrap();
            assert_eq!(estimate.inliers.len(), points);
            assert_eq!(estimate.alpha.len(), points);
            for (&outlier, &kept) in truth.iter().zip(&estimate.inliers) {
                if outlier {
                    outliers += 1;
                    caught += usize::from(!kept);
                } else {
                    inliers += 1;
                    rejected += usize::from(!kept);
                }
            }
            let keep = |values: &[Vector2<f64>]| -> Vec<Vector2<f64>> {
                values
                    .iter()
                    .zip(&truth)
                    .filter(|(_, &o)| !o)
                    .map(|(p, _)| *p)
                    .collect()
            };
            let current_2d = image_plane(View::Current, &current).unwrap();
            let clean = fit_fixed_normal(
                &keep(&desired_2d),
                &keep(&current_2d),
                &previous.normal,
                &previous.rotation,
                &previous.x_h,
                &metric,
            );
            let truth_motion = scene.motion();
            gated_rotation.push(rotation_angle_between(
                &estimate.motion.rotation,
                &truth_motion.rotation,
            ));
            clean_rotation.push(rotation_angle_between(
                &clean.rotation,
                &truth_motion.rotation,
            ));
            gated_x_h.push((estimate.motion.x_h - truth_motion.x_h).norm());
            clean_x_h.push((clean.x_h - truth_motion.x_h).norm());
        }
    }
    let catch_rate = caught as f64 / outliers as f64;
    let false_rejects = rejected as f64 / inliers as f64;
    let mut ratios = vec![];
    for (gated, clean) in [
        (&mut gated_rotation, &mut clean_rotation),
        (&mut gated_x_h, &mut clean_x_h),
    ] {
        for q in [0.5, 0.95] {
            ratios.push(percentile(gated, q) / percentile(clean, q));
        }
    }
    println!(
        "gate, {points} points: {outliers} outliers, caught {:.2}%; {inliers} inliers, rejected {:.3}%; \
         error quantile ratios gated / inlier-only (rotation median, p95; x_h median, p95) {ratios:.3?}",
        100.0 * catch_rate,
        100.0 * false_rejects
    );
    assert!(outliers > 100);
    assert!(catch_rate >= 0.95, "catch rate {catch_rate}");
    assert!(false_rejects <= 0.01, "false-reject rate {false_rejects}");
    assert!(ratios.iter().all(|&r| r <= 1.25), "ratios {ratios:?}");
}

#[test]
fn the_gate_catches_outliers_at_eight_points() {
    outlier_frames(8, 91);
}

#[test]
fn the_gate_catches_outliers_at_sixteen_points() {
    outlier_frames(16, 92);
}

#[test]
fn a_fit_that_does_not_converge_is_an_error_and_keeps_the_state() {
    let mut rng = ChaCha8Rng::seed_from_u64(93);
    let start = random_scene(&mut rng, &SceneConfig::with_points(16));
    let desired = start.desired_normalized();
    let mut tracker = HomographyTracker::from_config(TrackerConfig {
        normal_cone: 40f64.to_radians(),
        noise_px: SIGMA_PX,
        max_fit_iterations: 1,
        ..TrackerConfig::new(start.normal, start.intrinsics)
    })
    .unwrap();
    let frame = noisy(&mut rng, &start);
    let first = tracker.update(&desired, &frame).unwrap();
    assert_eq!(first.normal_status, NormalStatus::Confirmed);
    let kept = tracker.motion().unwrap();
    // Halfway to the goal in one frame: one linearization cannot reach the optimum.
    let jump = noisy(&mut rng, &towards_goal(&start, 0.5));
    assert!(matches!(
        tracker.update(&desired, &jump),
        Err(VisionError::FitDidNotConverge { iterations: 1, .. })
    ));
    assert_eq!(tracker.motion().unwrap(), kept);
    // The same frame again starts at its own optimum: converged in one step.
    let again = tracker.update(&desired, &frame).unwrap();
    assert!(rotation_angle_between(&again.motion.rotation, &kept.rotation) < 1e-3);
}

#[test]
fn a_first_frame_at_the_goal_keeps_the_prior_until_motion_makes_the_normal_observable() {
    let mut rng = ChaCha8Rng::seed_from_u64(94);
    let config = SceneConfig {
        max_view_angle: 40f64.to_radians(),
        ..SceneConfig::with_points(8)
    };
    let start = random_scene(&mut rng, &config);
    let desired = start.desired_normalized();
    let mut tracker = default_tracker(&start);
    let prior = tracker.config().normal_prior;
    // Leaving the goal: the pose grows from 0 towards the start scene's.
    let mut formed_at = None;
    for k in 0..40 {
        let s = if k == 0 { 0.0 } else { 0.002 * 1.2f64.powi(k) };
        let scene = towards_goal(&start, s.min(1.0));
        let estimate = tracker.update(&desired, &noisy(&mut rng, &scene)).unwrap();
        if estimate.normal_status == NormalStatus::Prior {
            assert!(formed_at.is_none(), "frame {k}: back to the prior");
            assert_eq!(estimate.motion.normal, prior);
            assert!(tracker.normal().is_none());
            assert!(estimate.initial);
        } else {
            formed_at.get_or_insert(k);
        }
    }
    let formed_at = formed_at.expect("the normal becomes observable as the camera leaves");
    // At the goal the normal cannot be observable; H = I to noise.
    assert!(formed_at > 0);
    let normal = tracker.normal().unwrap();
    println!(
        "at the goal: normal observable from frame {formed_at}; final normal {:.2} deg off",
        vector_angle(&normal, &start.normal).to_degrees()
    );
}
