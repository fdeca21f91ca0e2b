//! The stepping API: a run stepped from outside equals the run the loop
//! drives, and the calls refuse to go out of order.

use servo_control::{Controller, EndEffectorTwist};

use super::{Command, StepError, Stepper, Verdict};
use super::{Simulation, StopFlag};
use crate::observe::{History, Observer, Phase, Snapshot};
use crate::summary::{FaultKind, RunSummary, StopReason};
use crate::test_support::{load, without_timing};

/// Steps `sim` to its stop, the twist of each measured frame computed by
/// `law` outside the stepper, as a Python or learning caller would.
fn step_from_outside(
    sim: &Simulation,
    law: &mut dyn Controller,
    observers: Vec<Box<dyn Observer + '_>>,
) -> (RunSummary, Vec<Snapshot>) {
    let mut stepper = sim
        .stepper(law.name(), observers, &StopFlag::new())
        .unwrap();
    let mut returned = Vec::new();
    loop {
        let command = match stepper.perceive().unwrap().measurement {
            Some(measurement) => match law.compute(measurement) {
                Ok(twist) => Command::Twist(twist),
                Err(error) => Command::Refused(error),
            },
            None => Command::Hold,
        };
        let tick = stepper.act(command).unwrap();
        returned.push(tick.snapshot.clone());
        if tick.verdict.is_stopped() {
            break;
        }
    }
    (stepper.finish().unwrap(), returned)
}

fn assert_stepped_run_equals_the_driven_one(scenario: &str, overrides: &[&str]) {
    let sim = load(scenario, overrides);
    let mut driven_history = History::default();
    let driven = {
        let mut law = sim.controller().unwrap();
        let mut observers: Vec<&mut dyn Observer> = vec![&mut driven_history];
        sim.run(&mut *law, &mut observers, &StopFlag::new())
            .unwrap()
    };
    let mut stepped_history = History::default();
    let (stepped, returned) = {
        let mut law = sim.controller().unwrap();
        step_from_outside(&sim, &mut *law, vec![Box::new(&mut stepped_history)])
    };
    assert_eq!(
        without_timing(&stepped),
        without_timing(&driven),
        "{scenario}"
    );
    assert_eq!(
        stepped_history.snapshots, driven_history.snapshots,
        "{scenario}: the observers saw the same ticks"
    );
    let servo: Vec<&Snapshot> = driven_history
        .snapshots
        .iter()
        .filter(|s| s.phase == Phase::Servo)
        .collect();
    assert_eq!(returned.len(), servo.len(), "{scenario}: one tick per act");
    assert!(
        returned.iter().zip(servo).all(|(a, b)| a == b),
        "{scenario}: act returns the tick's snapshot"
    );
}

#[test]
fn a_run_stepped_from_outside_reaches_the_summary_of_the_driven_run() {
    // The arm with its servos, converging.
    assert_stepped_run_equals_the_driven_one("default", &[]);
    // Dropped frames (held twists) and latency.
    assert_stepped_run_equals_the_driven_one("latency-drops", &["duration_s=8.0"]);
    // A fault (the target leaves the image) and the safe stop after it.
    assert_stepped_run_equals_the_driven_one("target-lost", &[]);
}

#[test]
fn a_rendered_run_stepped_from_outside_shows_the_image_and_equals_the_driven_run() {
    assert_stepped_run_equals_the_driven_one("rendered", &["duration_s=1.0"]);
    let sim = load("rendered", &["duration_s=1.0"]);
    let mut stepper = sim.stepper("none", Vec::new(), &StopFlag::new()).unwrap();
    let observation = stepper.perceive().unwrap();
    let image = observation.image.expect("the rendered camera's frame");
    let camera = &sim.config().camera;
    assert_eq!(
        (image.width, image.height),
        (camera.width_px as usize, camera.height_px as usize)
    );
}

#[test]
fn the_stepper_refuses_calls_out_of_order() {
    let sim = load("paper-ideal", &["duration_s=1.0"]);
    let mut stepper = sim
        .stepper("outside", Vec::new(), &StopFlag::new())
        .unwrap();
    assert_eq!(
        stepper.act(Command::Hold).unwrap_err(),
        StepError::NotPerceived
    );
    // Perceiving twice shows the same frame: no second capture.
    let first = stepper.perceive().unwrap().measurement.cloned();
    let again = stepper.perceive().unwrap().measurement.cloned();
    assert!(first.is_some());
    assert_eq!(first, again);
    assert_eq!(stepper.perceive().unwrap().tick, 0);
    stepper.act(Command::Hold).unwrap();
    assert_eq!(stepper.perceive().unwrap().tick, 1);
    assert_eq!(
        stepper
            .act(Command::Failed("exception in the caller".into()))
            .unwrap()
            .verdict
            .clone(),
        *stepper.verdict()
    );
    assert!(stepper.verdict().is_stopped());
    assert_eq!(stepper.perceive().unwrap_err(), StepError::Stopped);
    assert_eq!(stepper.act(Command::Hold).unwrap_err(), StepError::Stopped);
}

#[test]
fn a_callers_failure_is_a_controller_fault_with_its_detail_then_the_safe_stop() {
    // At the velocity interface and at the torque interface, whose safe stop
    // hands the arm back to the servos' position hold.
    for mode in ["dynamic", "torque"] {
        callers_failure_then_safe_stop(&load(
            "default",
            &["duration_s=5.0", &format!("mode=\"{mode}\"")],
        ));
    }
}

fn callers_failure_then_safe_stop(sim: &Simulation) {
    let mut history = History::default();
    let mut stepper = sim
        .stepper("python", vec![Box::new(&mut history)], &StopFlag::new())
        .unwrap();
    for _ in 0..3 {
        stepper.perceive().unwrap();
        stepper
            .act(Command::Twist(EndEffectorTwist {
                linear: nalgebra::Vector3::new(0.02, 0.0, 0.0),
                angular: nalgebra::Vector3::zeros(),
            }))
            .unwrap();
    }
    stepper.perceive().unwrap();
    let tick = stepper
        .act(Command::Failed(
            "ZeroDivisionError: division by zero".into(),
        ))
        .unwrap();
    let Verdict::Stopped(StopReason::Fault, Some(fault)) = tick.verdict.clone() else {
        panic!("{:?}", tick.verdict)
    };
    assert_eq!(fault.kind, FaultKind::Controller);
    assert_eq!(
        fault.detail,
        "controller `python`: ZeroDivisionError: division by zero"
    );
    let summary = stepper.finish().unwrap();
    assert_eq!(summary.controller, "python");
    assert_eq!(summary.fault, Some(fault));
    let safe_stop = summary
        .safe_stop
        .expect("a fault is followed by the safe stop");
    assert!(
        safe_stop.time_to_rest_s.is_some(),
        "the arm moving at 2 cm/s comes to rest: {safe_stop:?}"
    );
    // The promise itself, not the constant that implements it: the safe stop's
    // last snapshot has every encoder speed under 1e-3 rad/s.
    let last = history.snapshots.last().expect("snapshots");
    assert_eq!(last.phase, Phase::SafeStop);
    let fastest = last
        .qdot_measured
        .iter()
        .fold(0.0f64, |m, v| m.max(v.abs()));
    assert!(fastest < 1e-3, "still moving at {fastest} rad/s");
}

#[test]
fn a_non_finite_twist_is_a_controller_fault() {
    let sim = load("paper-ideal", &["duration_s=1.0"]);
    let mut stepper = sim
        .stepper("outside", Vec::new(), &StopFlag::new())
        .unwrap();
    stepper.perceive().unwrap();
    let tick = stepper
        .act(Command::Twist(EndEffectorTwist {
            linear: nalgebra::Vector3::new(f64::NAN, 0.0, 0.0),
            angular: nalgebra::Vector3::zeros(),
        }))
        .unwrap();
    let Verdict::Stopped(StopReason::Fault, Some(fault)) = tick.verdict else {
        panic!("{:?}", tick.verdict)
    };
    assert_eq!(fault.kind, FaultKind::Controller);
    assert!(fault.detail.contains("non-finite"), "{}", fault.detail);
}

#[test]
fn finishing_a_running_stepper_stops_it_as_interrupted_without_further_physics() {
    let sim = load("paper-ideal", &["duration_s=1.0"]);
    let mut stepper: Stepper<'_> = sim
        .stepper("outside", Vec::new(), &StopFlag::new())
        .unwrap();
    stepper.perceive().unwrap();
    let time = stepper.act(Command::Hold).unwrap().snapshot.time_s;
    let summary = stepper.finish().unwrap();
    assert_eq!(summary.stop_reason, StopReason::Interrupted);
    assert_eq!(summary.sim_time_s, time);
    assert!(summary.fault.is_none() && summary.safe_stop.is_none());
}
