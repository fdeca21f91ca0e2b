//! Unit tests of the loop's stages: the convergence window's edges, fault
//! timing, the held twist on a dropped frame, which frame the controller gets
//! under latency, the pairing of the encoder rotation with its image, and the
//! convergence rule against a chattering controller.

use nalgebra::{Matrix6, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use servo_control::{ControlError, Controller, EndEffectorTwist, Measurement, Validation};
use servo_geometry::rotation_angle_between;
use servo_scenario::ConvergenceRule;

use super::{ConvergenceWindow, Simulation, StopFlag};
use crate::observe::{History, Observer, Phase, Snapshot};
use crate::summary::{FaultKind, StopReason};

const PERIOD: f64 = 0.032;

/// A rule with 1 px of stated noise and frames whose information is
/// `I / s^2`, so that each frame's covariance is `s^2 I` (`S` below): the
/// tests choose the scatter, offsets and tolerances in units of `S`.
fn rule(hold_s: f64, hold_max_s: f64) -> ConvergenceRule {
    ConvergenceRule {
        true_rotation_rad: 1e-2,
        true_translation: 1e-2,
        confidence: 0.95,
        hold_s,
        hold_max_s,
        noise_px: 1.0,
        quantization_px: 0.0,
        teach_frames: 1000,
    }
}

/// A frame's standard deviation per coordinate.
const S: f64 = 1e-3;

fn push(
    window: &mut ConvergenceWindow,
    k: usize,
    rotation: Vector3<f64>,
    translation: Vector3<f64>,
) {
    let information = Matrix6::identity() / (S * S);
    window.push(k as f64 * PERIOD, &rotation, &translation, &information);
}

/// A still camera: the frames scatter as predicted (seeded Gaussian draws of
/// standard deviation `S`) about `offset` in both blocks.
fn still(
    window: &mut ConvergenceWindow,
    frames: std::ops::Range<usize>,
    offset: f64,
    rng: &mut ChaCha8Rng,
) {
    let normal = Normal::new(0.0, S).unwrap();
    let mut draw = || Vector3::from_fn(|_, _| offset + normal.sample(rng));
    for k in frames {
        let (r, t) = (draw(), draw());
        push(window, k, r, t);
    }
}

#[test]
fn the_window_is_full_once_its_frames_cover_hold_s_and_judges_only_a_fresh_frame() {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let mut window = ConvergenceWindow::new(rule(1.0, 1.0), PERIOD);
    // Frames captured in the last hold_s: ages 0 .. 0.992 s, 32 frames; the
    // window covers hold_s once the oldest is hold_s - T old (k = 31).
    for k in 0..31 {
        still(&mut window, k..k + 1, 0.0, &mut rng);
        assert!(
            !window.converged(k as f64 * PERIOD),
            "frame {k}: not full yet"
        );
    }
    still(&mut window, 31..32, 0.0, &mut rng);
    assert!(window.converged(31.0 * PERIOD));
    assert_eq!(window.len(), 32);
    // A verdict is given on the frame just delivered only.
    assert!(!window.converged(32.0 * PERIOD));
    // Old frames leave: the window stays 32 frames long.
    still(&mut window, 32..33, 0.0, &mut rng);
    assert_eq!(window.len(), 32);
    assert!(window.converged(32.0 * PERIOD));
}

#[test]
fn scatter_beyond_the_stated_noise_or_a_drift_is_not_still() {
    // Chatter of +-6 S about zero: the mean is 0, the scatter 18 times the
    // variance the rule allows a frame (S^2 of noise plus S^2 of motion, a
    // tenth of the 1e-2 tolerance).
    let mut window = ConvergenceWindow::new(rule(1.0, 1.0), PERIOD);
    for k in 0..32 {
        let sign = if k % 2 == 0 { 6.0 } else { -6.0 };
        push(&mut window, k, Vector3::x() * sign * S, Vector3::zeros());
    }
    assert!(!window.converged(31.0 * PERIOD), "chatter beyond the noise");
    // +-0.5 S is within it.
    let mut window = ConvergenceWindow::new(rule(1.0, 1.0), PERIOD);
    for k in 0..32 {
        let sign = if k % 2 == 0 { 0.5 } else { -0.5 };
        push(&mut window, k, Vector3::x() * sign * S, Vector3::zeros());
    }
    assert!(window.converged(31.0 * PERIOD), "chatter within the noise");
    // A drift of 6 S across the window, well inside the tolerance and
    // scattering within what the rule allows (a ramp's variance is 3 S^2 a
    // frame against 2 S^2 allowed, in one of six coordinates): the halves'
    // means differ by 3 S, 6 standard errors of their difference.
    let mut window = ConvergenceWindow::new(rule(1.0, 1.0), PERIOD);
    for k in 0..32 {
        push(
            &mut window,
            k,
            Vector3::x() * (6.0 * S * k as f64 / 31.0),
            Vector3::zeros(),
        );
    }
    assert!(!window.converged(31.0 * PERIOD), "a drift");
}

#[test]
fn the_mean_must_be_within_the_tolerance_by_its_confidence_bound() {
    // 32 frames, teach 1000: the bound's uncertainty is
    // sqrt(chi2_3(0.95) S^2 (1/32 + 1/1000)) = 0.50 S per block, and the mean
    // plus it must stay under nine tenths of the tolerance (the last tenth is
    // the motion the stillness tests allow).
    let uncertainty = (servo_geometry::statistics::chi_square_quantile(3.0, 0.95)
        * (1.0f64 / 32.0 + 1.0 / 1000.0))
        .sqrt()
        * S;
    let tolerance = 0.9 * 1e-2;
    let run = |offset: f64| {
        let mut window = ConvergenceWindow::new(rule(1.0, 1.0), PERIOD);
        for k in 0..32 {
            push(&mut window, k, Vector3::x() * offset, Vector3::y() * offset);
        }
        (
            window.converged(31.0 * PERIOD),
            window.resolution().unwrap(),
        )
    };
    let (inside, resolution) = run(tolerance - uncertainty - 1e-6);
    assert!(inside);
    assert!(
        (resolution.rotation_rad - uncertainty).abs() < 1e-12,
        "{resolution:?}"
    );
    assert!(
        (resolution.translation - uncertainty).abs() < 1e-12,
        "{resolution:?}"
    );
    let (outside, _) = run(tolerance - uncertainty + 1e-6);
    assert!(!outside, "mean plus bound above the tolerance");
}

#[test]
fn a_longer_window_resolves_what_a_short_one_cannot_and_a_bias_floor_never_averages() {
    // Frames of standard deviation 20 S: the bound is 10.0 S over a 1 s
    // window (32 frames), 7.3 S over 2 s (63) and 6.1 S over 3 s (94); nine
    // tenths of the tolerance, 6.3 S, needs the 3 s window, full at frame 93.
    let mut rule = rule(1.0, 4.0);
    rule.true_rotation_rad = 7e-3;
    rule.true_translation = 7e-3;
    let information = Matrix6::identity() / (400.0 * S * S);
    let mut window = ConvergenceWindow::new(rule, PERIOD);
    let mut first = None;
    for k in 0..200 {
        window.push(
            k as f64 * PERIOD,
            &Vector3::zeros(),
            &Vector3::zeros(),
            &information,
        );
        if first.is_none() && window.converged(k as f64 * PERIOD) {
            first = Some(k);
        }
    }
    assert_eq!(first, Some(93), "the 3 s window resolves 7 S");
    // A rounding step whose bias alone exceeds the tolerance: never, and the
    // resolution the summary reports says so.
    rule.quantization_px = 1.0; // s_q^2 = 1/12 px^2 against 1 px of noise
    let mut window = ConvergenceWindow::new(rule, PERIOD);
    for k in 0..200 {
        window.push(
            k as f64 * PERIOD,
            &Vector3::zeros(),
            &Vector3::zeros(),
            &information,
        );
        assert!(!window.converged(k as f64 * PERIOD));
    }
    let floor = (servo_geometry::statistics::chi_square_quantile(3.0, 0.95)
        * 400.0
        * S
        * S
        * (1.0 / 125.0 + 1.0 / 1000.0 + 2.0 / 12.0))
        .sqrt();
    let resolution = window.resolution().unwrap();
    assert!(
        (resolution.rotation_rad - floor).abs() < 1e-9 * floor,
        "{resolution:?} vs {floor}"
    );
    assert!(resolution.rotation_rad > 7e-3);
    // A frame whose fit determines no pose (singular information) is no
    // evidence: a window that holds it never converges.
    let mut window = ConvergenceWindow::new(self::rule(1.0, 1.0), PERIOD);
    for k in 0..32 {
        window.push(
            k as f64 * PERIOD,
            &Vector3::zeros(),
            &Vector3::zeros(),
            &Matrix6::zeros(),
        );
    }
    assert!(!window.converged(31.0 * PERIOD));
}

/// The paper's setting (ideal flange, no noise) with overrides: fast and exact.
fn kinematic(overrides: &[&str]) -> Simulation {
    let overrides: Vec<String> = overrides.iter().map(|s| (*s).to_owned()).collect();
    Simulation::load("paper-ideal", &overrides).expect("paper-ideal loads")
}

/// Wraps the scenario's law and keeps every measurement it was given.
struct Recording {
    inner: Box<dyn Controller + Send>,
    seen: Vec<Measurement>,
    fail_on_call: Option<usize>,
}

impl Controller for Recording {
    fn name(&self) -> &str {
        "recording"
    }
    fn validate(&self) -> Result<Validation, ControlError> {
        self.inner.validate()
    }
    fn compute(&mut self, m: &Measurement) -> Result<EndEffectorTwist, ControlError> {
        self.seen.push(m.clone());
        if self.fail_on_call == Some(self.seen.len()) {
            return Err(ControlError::BadMeasurement("planned failure".into()));
        }
        self.inner.compute(m)
    }
}

fn recording(sim: &Simulation) -> Recording {
    Recording {
        inner: sim.controller().unwrap(),
        seen: Vec::new(),
        fail_on_call: None,
    }
}

fn run_with_history(
    sim: &Simulation,
    controller: &mut dyn Controller,
) -> (crate::RunSummary, History) {
    let mut history = History::default();
    let summary = {
        let mut observers: Vec<&mut dyn Observer> = vec![&mut history];
        sim.run(controller, &mut observers, &StopFlag::new())
            .unwrap()
    };
    (summary, history)
}

#[test]
fn a_controller_error_is_a_fault_at_the_tick_of_its_frame() {
    let sim = kinematic(&["duration_s=2.0"]);
    let mut law = recording(&sim);
    law.fail_on_call = Some(5);
    let (summary, history) = run_with_history(&sim, &mut law);
    let fault = summary.fault.expect("a fault");
    assert_eq!(fault.kind, FaultKind::Controller);
    // Calls 1..5 are ticks 0..4: the fifth frame was captured at 4 T.
    assert!(
        (fault.time_s - 4.0 * PERIOD).abs() < 1e-12,
        "{}",
        fault.time_s
    );
    assert_eq!(summary.stop_reason, StopReason::Fault);
    let servo: Vec<_> = history
        .snapshots
        .iter()
        .filter(|s| s.phase == Phase::Servo)
        .collect();
    assert_eq!(servo.len(), 5, "ticks 0..4, the last without physics");
    assert!(servo[4].event.is_some());
    // The ideal flange stops at once: no travel after the fault.
    let stop = summary.safe_stop.expect("a safe stop");
    assert_eq!(stop.flange_travel_m, 0.0);
    assert_eq!(stop.time_to_rest_s, Some(0.0));
}

#[test]
fn a_dropped_frame_holds_the_last_twist_and_reaches_no_controller() {
    let sim = kinematic(&["duration_s=3.0", "camera.drop_probability=0.4"]);
    let mut law = recording(&sim);
    let (_, history) = run_with_history(&sim, &mut law);
    let ticks = &history.snapshots;
    let dropped = ticks.iter().filter(|s| s.frame_dropped).count();
    assert!(dropped > 10, "{dropped} frames dropped of {}", ticks.len());
    assert_eq!(
        law.seen.len(),
        ticks.len() - dropped,
        "one call per delivered frame"
    );
    for pair in ticks.windows(2) {
        if pair[1].frame_dropped {
            assert_eq!(pair[1].twist, pair[0].twist, "tick {}", pair[1].tick);
            assert!(pair[1].capture_time_s.is_none());
        }
    }
}

#[test]
fn under_latency_the_controller_gets_the_frame_captured_latency_ticks_earlier_with_its_encoder_reading(
) {
    let latency = 2;
    // Halved gains: the sampled-loop check models the delay (see latency-drops).
    let sim = kinematic(&[
        "duration_s=2.0",
        "camera.latency_frames=2",
        "controller.k_v=0.15",
        "controller.k_w=0.15",
    ]);
    let mut law = recording(&sim);
    let (_, history) = run_with_history(&sim, &mut law);
    let ticks = &history.snapshots;
    for (k, (m, snapshot)) in law.seen.iter().zip(ticks).enumerate() {
        // Before the queue fills the first frame is repeated.
        let captured_at = k.saturating_sub(latency);
        let expected = captured_at as f64 * PERIOD;
        assert!(
            (m.time_s - expected).abs() < 1e-12,
            "tick {k}: {}",
            m.time_s
        );
        assert_eq!(snapshot.capture_time_s, Some(m.time_s));
        // R_0 read at the capture: the flange pose at the start of tick
        // `captured_at` is the pose the previous tick ended with.
        if captured_at > 0 {
            let at_capture = ticks[captured_at - 1].flange_pose.rotation;
            let angle =
                rotation_angle_between(&m.flange_rotation, &at_capture.to_rotation_matrix());
            assert!(
                angle < 1e-12,
                "tick {k}: R_0 is {angle} rad off the capture's"
            );
            if k > latency {
                let now = ticks[k - 1].flange_pose.rotation.to_rotation_matrix();
                assert!(
                    rotation_angle_between(&m.flange_rotation, &now) > 1e-9,
                    "tick {k}: R_0 must not be the delivery time's"
                );
            }
        }
    }
}

/// Adds a rotation about the optical axis that flips sign every frame.
struct Chattering {
    inner: Box<dyn Controller + Send>,
    amplitude_rad_s: f64,
    calls: u64,
}

impl Controller for Chattering {
    fn name(&self) -> &str {
        "chattering"
    }
    fn validate(&self) -> Result<Validation, ControlError> {
        self.inner.validate()
    }
    fn compute(&mut self, m: &Measurement) -> Result<EndEffectorTwist, ControlError> {
        let mut twist = self.inner.compute(m)?;
        self.calls += 1;
        let sign = if self.calls.is_multiple_of(2) {
            1.0
        } else {
            -1.0
        };
        // About the flange z axis, which is close to the optical axis here.
        twist.angular += m.flange_rotation * Vector3::z() * (sign * self.amplitude_rad_s);
        Ok(twist)
    }
}

#[test]
fn a_controller_that_chatters_beyond_the_tolerated_motion_does_not_converge() {
    // Chatter of 0.04 rad/s held over one period turns the camera by 0.073 deg,
    // one way then back; the law centres it on the goal, so the measured
    // rotation is about 0.037 deg in every frame, alternating in sign: the
    // window mean is about 0. paper-ideal states a noise-free camera, so the
    // scatter is motion, and the rule tolerates motion up to a tenth of its
    // tolerance.
    let chatter = |tolerance_deg: &str| {
        let sim = kinematic(&[
            "duration_s=60.0",
            &format!("stop.true_rotation_deg={tolerance_deg}"),
            "stop.true_translation=5e-3",
        ]);
        let mut law = Chattering {
            inner: sim.controller().unwrap(),
            amplitude_rad_s: 0.04,
            calls: 0,
        };
        sim.run(&mut law, &mut [], &StopFlag::new()).unwrap()
    };
    // At 0.1 deg the chatter is beyond the tolerated 0.01 deg: never still.
    let strict = chatter("0.1");
    assert_eq!(strict.stop_reason, StopReason::Timeout, "{strict:?}");
    // At 0.5 deg it is within the tolerated 0.05 deg: the same run converges.
    let lax = chatter("0.5");
    assert_eq!(lax.stop_reason, StopReason::Converged, "{lax:?}");
}

#[test]
fn a_users_own_controller_gets_no_robust_law_bookkeeping() {
    let sim = kinematic(&["duration_s=1.0"]);
    let mut law = recording(&sim);
    let (summary, _) = run_with_history(&sim, &mut law);
    assert!(summary.robust_law.is_none());
    let own = sim.run_default(&mut [], &StopFlag::new()).unwrap();
    assert!(own.robust_law.is_some());
}

/// Fails on its `fail_on`-th tick.
struct FailingObserver {
    ticks: u64,
    fail_on: u64,
}

impl Observer for FailingObserver {
    fn name(&self) -> &str {
        "failing"
    }
    fn on_tick(
        &mut self,
        _: &crate::observe::Snapshot,
    ) -> Result<(), crate::observe::ObserverError> {
        self.ticks += 1;
        if self.ticks == self.fail_on {
            return Err("disk full".into());
        }
        Ok(())
    }
}

#[test]
fn a_failing_observer_stops_the_run_at_its_tick_and_is_told_no_more() {
    let sim = kinematic(&["duration_s=5.0"]);
    let mut failing = FailingObserver {
        ticks: 0,
        fail_on: 3,
    };
    let mut history = History::default();
    let summary = {
        let mut observers: Vec<&mut dyn Observer> = vec![&mut failing, &mut history];
        sim.run_default(&mut observers, &StopFlag::new()).unwrap()
    };
    let fault = summary.fault.expect("an observer fault");
    assert_eq!(fault.kind, FaultKind::Observer);
    assert!(
        fault.detail.contains("failing: disk full"),
        "{}",
        fault.detail
    );
    // Tick 2 (the third) ended after its physics, at 3 T.
    assert!(
        (fault.time_s - 3.0 * PERIOD).abs() < 1e-12,
        "{}",
        fault.time_s
    );
    assert_eq!(failing.ticks, 3, "the failing observer is not called again");
    assert_eq!(history.snapshots.last().unwrap().tick, 2);
}

#[test]
fn a_link_touching_the_plate_ends_the_run_as_a_collision_at_the_end_of_the_first_period() {
    // A 3 m plate 1 cm above the floor: the arm's base stands through it.
    let sim = Simulation::load(
        "default",
        &[
            "target.size_m=3.0".into(),
            "target.position_m=[-0.55, -0.15, 0.01]".into(),
        ],
    )
    .unwrap();
    let summary = sim.run_default(&mut [], &StopFlag::new()).unwrap();
    assert_eq!(summary.stop_reason, StopReason::Fault, "{summary:#?}");
    let fault = summary.fault.expect("a fault");
    assert_eq!(fault.kind, FaultKind::Collision, "{fault:?}");
    assert!(fault.detail.contains("base_link"), "{}", fault.detail);
    assert!((fault.time_s - sim.config().camera_period_s()).abs() < 1e-12);
    // The default plate touches nothing.
    let clear = Simulation::load("default", &["duration_s=1.0".into()]).unwrap();
    let summary = clear.run_default(&mut [], &StopFlag::new()).unwrap();
    assert!(summary.fault.is_none(), "{summary:#?}");
}

#[test]
fn a_desired_camera_pose_without_a_seed_is_solved_from_the_middle_of_the_joint_limits() {
    let shipped = servo_scenario::shipped_text("default").expect("default is shipped");
    let text: String = shipped
        .lines()
        .filter(|line| !line.starts_with("ik_seed_rad"))
        .map(|line| format!("{line}\n"))
        .collect();
    assert!(
        !text.contains("ik_seed_rad"),
        "default's only seed is removed"
    );
    let dir = servo_scenario::shipped_dir().unwrap();
    let loaded = servo_scenario::from_toml_str(&text, "default without a seed", dir, &[])
        .expect("a camera placement needs no seed");
    let sim = Simulation::new(loaded).expect("the pose IK reaches default's desired pose");
    let config = sim.config();
    let servo_scenario::Placement::Camera { in_target, .. } = &config.desired else {
        panic!("default places the desired camera by pose")
    };
    let (desired, _) = sim.configurations();
    let (camera, _) = sim.poses_at(desired);
    let expected = config.target.pose * in_target;
    assert!(
        (camera.translation.vector - expected.translation.vector).norm() < 1e-9,
        "{camera:?} vs {expected:?}"
    );
    assert!(camera.rotation.angle_to(&expected.rotation) < 1e-9);
    for (joint, q) in sim.chain().chain.joints().iter().zip(desired) {
        assert!(joint.limits.contains(*q), "{} = {q}", joint.name);
    }
}

/// The snapshot carries what the world holds: every joint's transform is the
/// robot crate's for the measured chain (other joints at 0) and, between two
/// links the world simulates, their relative true pose; every limit margin is
/// the chain joint's distance to its nearer limit at the measured position.
#[test]
fn the_snapshot_carries_the_worlds_joint_transforms_and_limit_margins() {
    let sim = Simulation::load("default", &["duration_s=0.5".into()]).unwrap();
    let mut history = History::default();
    sim.run_default(&mut [&mut history], &StopFlag::new())
        .unwrap();
    let (robot, chain) = (sim.robot(), sim.chain());
    let limits: Vec<_> = chain.chain.joints().iter().map(|j| j.limits).collect();
    assert!(history.snapshots.len() > 10);
    for s in &history.snapshots {
        let positions = chain.robot_positions(robot, &s.q_measured);
        assert_eq!(s.joint_transforms, robot.joint_transforms(&positions));
        let world: std::collections::HashMap<usize, nalgebra::Isometry3<f64>> =
            s.link_poses.iter().copied().collect();
        let mut compared = 0;
        for (j, joint) in robot.joints.iter().enumerate() {
            let (Some(parent), Some(child)) = (world.get(&joint.parent), world.get(&joint.child))
            else {
                continue;
            };
            let truth = parent.inverse() * child;
            let carried = s.joint_transforms[j];
            let dt = (truth.translation.vector - carried.translation.vector).norm();
            let dr = truth.rotation.angle_to(&carried.rotation);
            assert!(dt < 1e-9 && dr < 1e-9, "{}: {dt} m, {dr} rad", joint.name);
            compared += 1;
        }
        assert!(compared >= chain.joints.len(), "{compared}");
        let margins: Vec<f64> = limits
            .iter()
            .zip(&s.q_measured)
            .map(|(l, &q)| (q - l.lower).min(l.upper - q))
            .collect();
        assert_eq!(s.limit_margins, margins);
    }
}

#[test]
fn the_truths_verdict_judges_the_final_window_and_never_reaches_the_loop() {
    let run = |overrides: &[&str]| {
        let sim = kinematic(overrides);
        let mut law = sim.controller().unwrap();
        run_with_history(&sim, law.as_mut())
    };
    let (loose, history) = run(&[]);
    assert_eq!(loose.stop_reason, StopReason::Converged, "{loose:?}");
    let check = loose.true_check;
    assert!(check.converged && !check.declared_but_wrong, "{check:?}");
    // Noise-free, the tracker's plane normal is the true one (a sign or frame
    // slip would show 180 deg or the plate's tilt).
    assert!(check.normal_error_deg.unwrap() < 1e-3, "{check:?}");
    // `within_since_s` is the first tick of the last stretch within tolerance.
    let since = check.within_since_s.expect("within at the stop");
    let servo: Vec<_> = history
        .snapshots
        .iter()
        .filter(|s| s.phase == Phase::Servo)
        .collect();
    let within = |s: &&&Snapshot| {
        s.true_error.translation_m <= check.translation_m
            && s.true_error.rotation_deg <= check.rotation_deg
    };
    let first = servo.iter().position(|s| s.time_s >= since).unwrap();
    assert_eq!(servo[first].time_s, since);
    assert!(servo[first..].iter().all(|s| within(&s)));
    assert!(first == 0 || !within(&&servo[first - 1]));

    // A tolerance nothing meets: the same run to the bit, now declared but wrong.
    let (strict, _) = run(&[
        "evaluation.true_translation_m=1e-12",
        "evaluation.true_rotation_deg=1e-12",
    ]);
    assert_eq!(strict.time_to_converge_s, loose.time_to_converge_s);
    assert_eq!(strict.final_error, loose.final_error);
    assert_eq!(strict.sim_time_s, loose.sim_time_s);
    let check = strict.true_check;
    assert!(!check.converged && check.declared_but_wrong, "{check:?}");
    assert_eq!(check.within_since_s, None);

    // Noisy, with a rotation tolerance the final jitter crosses (the last
    // tick's error): the stretch within starts again after each tick outside.
    let noisy = [
        "camera.noise_px=0.3",
        "vision.noise_px=0.3",
        "duration_s=20.0",
    ];
    let (_, history) = run(&noisy);
    let errors: Vec<f64> = history
        .snapshots
        .iter()
        .filter(|s| s.phase == Phase::Servo)
        .map(|s| s.true_error.rotation_deg)
        .collect();
    let tolerance = errors.last().unwrap() * (1.0 + 1e-9);
    let tolerance_key = format!("evaluation.true_rotation_deg={tolerance}");
    let (jittery, history) = run(&[
        noisy[0],
        noisy[1],
        noisy[2],
        "evaluation.true_translation_m=1.0",
        &tolerance_key,
    ]);
    let servo: Vec<&Snapshot> = history
        .snapshots
        .iter()
        .filter(|s| s.phase == Phase::Servo)
        .collect();
    let within = |s: &Snapshot| s.true_error.rotation_deg <= tolerance;
    let last_outside = servo
        .iter()
        .rposition(|s| !within(s))
        .expect("the jitter crosses it");
    assert!(
        servo[..last_outside].iter().any(|s| within(s)),
        "within before the last tick outside, so the stretch restarted"
    );
    assert_eq!(
        jittery.true_check.within_since_s,
        Some(servo[last_outside + 1].time_s)
    );
}

/// A sweep case (seed 7, case 98 of `mount=rotation(0,40)`) whose first frames
/// see the plate from 0.12 m off: the true branch's normal, known to about a
/// degree after one frame, costs pixels there, and a test that charged it for
/// them rejected it within six frames and confirmed the false branch (22.9 deg
/// off). Its normal's uncertainty integrated out, the true branch is kept: it
/// leads and is never revised away (it stays tentative: its evidence stays
/// under the bound that allows for the fits' own walk, measured 20 s in too).
#[test]
fn the_true_branch_is_not_rejected_for_the_pixels_its_normal_uncertainty_explains() {
    let sim = Simulation::load(
        "default",
        &[
            "duration_s=3.0",
            "seed=4417906534601709",
            "mount.axis=[-0.7693911670125829, -0.4841866469189914, -0.41665396082163886]",
            "mount.angle_deg=3.779561480893685",
            "initial.camera.axis=[0.48775563629418617, -0.11522171002360712, 0.8653429359522671]",
            "initial.camera.angle_deg=3.1557721489537283",
        ]
        .map(str::to_owned),
    )
    .unwrap();
    let summary = sim.run_default(&mut [], &StopFlag::new()).unwrap();
    assert_eq!(summary.vision.branch_revisions, 0, "{:?}", summary.vision);
    let normal_error = summary.true_check.normal_error_deg.unwrap();
    assert!(
        normal_error < 2.0,
        "the normal held is {normal_error} deg off"
    );
}

/// The torque interface refuses a prismatic chain joint before anything runs,
/// naming it (the robot crate's fixture `slider.urdf`, whose middle joint
/// slides); the velocity interface takes the same robot.
#[test]
fn the_torque_interface_refuses_a_prismatic_joint_by_name() {
    let slider = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../robot/tests/fixtures/slider.urdf"
    );
    let overrides = |mode: &str| {
        [
            format!("robot.file=\"{slider}\""),
            "robot.base_link=\"base\"".into(),
            "robot.tip_link=\"wrist\"".into(),
            "servo.stiffness_nm_per_rad=[2e5, 2e5, 2e5]".into(),
            "servo.damping_nms_per_rad=[2e3, 2e3, 2e3]".into(),
            "servo.max_acceleration_rad_s2=[5.0, 5.0, 5.0]".into(),
            "desired={joints_rad = [0.3, 0.1, -0.4]}".into(),
            "initial={joints_rad = [0.35, 0.12, -0.35]}".into(),
            format!("mode=\"{mode}\""),
        ]
    };
    let sim = Simulation::load("default", &overrides("torque")).unwrap();
    let err = sim
        .run_default(&mut [], &StopFlag::new())
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("mode") && err.contains("joint `slide` is prismatic"),
        "{err}"
    );
    let velocity = Simulation::load("default", &overrides("dynamic")).unwrap();
    if let Err(e) = velocity.run_default(&mut [], &StopFlag::new()) {
        assert!(!e.to_string().contains("prismatic"), "{e}");
    }
}
