//! Unit tests of the loop's stages: the convergence window's edges, fault
//! timing, the held twist on a dropped frame, which frame the controller gets
//! under latency, the pairing of the encoder rotation with its image, and the
//! convergence rule against a chattering controller.

use nalgebra::Vector3;
use servo_control::{ControlError, Controller, EndEffectorTwist, Measurement, Validation};
use servo_geometry::rotation_angle_between;
use servo_scenario::ConvergenceRule;

use super::{ConvergenceWindow, Simulation, StopFlag};
use crate::observe::{History, Observer, Phase, Snapshot};
use crate::summary::{FaultKind, StopReason};

const PERIOD: f64 = 0.032;

fn rule(hold_s: f64) -> ConvergenceRule {
    ConvergenceRule {
        mean_image_error: 1e-3,
        mean_rotation_rad: 1e-3,
        max_image_error: 1e-2,
        max_rotation_rad: 1e-2,
        hold_s,
    }
}

#[test]
fn the_window_is_full_once_its_frames_cover_hold_s_and_judges_only_a_fresh_frame() {
    let mut window = ConvergenceWindow::new(rule(1.0), PERIOD);
    let small = Vector3::new(1e-4, 0.0, 0.0);
    // Frames captured in the last hold_s: ages 0 .. 0.992 s, 32 frames; the
    // window covers hold_s once the oldest is hold_s - T old (k = 31).
    for k in 0..31 {
        window.push(k as f64 * PERIOD, &small, &small);
        assert!(
            !window.converged(k as f64 * PERIOD),
            "frame {k}: not full yet"
        );
    }
    window.push(31.0 * PERIOD, &small, &small);
    assert!(window.converged(31.0 * PERIOD));
    assert_eq!(window.len(), 32);
    // A verdict is given on the frame just delivered only.
    assert!(!window.converged(32.0 * PERIOD));
    // Old frames leave: the window stays 32 frames long.
    window.push(32.0 * PERIOD, &small, &small);
    assert_eq!(window.len(), 32);
    assert!(window.converged(32.0 * PERIOD));
}

#[test]
fn one_frame_above_the_maximum_or_a_mean_above_its_bound_is_not_converged() {
    let small = Vector3::new(1e-4, 0.0, 0.0);
    let fill = |window: &mut ConvergenceWindow, from: usize, to: usize, e: &Vector3<f64>| {
        for k in from..to {
            window.push(k as f64 * PERIOD, e, &small);
        }
    };
    // Zero-mean chatter of +-5e-3 stays under the 1e-2 maximum and converges;
    // +-2e-2 has the same zero mean but every frame is above it.
    let mut window = ConvergenceWindow::new(rule(1.0), PERIOD);
    for k in 0..32 {
        let sign = if k % 2 == 0 { 1.0 } else { -1.0 };
        window.push(
            k as f64 * PERIOD,
            &Vector3::new(5e-3 * sign, 0.0, 0.0),
            &small,
        );
    }
    assert!(window.converged(31.0 * PERIOD));
    let mut window = ConvergenceWindow::new(rule(1.0), PERIOD);
    for k in 0..32 {
        let sign = if k % 2 == 0 { 1.0 } else { -1.0 };
        window.push(
            k as f64 * PERIOD,
            &Vector3::new(2e-2 * sign, 0.0, 0.0),
            &small,
        );
    }
    assert!(
        !window.converged(31.0 * PERIOD),
        "chatter above the maximum"
    );
    // A single bad frame, then it ages out after hold_s.
    let mut window = ConvergenceWindow::new(rule(1.0), PERIOD);
    fill(&mut window, 0, 10, &small);
    fill(&mut window, 10, 11, &Vector3::new(2e-2, 0.0, 0.0));
    fill(&mut window, 11, 32, &small);
    assert!(!window.converged(31.0 * PERIOD));
    fill(&mut window, 32, 42, &small);
    assert!(
        !window.converged(41.0 * PERIOD),
        "frame 10 is 31 periods old"
    );
    fill(&mut window, 42, 43, &small);
    assert!(window.converged(42.0 * PERIOD), "frame 10 has left");
    // A biased mean under the maximum.
    let mut window = ConvergenceWindow::new(rule(1.0), PERIOD);
    fill(&mut window, 0, 32, &Vector3::new(2e-3, 0.0, 0.0));
    assert!(!window.converged(31.0 * PERIOD), "mean 2e-3 above 1e-3");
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
fn a_controller_that_chatters_with_zero_mean_above_the_maxima_does_not_converge() {
    // Chatter of 0.04 rad/s held over one period turns the camera by 0.073 deg,
    // one way then back; the law centres it on the goal, so the measured
    // rotation is about 0.037 deg in every frame, alternating in sign: the
    // window mean is about 0, under a 0.01 deg bound on the mean, and every
    // frame is above a 0.02 deg per-frame bound.
    let chatter = |sets: &[&str]| {
        let mut all = vec![
            "duration_s=60.0",
            "stop.image_error=5e-3",
            "stop.rotation_deg=0.01",
        ];
        all.extend_from_slice(sets);
        let sim = kinematic(&all);
        let mut law = Chattering {
            inner: sim.controller().unwrap(),
            amplitude_rad_s: 0.04,
            calls: 0,
        };
        sim.run(&mut law, &mut [], &StopFlag::new()).unwrap()
    };
    let strict = chatter(&["stop.image_error_max=5e-3", "stop.rotation_deg_max=0.02"]);
    assert_eq!(strict.stop_reason, StopReason::Timeout, "{strict:?}");
    // The same run judged on the mean alone (maxima far above the chatter) converges:
    // the maxima are what refuse it.
    let lax = chatter(&["stop.image_error_max=1.0", "stop.rotation_deg_max=10.0"]);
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
}
