//! The branch rule, the residual gate and the tracker's failure modes, on
//! sequences where the camera moves from a start pose to the goal.

use nalgebra::{Rotation3, Unit, Vector2, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use servo_geometry::statistics::nearest_rank;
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

/// How far a decided normal may be from the truth: NORMAL_ERROR_SIGMAS
/// standard errors of the first frame's geometry (it only sharpens with more
/// frames), rad.
fn decision_tolerance(start: &Scene, desired_2d: &[Vector2<f64>]) -> f64 {
    NORMAL_ERROR_SIGMAS
        * normal_standard_error(
            desired_2d,
            &start.normal,
            &start.rotation,
            &start.x_h(),
            &start.intrinsics.pixel_metric(),
            SIGMA_PX,
        )
}

/// 70 frames: the pose shrinks geometrically to the goal by frame 60, then sits there.
fn schedule(k: i32) -> f64 {
    if k < 60 {
        0.88f64.powi(k)
    } else {
        0.0
    }
}

/// The upper quantile of the chi-square distribution with an even number of
/// degrees of freedom at tail `tail` (closed-form survival function, bisection).
fn chi_square_quantile(freedom: usize, tail: f64) -> f64 {
    let survival = |x: f64| {
        let (mut term, mut sum) = ((-0.5 * x).exp(), 0.0);
        for j in 0..freedom / 2 {
            sum += term;
            term *= 0.5 * x / (j + 1) as f64;
        }
        sum
    };
    let (mut low, mut high) = (0.0, 1e3);
    for _ in 0..200 {
        let middle = 0.5 * (low + high);
        if survival(middle) > tail {
            low = middle;
        } else {
            high = middle;
        }
    }
    high
}

/// 60 sequences from a random start straight to the goal (the camera centre on
/// a line, the rotation shrinking about a fixed axis), 0.3 px noise, the
/// default prior `[0, 0, 1]` and cone: the tracker decides the branch only when
/// the data can, decides right, and otherwise serves the loop an estimate that
/// explains every frame.
///
/// What a straight approach lets the data decide. With `y = R^T x_h` (the
/// camera's translation in F*), `H^T H - I = y n*^T + n* y^T + |y|^2 n* n*^T`:
/// `R` drops out, so the false branch's normal depends on `y` and `n*` only. On a
/// straight approach `y = s y_0` keeps its direction, and the false normal moves
/// only through the `s^2 |y_0|^2` term: from its first-frame value towards the
/// approach direction (`n'` -> `y_0 / |y_0|` as `s` -> 0; in sequence 2 the
/// first frame's false normal is 14 deg from it, and the per-frame
/// decompositions drift 12 deg), seen through an `x_h` that shrinks while it
/// happens. One constant false normal then explains the whole approach almost
/// as well as the true one. Measured by a twin tracker that shares the noisy
/// first frame (the same hypotheses and beliefs) and then sees the noise-free
/// frames: its evidence is the expected evidence `E` of the noisy run.
/// Sequence 2 (16 points): `E` = 5.06 nats, sequence 4: 0.41, against Wald's
/// bound `ln(1e6) = 13.8`; the best any test can do is the Neyman-Pearson test
/// with both normals known, whose log-likelihood ratio is `N(E, 2E)` (a
/// Gaussian shift): it picks the wrong branch with probability
/// `Phi(-sqrt(E / 2))`, 5.6% at `E = 5.06`. The 21 sequences this seed leaves
/// undecided all have `|E| <= 12.1`: they cannot be decided at a useful error
/// rate.
///
/// Asserted:
/// - every decision is right: a confirmed (or revised) normal is within
///   `NORMAL_ERROR_SIGMAS` first-frame standard errors of the truth, and a
///   decision never reverts;
/// - a sequence the twin decides (its expected evidence reaches the bound) is
///   decided under noise, on the same branch (measured at this seed; a noisy
///   evidence whose mean just reaches the bound crosses it about half the time
///   at that frame, more later as it grows), unless the twin decided at the
///   margin (its last undecided evidence within 20% of its bound), at most
///   twice in the 60;
/// - a sequence left undecided is one the twin leaves undecided too (`|E|`
///   under the twin's bound, at least 13.8: the two branches' predicted images
///   differ, summed over the whole run, by less than `2 sigma^2` times it, in
///   px^2), and the loop is served
///   anyway: the leader's estimate explains every frame within the noise
///   (`C / sigma^2` below the chi-square quantile at 1e-6 with `2 n` degrees of
///   freedom, `C` the inliers' squared pixel residuals), and both branches reach
///   `H = I` together, since each frame's `H` is the same for both.
///
/// A start whose normal is not observable (its first frame keeps the prior) is
/// the case of the test below, and is redrawn here, as is a true normal outside
/// the cone after first-frame noise.
#[test]
fn sequences_decide_the_branch_when_the_data_can_and_decide_right() {
    let mut rng = ChaCha8Rng::seed_from_u64(90);
    let (mut sequences, mut wrong_first, mut revised, mut redrawn) = (0, 0, 0, 0);
    let (mut undecided, mut wrong_first_undecided, mut twin_decided) = (0, 0, 0);
    let (mut both_within, mut marginal_twins) = (0, 0);
    let mut worst_ratio = 0.0f64;
    let mut largest_undecided_evidence = 0.0f64;
    let mut worst_fit_ratio = 0.0f64;
    let mut confirmation_frames = Vec::new();
    let threshold = -(1e-6f64.ln());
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
            Ok(first) if first.normal_status != NormalStatus::Prior => first,
            Ok(_) | Err(VisionError::NoSolutionInCone { .. }) => {
                redrawn += 1;
                continue;
            }
            Err(other) => panic!("sequence {sequences}: first frame: {other}"),
        };
        sequences += 1;
        let mut twin = tracker.clone();
        let tolerance = decision_tolerance(&start, &desired_2d);
        let leader_right = vector_angle(&first.motion.normal, &start.normal) <= tolerance;
        if let NormalStatus::Tentative { rival, .. } = &first.normal_status {
            // Both within the tolerance (a start near the observability limit):
            // either decision is right at this tolerance.
            both_within +=
                usize::from(leader_right && vector_angle(rival, &start.normal) <= tolerance);
        }
        wrong_first += usize::from(!leader_right);
        let mut decided_at = (first.normal_status == NormalStatus::Confirmed).then_some(0);
        let (mut was_revised, mut twin_revised) = (false, false);
        let mut twin_decided_at = decided_at;
        let (mut twin_evidence, mut twin_threshold) = (0.0, threshold);
        for k in 1..70 {
            let scene = towards_goal(&start, schedule(k));
            let estimate = tracker
                .update(&desired, &noisy(&mut rng, &scene))
                .unwrap_or_else(|e| panic!("sequence {sequences}, frame {k}: {e}"));
            match &estimate.normal_status {
                NormalStatus::Confirmed => {
                    decided_at.get_or_insert(k);
                }
                NormalStatus::Revised { .. } => {
                    assert!(decided_at.is_none(), "revised after confirmation");
                    was_revised = true;
                    decided_at = Some(k);
                }
                NormalStatus::Tentative { .. } => {
                    assert!(decided_at.is_none(), "tentative after confirmation")
                }
                NormalStatus::Prior => panic!("sequence {sequences}: the start is observable"),
            }
            if twin_decided_at.is_none() {
                let expected = twin
                    .update(&desired, &scene.current_normalized())
                    .unwrap_or_else(|e| panic!("sequence {sequences}, twin frame {k}: {e}"));
                match expected.normal_status {
                    NormalStatus::Tentative {
                        evidence,
                        threshold,
                        ..
                    } => (twin_evidence, twin_threshold) = (evidence, threshold),
                    NormalStatus::Revised { .. } => {
                        twin_revised = true;
                        twin_decided_at = Some(k);
                    }
                    _ => twin_decided_at = Some(k),
                }
            }
            let error = vector_angle(&estimate.motion.normal, &start.normal);
            if decided_at.is_some() {
                assert!(
                    error <= tolerance,
                    "sequence {sequences}, frame {k}: decided on a normal {:.2} deg off (tolerance {:.2} deg)",
                    error.to_degrees(),
                    tolerance.to_degrees()
                );
                worst_ratio = worst_ratio.max(error / tolerance);
            } else {
                // Undecided: the leader's estimate must explain the frame.
                let inliers = estimate.inliers.iter().filter(|&&i| i).count();
                let statistic = inliers as f64 * (estimate.reprojection_rms_px / SIGMA_PX).powi(2);
                let bound = chi_square_quantile(2 * inliers, 1e-6);
                assert!(
                    statistic <= bound,
                    "sequence {sequences}, frame {k}: the leader explains the frame with C / sigma^2 = {statistic:.1} > {bound:.1}"
                );
                worst_fit_ratio = worst_fit_ratio.max(statistic / bound);
            }
        }
        match (decided_at, twin_decided_at) {
            (Some(at), twin) => {
                confirmation_frames.push(at);
                if twin.is_some_and(|t| t > 0) {
                    assert_eq!(
                        was_revised, twin_revised,
                        "sequence {sequences}: decided on another branch than the noise-free twin"
                    );
                }
            }
            // The bound grows with the nuisance walk, which the noise-free twin
            // carries as much as the noisy run: a twin that crosses it at the
            // margin (its last undecided evidence within 20% of the bound) can
            // leave the noisy run, whose drift the noise weakens, just below.
            // Anything else is a failure.
            (None, Some(_)) => {
                assert!(
                    twin_evidence.abs() >= 0.8 * twin_threshold,
                    "sequence {sequences} ({points} points): the noise-free twin decides clearly (evidence {twin_evidence:.2}, bound {twin_threshold:.2}) but the noisy run never does"
                );
                marginal_twins += 1;
            }
            (None, None) => {
                // The bound grows with the nuisance walk's variance (at least Wald's).
                assert!(twin_threshold >= threshold);
                assert!(twin_evidence.abs() < twin_threshold);
                undecided += 1;
                wrong_first_undecided += usize::from(!leader_right);
                largest_undecided_evidence = largest_undecided_evidence.max(twin_evidence.abs());
            }
        }
        twin_decided += usize::from(twin_decided_at.is_some_and(|t| t > 0));
        if !leader_right && decided_at.is_some() {
            assert!(
                was_revised,
                "sequence {sequences}: wrong first leader never revised"
            );
        }
        revised += usize::from(was_revised);
    }
    // The prior [0, 0, 1] must prefer the wrong branch in some of these
    // sequences, and the test must revise some of them.
    assert!(wrong_first > 0 && revised > 0);
    assert!(twin_decided > 0 && undecided < 60);
    assert!(
        marginal_twins <= 2,
        "{marginal_twins} marginal twin decisions"
    );
    confirmation_frames.sort();
    println!(
        "branches: 60 sequences (8 and 16 points, {redrawn} redrawn: unobservable start or the true normal outside the {DEFAULT_NORMAL_CONE_DEG} deg cone): \
         {wrong_first} started on the wrong branch, {revised} revised, {both_within} with both branches within the tolerance; {} decided (by frame {}, median {}), {twin_decided} of them by the evidence of the noise-free twin; \
         {undecided} undecided ({wrong_first_undecided} on the wrong leader, {marginal_twins} beside a twin that decided at the margin), largest noise-free evidence among them {largest_undecided_evidence:.2} (bound {threshold:.2}); \
         worst decided normal error / tolerance {worst_ratio:.3}; worst undecided fit statistic / chi-square bound {worst_fit_ratio:.3}",
        confirmation_frames.len(),
        confirmation_frames.last().copied().unwrap_or(0),
        confirmation_frames.get(confirmation_frames.len() / 2).copied().unwrap_or(0)
    );
}

/// 40 slow approaches, as a fast camera sees a slow loop (a 125 Hz camera on
/// certified gains): 600 frames, the pose shrinking by 0.3% a frame, 0.3 px
/// noise, the default prior and cone. Each frame repeats nearly the view
/// before it, so the pixels' evidence between the branches grows slowly while
/// each branch's own 6-parameter fit absorbs every frame's noise in its own
/// subspace: a zero-mean walk in `Lambda` whose variance grows by
/// `6 - tr(P_leader P_rival)` a frame. Wald's bound alone is crossed by that
/// walk (with it alone, 3 of these 40 decide on a normal 22-75 deg off, tried); the
/// tracker's bound adds a time-uniform bound on the walk at the same `alpha`.
///
/// Asserted: every decision is right (within `NORMAL_ERROR_SIGMAS` first-frame
/// standard errors of the true normal).
#[test]
fn slow_approaches_do_not_decide_on_the_walk_of_the_fits() {
    let mut rng = ChaCha8Rng::seed_from_u64(125);
    let (mut sequences, mut decided, mut wrong) = (0, 0, Vec::new());
    while sequences < 40 {
        let config = SceneConfig {
            max_view_angle: 40f64.to_radians(),
            ..SceneConfig::with_points(8)
        };
        let start = random_scene(&mut rng, &config);
        let desired = start.desired_normalized();
        let desired_2d = image_plane(View::Desired, &desired).unwrap();
        let mut tracker = default_tracker(&start);
        match tracker.update(&desired, &noisy(&mut rng, &start)) {
            Ok(first) if first.normal_status != NormalStatus::Prior => {}
            Ok(_) | Err(VisionError::NoSolutionInCone { .. }) => continue,
            Err(other) => panic!("sequence {sequences}: first frame: {other}"),
        }
        sequences += 1;
        let tolerance = decision_tolerance(&start, &desired_2d);
        for k in 1..600 {
            let scene = towards_goal(&start, 0.997f64.powi(k));
            let estimate = tracker
                .update(&desired, &noisy(&mut rng, &scene))
                .unwrap_or_else(|e| panic!("sequence {sequences}, frame {k}: {e}"));
            if matches!(
                estimate.normal_status,
                NormalStatus::Confirmed | NormalStatus::Revised { .. }
            ) {
                decided += 1;
                let error = vector_angle(&estimate.motion.normal, &start.normal);
                if error > tolerance {
                    wrong.push((sequences, k, error.to_degrees()));
                }
                break;
            }
        }
    }
    println!("slow approaches: {sequences} sequences, {decided} decided, wrong: {wrong:?}");
    // The bound still lets most of them decide (27 of 40 at this seed).
    assert!(decided >= 20, "{decided} decided");
    assert!(wrong.is_empty(), "decided on a wrong normal: {wrong:?}");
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

/// The `q`-quantile (nearest rank) of a list, sorted in place.
fn percentile(values: &mut [f64], q: f64) -> f64 {
    values.sort_by(f64::total_cmp);
    nearest_rank(values, q)
}

/// 5% outliers of up to 20 px on 0.3 px noise, in the confirmed state.
///
/// Expected: the gate judges each point by its prediction error from the fit of
/// the others (leave-one-out, and leave-two-out when two outliers mask each
/// other), which keeps about `sqrt(1 - h)` of the displacement (`h` the
/// leverage, about 6/n); with 4 standard deviations of 0.3 px, displacements
/// below about 2.4 px at 8 points (1.7 px at 16) cannot be told from noise:
/// `(2.4 / 20)^2 = 1.4%` of a uniform disk, so the catch rate should be about
/// 98%, less where three outliers fall on 8 points (0.6% of frames). An inlier
/// exceeds the gate with probability `exp(-8) = 3.4e-4` when the fit is clean,
/// more on frames whose outliers drag the fit. Measured (this seed): 8 points
/// 98.16% caught, 0.130% of inliers rejected; 16 points 99.06%, 0.062% (the
/// same before and after the gate was made to reuse the fit's linearization).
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
