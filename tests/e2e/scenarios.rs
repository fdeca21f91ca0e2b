//! The shipped scenarios reach the outcomes issue 5 states, run as a user runs
//! them (`servo run NAME --json`). All runs go in parallel threads from one
//! test: together they take about 15 s of wall time on 2 cores, mount-80
//! (400 s simulated at a 200 Hz camera) being the longest.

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

fn assert_converged(r: &Run, window_m: f64, window_deg: f64) {
    let s = &r.summary;
    assert_eq!(s["stop_reason"], "converged", "{}: {s:#}", r.label);
    assert_eq!(s["converged"], true, "{}", r.label);
    assert_eq!(r.exit, Some(0), "{}", r.label);
    let (t, d) = (
        f(s, &["final_error_window", "translation_m"]),
        f(s, &["final_error_window", "rotation_deg"]),
    );
    assert!(
        t <= window_m && d <= window_deg,
        "{}: window error {t} m, {d} deg (limits {window_m} m, {window_deg} deg)",
        r.label
    );
}

#[test]
fn shipped_scenarios_reach_their_stated_outcomes() {
    // Noise off by --set, and stop thresholds tightened to match: 1e-5 on ||mean e_v||
    // (0.008 px) and 0.002 deg on the mean rotation, a decade under the 0.1 mm / 0.01 deg asked.
    let noise_free_default = [
        "camera.noise_px=0.0",
        "stop.image_error=1e-5",
        "stop.rotation_deg=0.002",
    ];
    let jobs: Vec<(&'static str, Vec<String>, bool)> = vec![
        ("default", args("default", &[]), false),
        (
            "default-noise-free",
            args("default", &noise_free_default),
            false,
        ),
        ("paper-ideal", args("paper-ideal", &[]), false),
        ("large-rotation", args("large-rotation", &[]), false),
        ("near-singularity", args("near-singularity", &[]), true),
        ("mount-80", args("mount-80", &[]), false),
        ("latency-drops", args("latency-drops", &[]), false),
        ("target-lost", args("target-lost", &[]), false),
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

    assert_converged(get("default"), 1e-3, 0.1);
    assert_converged(get("default-noise-free"), 1e-4, 0.01);
    assert_converged(get("paper-ideal"), 1e-6, 1e-5);
    assert_converged(get("large-rotation"), 1e-4, 0.01);
    assert_converged(get("mount-80"), 1e-3, 0.1);
    assert!(f(&get("mount-80").summary, &["sim_time_s"]) <= 400.0);
    assert_converged(get("latency-drops"), 2e-3, 0.2);

    let near = get("near-singularity");
    assert_converged(near, 1e-4, 0.01);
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
