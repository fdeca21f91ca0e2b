//! The shipped scenarios reach the outcomes the README's scenario table prints
//! (each figure to within 10%), run as a user runs them (`servo run NAME
//! --json`). All runs go in parallel threads from one test: together they take
//! about 20 s of wall time on 2 cores, mount-80 (205 s simulated at a 250 Hz
//! camera) being the longest.

use std::thread;

use serde_json::Value;

use crate::servo;

struct Run {
    label: &'static str,
    exit: Option<i32>,
    summary: Value,
    csv: Option<String>,
}

fn run(label: &'static str, args: Vec<String>, with_csv: bool) -> Run {
    let dir = std::env::temp_dir().join(format!("servo-e2e-{label}-{}", std::process::id()));
    let mut args = args;
    if with_csv {
        args.push("--out".into());
        args.push(dir.display().to_string());
    }
    let refs: Vec<&str> = args.iter().map(String::as_str).collect();
    let output = servo(&refs);
    let stdout = String::from_utf8_lossy(&output.stdout);
    let summary: Value = serde_json::from_str(&stdout).unwrap_or_else(|e| {
        panic!(
            "{label}: stdout is not one JSON object ({e}): {stdout}\nstderr: {}",
            String::from_utf8_lossy(&output.stderr)
        )
    });
    let csv = with_csv
        .then(|| std::fs::read_to_string(dir.join("trajectory.csv")).expect("trajectory.csv"));
    let _ = std::fs::remove_dir_all(&dir);
    Run {
        label,
        exit: output.status.code(),
        summary,
        csv,
    }
}

fn args(name: &str, sets: &[&str]) -> Vec<String> {
    let mut v = vec!["run".to_owned(), name.to_owned(), "--json".to_owned()];
    for s in sets {
        v.push("--set".into());
        v.push((*s).into());
    }
    v
}

fn f(v: &Value, path: &[&str]) -> f64 {
    let mut x = v;
    for p in path {
        x = &x[*p];
    }
    x.as_f64()
        .unwrap_or_else(|| panic!("{path:?} is not a number in {v}"))
}

/// A figure of the README's scenario table, asserted to within 10%.
fn assert_near(label: &str, what: &str, measured: f64, printed: f64) {
    assert!(
        (measured - printed).abs() <= 0.1 * printed.abs(),
        "{label}: {what} = {measured}, the README prints {printed} (10% allowed)"
    );
}

/// Converged, with the README's mean window errors (and time, when it prints one).
fn assert_converged(r: &Run, window_m: f64, window_deg: f64, time_s: Option<f64>) {
    let s = &r.summary;
    assert_eq!(s["stop_reason"], "converged", "{}: {s:#}", r.label);
    assert_eq!(s["converged"], true, "{}", r.label);
    assert_eq!(r.exit, Some(0), "{}", r.label);
    let window = |key: &str| f(s, &["final_error_window", key]);
    assert_near(
        r.label,
        "window translation (m)",
        window("translation_m"),
        window_m,
    );
    assert_near(
        r.label,
        "window rotation (deg)",
        window("rotation_deg"),
        window_deg,
    );
    if let Some(t) = time_s {
        assert_near(
            r.label,
            "time to converge (s)",
            f(s, &["time_to_converge_s"]),
            t,
        );
    }
}

/// Converged, with mean window errors at most these (the bounds, not a README figure).
fn assert_converged_within(r: &Run, max_m: f64, max_deg: f64) {
    let s = &r.summary;
    assert_eq!(s["stop_reason"], "converged", "{}: {s:#}", r.label);
    let (m, deg) = (
        f(s, &["final_error_window", "translation_m"]),
        f(s, &["final_error_window", "rotation_deg"]),
    );
    assert!(
        m <= max_m && deg <= max_deg,
        "{}: {m} m, {deg} deg",
        r.label
    );
}

/// `default`'s stop keys and noise statement, for a run of another scenario
/// judged as `default` is.
const DEFAULT_STOP: [&str; 3] = [
    "stop.true_rotation_deg=0.1",
    "stop.true_translation=2.2e-3",
    "vision.noise_px=0.3",
];

#[test]
fn shipped_scenarios_reach_the_outcomes_the_readme_prints() {
    // Noise off by --set, told to vision, and the tolerance tightened to what
    // a noise-free camera resolves (as in the noise-free shipped scenarios).
    let noise_free_default = [
        "camera.noise_px=0.0",
        "vision.noise_px=1e-9",
        "stop.true_rotation_deg=0.002",
        "stop.true_translation=1e-5",
    ];
    let mut noisy_large_rotation = vec!["camera.noise_px=0.3"];
    noisy_large_rotation.extend_from_slice(&DEFAULT_STOP);
    let jobs: Vec<(&'static str, Vec<String>, bool)> = vec![
        ("default", args("default", &[]), false),
        (
            "default-noise-free",
            args("default", &noise_free_default),
            false,
        ),
        ("paper-ideal", args("paper-ideal", &[]), false),
        ("large-rotation", args("large-rotation", &[]), false),
        (
            "large-rotation-noisy",
            args("large-rotation", &noisy_large_rotation),
            false,
        ),
        ("near-singularity", args("near-singularity", &[]), true),
        ("mount-80", args("mount-80", &[]), false),
        ("latency-drops", args("latency-drops", &[]), false),
        ("certified", args("certified", &[]), false),
        ("target-lost", args("target-lost", &[]), false),
        ("torque-computed", args("torque-computed", &[]), false),
        (
            "torque-backstepping",
            args("torque-backstepping", &[]),
            false,
        ),
        (
            "torque-backstepping-noise-free",
            args("torque-backstepping", &noise_free_default),
            false,
        ),
        (
            "torque-inertia-error",
            args("torque-inertia-error", &[]),
            false,
        ),
        ("torque-payload", args("torque-payload", &[]), false),
        (
            "default-outliers",
            args("default", &["camera.outlier_probability=0.05"]),
            false,
        ),
        (
            "default-mount-70",
            args("default", &["mount.angle_deg=70.0"]),
            false,
        ),
    ];
    let handles: Vec<_> = jobs
        .into_iter()
        .map(|(label, a, csv)| thread::spawn(move || run(label, a, csv)))
        .collect();
    let runs: Vec<Run> = handles
        .into_iter()
        .map(|h| h.join().expect("a run thread"))
        .collect();
    let get = |label: &str| runs.iter().find(|r| r.label == label).expect("ran");

    // The README's scenario table, figure by figure.
    assert_converged(get("default"), 0.453e-3, 0.0552, Some(40.74));
    assert_converged(get("default-noise-free"), 3.37e-6, 0.00055, None);
    assert_converged(get("paper-ideal"), 3.47e-11, 7.0e-9, None);
    assert_converged(get("large-rotation"), 2.67e-6, 0.00082, None);
    assert_converged(get("mount-80"), 9.6e-6, 0.00255, Some(257.8));
    assert_converged(get("latency-drops"), 0.165e-3, 0.0283, Some(60.93));
    // Certified with the servos in the check: slow gains, started softly, and
    // the certificate's premises hold in the run: the IK never scales the
    // joint speeds, and the servos' acceleration limit cuts 1 of 68 080
    // steps (24 without the soft start, tried on three seeds); V stays
    // under its envelope timed by the loop (the dead time and the soft
    // start's ramp: `servo_control::LoopTiming`) at every tick, the ratio 1
    // at the first; against Theorem 1's untimed `V(0) e^(-lambda_0 t)` it
    // was 1.0095.
    let certified = get("certified");
    assert_converged(certified, 0.174e-3, 0.0282, Some(136.16));
    let summary = &certified.summary;
    assert_eq!(summary["true_check"]["converged"], true, "{summary:#}");
    let servos = summary["robust_law"]["certificate"]["servos"]
        .as_str()
        .unwrap();
    assert!(servos.starts_with("heuristic ("), "{servos}");
    assert!(servos.contains("soft start over 40 frames"), "{servos}");
    assert_eq!(summary["actuation"]["ik_scaled_ticks"], 0, "{summary:#}");
    assert!(
        f(summary, &["actuation", "rate_limited_steps"]) <= 5.0,
        "{summary:#}"
    );
    assert!(f(summary, &["actuation", "servo_steps"]) > 60_000.0);
    assert!(
        f(
            summary,
            &["robust_law", "envelope", "worst_ratio_above_floor"]
        ) <= 1.0,
        "{summary:#}"
    );
    assert_converged(get("torque-computed"), 0.170e-3, 0.0364, Some(42.08));
    assert!(f(&get("torque-computed").summary, &["max_torque_ratio"]) > 0.0);
    assert_converged(get("torque-backstepping"), 0.152e-3, 0.0193, Some(31.33));
    assert_converged(
        get("torque-backstepping-noise-free"),
        3.21e-6,
        0.00055,
        None,
    );
    // Noise-free with an exact model, V_total = V + s^T M s / (2 E_0) stays
    // under V_total(0) e^(-lambda_total t) at every physics step, but for the
    // sampling: the twist reaches the arm up to two camera periods after the
    // image it answers (the frame's hold, then the ramp), which lets V_total
    // lag its envelope by at most e^(2 lambda_total T) (1.016 here; 1.0011
    // measured).
    let summary = &get("torque-backstepping-noise-free").summary;
    let total = &summary["robust_law"]["total_envelope"];
    let lambda_total = f(summary, &["robust_law", "total_envelope", "lambda_total"]);
    let allowance = (2.0 * lambda_total * 0.032).exp();
    let worst = f(summary, &["robust_law", "total_envelope", "worst_ratio"]);
    assert!(
        worst <= allowance,
        "V_total {worst} of its envelope: {total:#}"
    );
    assert_eq!(total["ik_damped_steps"], 0, "{total:#}");
    assert_eq!(total["model_exact"], true, "{total:#}");
    assert_eq!(total["within_efforts"], true, "{total:#}");
    assert!(f(summary, &["robust_law", "total_envelope", "steps"]) > 20_000.0);
    // Link inertias believed 30% high with twice the visual gains: the torques
    // change, the outcome does not.
    assert_converged(get("torque-inertia-error"), 0.376e-3, 0.0423, Some(31.94));
    let inertia = &get("torque-inertia-error").summary;
    assert!(f(inertia, &["max_torque_ratio"]) > 0.6);
    assert_eq!(
        inertia["robust_law"]["total_envelope"]["model_exact"], false,
        "the summary says the proof's exact model is not given: {inertia:#}"
    );
    // An unknown 3 kg payload: the arm falls past a joint's speed limit within
    // two camera frames, and the safe stop brings it to rest.
    let payload = &get("torque-payload");
    assert_eq!(
        payload.summary["fault"]["kind"], "joint_speed_limit",
        "{:#}",
        payload.summary
    );
    assert_near(
        "torque-payload",
        "fault time (s)",
        f(&payload.summary, &["fault", "time_s"]),
        0.06,
    );
    assert!(f(&payload.summary, &["safe_stop", "time_to_rest_s"]) < 0.1);
    assert_eq!(payload.exit, Some(1));

    // With 0.3 px noise the 120 deg start converges under default's stop keys,
    // with no oracle for the first frame's branch.
    assert_converged_within(get("large-rotation-noisy"), 1e-3, 0.1);

    // 5% outliers of up to 20 px: the tracker's gate rejects them, but the
    // reference feature's outliers still reach e_v and kick the arm, so the
    // camera wanders by about 2 mm and the honest rule does not declare it
    // converged (a 120 s run ends 1.9 mm / 0.24 deg off).
    let outliers = get("default-outliers");
    assert!(f(&outliers.summary, &["vision", "rejected_points"]) > 0.0);
    assert_eq!(
        outliers.summary["true_check"]["declared_but_wrong"], false,
        "{:#}",
        outliers.summary
    );

    // The law's assumption violated (70 deg against a bound of 45): the run runs,
    // and its summary names the broken assumption and gives no envelope.
    let violated = get("default-mount-70");
    let checks = &violated.summary["robust_law"];
    assert!(
        matches!(violated.exit, Some(0 | 1)),
        "{:#}",
        violated.summary
    );
    assert_eq!(
        checks["assumptions"]["theta_0_within_bound"], false,
        "{checks:#}"
    );
    assert_eq!(
        checks["assumptions"]["z_max_bounds_depth"], true,
        "{checks:#}"
    );
    assert!(checks["envelope"].is_null(), "{checks:#}");
    assert!(
        checks["envelope_absent"]
            .as_str()
            .unwrap()
            .contains("theta_0_within_bound"),
        "{checks:#}"
    );
    let default_checks = &get("default").summary["robust_law"];
    assert_eq!(default_checks["assumptions"]["theta_0_within_bound"], true);
    assert!(default_checks["envelope"].is_object(), "{default_checks:#}");

    let near = get("near-singularity");
    assert_converged(near, 4.0e-6, 0.00049, None);
    // The IK never commands a joint beyond its speed limit (uniform scaling), and the
    // servos track it: measured speeds stay under 1.1 times the limit.
    assert!(f(&near.summary, &["max_joint_speed_ratio", "commanded"]) <= 1.0);
    assert!(f(&near.summary, &["max_joint_speed_ratio", "measured"]) <= 1.1);
    // Damping is active from the first ticks: the start is 2.9 deg from the wrist singularity.
    let csv = near.csv.as_ref().expect("trajectory.csv");
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().expect("header").split(',').collect();
    let column = |name: &str| {
        header
            .iter()
            .position(|h| *h == name)
            .unwrap_or_else(|| panic!("no column {name}"))
    };
    let (time, damping) = (column("time_s"), column("ik_damping"));
    let early_damped = lines
        .map(|l| l.split(',').collect::<Vec<_>>())
        .take_while(|row| row[time].parse::<f64>().unwrap() <= 0.5)
        .filter(|row| row[damping].parse::<f64>().unwrap() > 0.0)
        .count();
    assert!(
        early_damped >= 5,
        "DLS damping active in {early_damped} of the ticks of the first 0.5 s"
    );

    let lost = get("target-lost");
    assert_eq!(lost.summary["stop_reason"], "fault", "{:#}", lost.summary);
    assert_eq!(lost.summary["fault"]["kind"], "features_lost");
    assert_eq!(f(&lost.summary, &["fault", "time_s"]), 0.0);
    assert_eq!(lost.exit, Some(1));
}
