//! `servo run` and `servo scenario`: bad input (exit 2, named key, JSON error
//! object with `--json`), `--out`, determinism, and the library API used the
//! way a user's own test would use it.

use std::f64::consts::PI;

use serde_json::Value;

use crate::servo;

#[path = "../../examples/own_controller.rs"]
#[allow(dead_code)] // the example's `main` is not called from here
mod own_controller;

fn stderr(o: &std::process::Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// Exit 2 with a message on stderr naming every one of `names`.
fn assert_bad_input(o: &std::process::Output, names: &[&str]) {
    assert_eq!(o.status.code(), Some(2), "{}", stderr(o));
    let message = stderr(o);
    for name in names {
        assert!(message.contains(name), "`{name}` not in: {message}");
    }
}

/// A scenario file in the test's own temporary directory, `text` with the
/// shipped scenarios' relative robot path made absolute.
fn scenario_file(test: &str, text: &str) -> std::path::PathBuf {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let robot = root.join("urdf/servo_arm.urdf");
    let dir = std::env::temp_dir().join(format!("servo-e2e-{test}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("a temporary directory");
    let path = dir.join(format!("{test}.toml"));
    let text = text.replace("../../urdf/servo_arm.urdf", &robot.display().to_string());
    std::fs::write(&path, text).expect("write scenario");
    path
}

#[test]
fn unknown_key_is_bad_input_with_a_json_error_object() {
    let o = servo(&["run", "default", "--set", "camera.fps=30", "--json"]);
    assert_bad_input(&o, &["camera.fps", "unknown field"]);
    let object: Value = serde_json::from_slice(&o.stdout).expect("one JSON object on stdout");
    assert_eq!(object["schema"], "servo.error/1");
    assert!(object["error"].as_str().unwrap().contains("fps"));

    let o = servo(&[
        "scenario",
        "check",
        "default",
        "--set",
        "physics.solver_iterations=0",
    ]);
    assert_bad_input(&o, &["physics.solver_iterations", "1 ..= 16"]);

    let o = servo(&["run", "no-such-scenario"]);
    assert_bad_input(&o, &["no-such-scenario", "default"]);
}

#[test]
fn missing_tip_link_is_bad_input_naming_the_link() {
    let o = servo(&[
        "scenario",
        "check",
        "default",
        "--set",
        "robot.tip_link=\"tool0\"",
    ]);
    assert_bad_input(&o, &["tool0"]);
    // One error text per error: the cause is not repeated after its own quote.
    let message = stderr(&o);
    assert_eq!(message.matches("is not defined").count(), 1, "{message}");
}

#[test]
fn gains_refused_by_the_validator_are_bad_input() {
    // k_n1 below 1 / (4 cos^2(45 deg) k_w) = 1.67 at k_w = 0.3.
    let o = servo(&["run", "default", "--set", "controller.k_n1=1.0", "--json"]);
    assert_bad_input(&o, &["k_n1"]);
    // At 30 Hz the mount-80 gains break the sampled-loop condition.
    let o = servo(&[
        "scenario",
        "check",
        "mount-80",
        "--set",
        "camera.rate_hz=31.25",
    ]);
    assert_bad_input(&o, &["sampled loop"]);
}

#[test]
fn a_laws_warnings_reach_run_and_check() {
    // k_n1 = 1.8 is within 10% of its minimum 1/(4 cos^2(45 deg) 0.3) = 1.67.
    let set = ["--set", "controller.k_n1=1.8", "--set", "duration_s=0.5"];
    let mut args = vec!["run", "default", "--json"];
    args.extend_from_slice(&set);
    let o = servo(&args);
    let summary: Value = serde_json::from_slice(&o.stdout).unwrap();
    let warnings = summary["warnings"].as_array().unwrap();
    assert_eq!(warnings.len(), 1, "{summary:#}");
    assert!(
        warnings[0].as_str().unwrap().contains("k_n1 = 1.8"),
        "{warnings:?}"
    );
    let mut args = vec!["run", "default"];
    args.extend_from_slice(&set);
    let human = String::from_utf8(servo(&args).stdout).unwrap();
    assert!(
        human.contains("warning: controller (robust): k_n1"),
        "{human}"
    );
    let mut args = vec!["scenario", "check", "default"];
    args.extend_from_slice(&set);
    let o = servo(&args);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let checked = String::from_utf8(o.stdout).unwrap();
    assert!(
        checked.contains("warning: controller (robust): k_n1"),
        "{checked}"
    );
}

#[test]
fn a_violated_assumption_is_no_reason_to_refuse_a_scenario() {
    // The true mount (70 deg) is beyond the law's bound (45 deg): check and run
    // accept it alike (the run itself is in the scenarios test); no error names it.
    let check = |sets: &[&str]| {
        let mut args = vec![
            "scenario",
            "check",
            "default",
            "--set",
            "mount.angle_deg=70.0",
        ];
        for set in sets {
            args.extend(["--set", set]);
        }
        servo(&args)
    };
    let o = check(&[]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    // A refusal quotes the user's bound, never the true mount.
    let o = check(&["controller.k_n1=1.0"]);
    assert_bad_input(&o, &["k_n1 = 1", "theta_0_max = 45.000 deg"]);
    assert!(!stderr(&o).contains("70"), "{}", stderr(&o));
}

#[test]
fn unreachable_desired_pose_is_bad_input() {
    let o = servo(&[
        "scenario",
        "check",
        "default",
        "--set",
        "desired.camera.position_m=[0.0, 0.0, 3.0]",
    ]);
    assert_bad_input(&o, &["desired.camera", "unreachable"]);
}

#[test]
fn scenario_print_round_trips_through_check() {
    let o = servo(&["scenario", "print", "large-rotation"]);
    assert_eq!(o.status.code(), Some(0));
    let printed = String::from_utf8(o.stdout).unwrap();
    assert!(printed.contains("angle_deg = 120.0"), "{printed}");
    // The printed scenario is complete: a file of it checks again (robot path made absolute).
    let path = scenario_file("print-round-trip", &printed);
    let o = servo(&["scenario", "check", path.to_str().unwrap()]);
    let _ = std::fs::remove_dir_all(path.parent().unwrap());
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
}

#[test]
fn same_scenario_and_seed_give_identical_summaries_and_out_writes_both_files() {
    // Noise, drops and latency all draw from the seeded stream; 6 s of servoing.
    let dir = std::env::temp_dir().join(format!("servo-e2e-out-{}", std::process::id()));
    let args = [
        "run",
        "latency-drops",
        "--set",
        "duration_s=6.0",
        "--json",
        "--out",
        dir.to_str().unwrap(),
    ];
    let first = servo(&args);
    let second = servo(&["run", "latency-drops", "--set", "duration_s=6.0", "--json"]);
    assert_eq!(
        first.status.code(),
        Some(1),
        "a 6 s run times out: {}",
        stderr(&first)
    );
    let a: Value = serde_json::from_slice(&first.stdout).unwrap();
    let b: Value = serde_json::from_slice(&second.stdout).unwrap();
    assert_eq!(a["stop_reason"], "timeout");
    assert_eq!(
        crate::without_wall_clock(a.clone()),
        crate::without_wall_clock(b)
    );

    let written: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    assert_eq!(written, a);
    let csv = std::fs::read_to_string(dir.join("trajectory.csv")).unwrap();
    let header = csv.lines().next().unwrap();
    for column in [
        "time_s",
        "true_translation_m",
        "e_v_x",
        "qdot_cmd_0_rad_s",
        "q_5_rad",
        "qdot_5_rad_s",
        "w_z_rad_s",
    ] {
        assert!(
            header.split(',').any(|h| h == column),
            "{column} missing from {header}"
        );
    }
    // One row per camera frame: 6 s at 31.25 Hz is 188 ticks (0 ..= 187.5 rounded up).
    assert_eq!(csv.lines().count() - 1, 189);
    // The robust law's true V(t) and its envelope: equal at the first tick
    // (the envelope starts at V(0)), the envelope never rising after it.
    let names: Vec<&str> = header.split(',').collect();
    let at = |name: &str| names.iter().position(|h| *h == name).unwrap();
    let (v, envelope) = (at("lyapunov"), at("lyapunov_envelope"));
    let rows: Vec<(f64, f64)> = csv
        .lines()
        .skip(1)
        .map(|l| {
            let row: Vec<&str> = l.split(',').collect();
            (row[v].parse().unwrap(), row[envelope].parse().unwrap())
        })
        .collect();
    assert_eq!(rows[0].0, rows[0].1, "{:?}", rows[0]);
    assert!(rows[0].0 > 0.0);
    assert!(rows.windows(2).all(|w| w[1].1 <= w[0].1), "{rows:?}");
    let _ = std::fs::remove_dir_all(&dir);

    // The schema `servo.run/8`: exactly these keys, in this order on stdout.
    let expected = [
        "schema",
        "scenario",
        "controller",
        "seed",
        "overrides",
        "warnings",
        "stop_reason",
        "converged",
        "time_to_converge_s",
        "final_error",
        "final_error_window",
        "true_check",
        "convergence_rule",
        "fault",
        "safe_stop",
        "sim_time_s",
        "teach_wall_time_s",
        "wall_time_s",
        "real_time_factor",
        "max_joint_speed_ratio",
        "min_limit_margin_rad",
        "max_torque_ratio",
        "actuation",
        "vision",
        "robust_law",
        "recording",
    ];
    let mut keys: Vec<&str> = a.as_object().unwrap().keys().map(String::as_str).collect();
    let mut sorted = expected.to_vec();
    keys.sort_unstable();
    sorted.sort_unstable();
    assert_eq!(keys, sorted);
    let text = String::from_utf8_lossy(&first.stdout);
    let positions: Vec<usize> = expected
        .iter()
        .map(|k| {
            text.find(&format!("\n  \"{k}\":"))
                .unwrap_or_else(|| panic!("top-level {k} missing"))
        })
        .collect();
    assert!(
        positions.windows(2).all(|w| w[0] < w[1]),
        "keys out of order: {text}"
    );
    assert_eq!(a["schema"], "servo.run/8");
    assert_eq!(a["overrides"]["duration_s"], 6.0);
}

#[test]
fn a_users_own_controller_runs_through_the_library() {
    let simulation =
        servo_sim::Simulation::load("default", &["camera.noise_px=0.0".to_owned()]).unwrap();
    let mut law = own_controller::ProportionalPbvs { gain: 0.4 };
    let mut history = servo_sim::observe::History::default();
    let summary = simulation
        .run(&mut law, &mut [&mut history], &servo_sim::StopFlag::new())
        .unwrap();
    assert_eq!(summary.controller, "proportional-pbvs");
    assert_eq!(
        summary.stop_reason,
        servo_sim::StopReason::Converged,
        "{}",
        summary.to_json()
    );
    assert!(
        summary.final_error.translation_m < 1e-3,
        "{}",
        summary.to_json()
    );
    // The observer saw every tick, and the last one carries the stop event.
    let last = history.snapshots.last().unwrap();
    assert!(last.event.is_some());
    assert_eq!(last.true_error, summary.final_error);

    // A law whose own validation fails is refused before the run.
    let mut bad = own_controller::ProportionalPbvs { gain: -1.0 };
    assert!(simulation
        .run(&mut bad, &mut [], &servo_sim::StopFlag::new())
        .is_err());
}

/// A law that accepts its configuration but fails on the `n`-th frame.
struct FailsOnFrame {
    inner: own_controller::ProportionalPbvs,
    frames_left: u32,
    non_finite: bool,
}

impl servo_control::Controller for FailsOnFrame {
    fn name(&self) -> &str {
        "fails-on-frame"
    }
    fn validate(&self) -> Result<servo_control::Validation, servo_control::ControlError> {
        self.inner.validate()
    }
    fn compute(
        &mut self,
        m: &servo_control::Measurement,
    ) -> Result<servo_control::EndEffectorTwist, servo_control::ControlError> {
        if self.frames_left > 0 {
            self.frames_left -= 1;
            return self.inner.compute(m);
        }
        if self.non_finite {
            let mut twist = self.inner.compute(m)?;
            twist.linear.x = f64::NAN;
            Ok(twist)
        } else {
            Err(servo_control::ControlError::InvalidParameter {
                name: "gain",
                value: f64::INFINITY,
                requirement: "finite (this law fails on purpose)".into(),
            })
        }
    }
}

#[test]
fn a_controller_failing_at_run_time_is_a_controller_fault_with_a_safe_stop() {
    let simulation = servo_sim::Simulation::load("default", &[]).unwrap();
    for non_finite in [false, true] {
        let mut law = FailsOnFrame {
            inner: own_controller::ProportionalPbvs { gain: 0.4 },
            frames_left: 30,
            non_finite,
        };
        let summary = simulation
            .run(&mut law, &mut [], &servo_sim::StopFlag::new())
            .unwrap();
        let json: Value = serde_json::from_str(&summary.to_json()).unwrap();
        assert_eq!(json["stop_reason"], "fault", "{json}");
        assert_eq!(json["fault"]["kind"], "controller", "{json}");
        // Frame 30 (every frame is delivered in `default`) of a 31.25 Hz camera.
        let time = json["fault"]["time_s"].as_f64().unwrap();
        assert!((time - 30.0 / 31.25).abs() < 1e-9, "{json}");
        let detail = json["fault"]["detail"].as_str().unwrap();
        let expected = if non_finite {
            "non-finite"
        } else {
            "fails-on-frame"
        };
        assert!(detail.contains(expected), "{detail}");
        // The safe stop is simulated: the servos hold the measured q and the arm
        // comes to rest (every |qdot| < 1e-3 rad/s) well inside the 2 s allowed
        // (servo time constant D/K = 10 ms). It was moving at the fault, never
        // faster than during the run, and the flange travels at most what that
        // speed over the time to rest gives on a 1 m reach, summed over 6 joints.
        let stop = &json["safe_stop"];
        let rest = stop["time_to_rest_s"]
            .as_f64()
            .unwrap_or_else(|| panic!("not at rest: {json}"));
        assert!(rest > 0.0 && rest < 0.1, "{stop}");
        let peak = stop["peak_joint_speed_rad_s"].as_f64().unwrap();
        let run_peak = json["max_joint_speed_ratio"]["measured"].as_f64().unwrap() * PI;
        assert!(
            peak > 1e-3 && peak <= run_peak,
            "{stop}, run peak {run_peak} rad/s"
        );
        let travel = stop["flange_travel_m"].as_f64().unwrap();
        assert!(travel > 0.0 && travel <= 6.0 * peak * rest * 1.0, "{stop}");
        // The final error is the one at the fault, before the safe stop moved the arm.
        assert!(json["final_error"]["translation_m"].as_f64().unwrap() > 0.0);
    }
}

/// Rounded pixels (`camera.quantize`) bias a still camera's estimate, and no
/// window averages the bias away: `default` with them is never declared
/// converged, and when the user states the rounding
/// (`vision.quantization_px = 1`) the summary says the stated measurement
/// resolves no better than about 1 deg, ten times the tolerance.
#[test]
fn quantized_pixels_are_not_declared_converged_and_the_summary_says_what_is_resolvable() {
    let run = |extra: &[&str]| -> Value {
        let mut args = vec!["run", "default", "--json", "--set", "camera.quantize=true"];
        args.extend_from_slice(extra);
        let out = servo(&args);
        assert_eq!(
            out.status.code(),
            Some(1),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        serde_json::from_slice(&out.stdout).unwrap()
    };
    let unstated = run(&[]);
    let stated = run(&["--set", "vision.quantization_px=1.0"]);
    for s in [&unstated, &stated] {
        assert_eq!(s["stop_reason"], "timeout", "{s:#}");
        assert_eq!(s["true_check"]["declared_but_wrong"], false);
    }
    let resolved = stated["convergence_rule"]["resolved_rotation_deg"]
        .as_f64()
        .unwrap();
    let asked = stated["convergence_rule"]["true_rotation_deg"]
        .as_f64()
        .unwrap();
    assert!(
        resolved > 5.0 * asked,
        "resolved {resolved} deg, asked {asked}"
    );
    let unstated_resolved = unstated["convergence_rule"]["resolved_rotation_deg"]
        .as_f64()
        .unwrap();
    assert!(unstated_resolved < asked, "{unstated_resolved}");
}
