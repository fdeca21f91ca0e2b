//! Recordings written by `servo run --rrd`, read back with Rerun's own decoder
//! (`servo_record::readback`, on `re_log_encoding`), and the recording flags'
//! failure paths.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use servo_record::paths;
use servo_record::readback::RecordingContents;

use crate::servo;

fn scratch(name: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("record");
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join(name);
    let _ = std::fs::remove_file(&path);
    path
}

fn summary(stdout: &[u8]) -> serde_json::Value {
    serde_json::from_slice(stdout).unwrap_or_else(|e| {
        panic!(
            "stdout is one JSON summary ({e}): {}",
            String::from_utf8_lossy(stdout)
        )
    })
}

/// The last logged value of a one-scalar series.
fn last_scalar(rec: &RecordingContents, entity: &str) -> f64 {
    let samples = rec.scalars(entity, paths::TIMELINE_TICK);
    let last = samples
        .last()
        .unwrap_or_else(|| panic!("{entity} has no samples"));
    assert_eq!(last.values.len(), 1, "{entity}");
    last.values[0]
}

/// What every run's recording must hold, and the final error it must end on.
fn assert_recording_matches_summary(path: &Path, summary: &serde_json::Value) {
    let rec = RecordingContents::read(path).expect("the recording decodes");
    assert_eq!(rec.recording_count(), 1);
    assert!(
        rec.blueprint_chunk_count() > 0,
        "the blueprint is in the file"
    );

    let archetypes = rec.archetypes();
    let has = |entity: &str, archetype: &str| {
        let key = format!("/{entity}");
        assert!(
            archetypes.get(&key).is_some_and(|a| a.contains(archetype)),
            "{key} should carry {archetype}; found {:?}",
            archetypes.get(&key)
        );
    };
    has(paths::WORLD, "ViewCoordinates");
    has(paths::WORLD, "AnnotationContext");
    has(paths::TARGET, "Transform3D");
    has(paths::TARGET_PLATE, "Boxes3D");
    has(paths::TARGET_FEATURES, "Points3D");
    has(paths::CAMERA, "Transform3D");
    has(paths::CAMERA_IMAGE, "Pinhole");
    has(paths::FEATURES_CURRENT, "Points2D");
    has(paths::FEATURES_DESIRED, "Points2D");
    has(paths::FEATURES_ERROR, "LineStrips2D");
    has(paths::IMAGE_BORDER, "LineStrips2D");
    has(paths::TAUGHT_CAMERA_IMAGE, "Pinhole");
    has(paths::ERROR_E_V, "Scalars");
    has(paths::ERROR_E_W, "Scalars");
    has(paths::ERROR_TRANSLATION, "Scalars");
    has(paths::ERROR_ROTATION, "Scalars");
    has(paths::LYAPUNOV_V, "Scalars");
    has(paths::IK_MANIPULABILITY, "Scalars");
    has(paths::EVENTS, "TextLog");
    // The shipped arm's link tree, base to flange, one entity per URDF link.
    let links = [
        "base_link",
        "shoulder_link",
        "upper_arm_link",
        "forearm_link",
        "wrist_1_link",
        "wrist_2_link",
        "wrist_3_link",
    ];
    let mut link_path = paths::ROBOT.to_owned();
    for (k, link) in links.iter().enumerate() {
        link_path = format!("{link_path}/{link}");
        has(&format!("{link_path}/visual_0"), "Cylinders3D");
        if k > 0 {
            has(&link_path, "Transform3D");
        }
    }
    for joint in ["shoulder_pan_joint", "wrist_3_joint"] {
        has(&paths::joint_series(paths::JOINTS_Q, joint), "Scalars");
        has(&paths::joint_series(paths::JOINTS_QDOT, joint), "Scalars");
        has(
            &paths::joint_series(paths::JOINTS_LIMIT_MARGIN, joint),
            "Scalars",
        );
    }

    // The summary's `final_error` is the instantaneous true error at the stop,
    // and the final tick is always logged: the same f64. The recording holds it
    // bit for bit; the JSON side may be 1 ulp off because serde_json (without
    // its `float_roundtrip` feature) parses floats only to within 1 ulp, hence
    // a bound of 2 ulp, far below any physical meaning.
    let final_error = &summary["final_error"];
    for (entity, key) in [
        (paths::ERROR_TRANSLATION, "translation_m"),
        (paths::ERROR_ROTATION, "rotation_deg"),
    ] {
        let logged = last_scalar(&rec, entity);
        let reported = final_error[key].as_f64().unwrap();
        assert!(
            (logged - reported).abs() <= 2.0 * f64::EPSILON * reported.abs(),
            "{entity}: logged {logged:e}, summary {reported:e}"
        );
    }
    // The last logged tick is at the summary's simulated time.
    let last_time_ns = rec
        .scalars(paths::ERROR_TRANSLATION, paths::TIMELINE_SIM_TIME)
        .last()
        .unwrap()
        .time;
    let sim_time_s = summary["sim_time_s"].as_f64().unwrap();
    // Duration timelines store integer nanoseconds.
    assert!(
        (last_time_ns as f64 * 1e-9 - sim_time_s).abs() <= 1e-9,
        "last logged {last_time_ns} ns vs sim_time_s {sim_time_s}"
    );
}

#[test]
fn default_run_recording_reads_back_with_the_expected_entities_and_final_error() {
    let path = scratch("default.rrd");
    let out = servo(&["run", "default", "--json", "--rrd", path.to_str().unwrap()]);
    let summary = summary(&out.stdout);
    assert_eq!(
        out.status.code(),
        Some(0),
        "stderr: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(summary["recording"].as_str(), path.to_str());
    assert_recording_matches_summary(&path, &summary);

    let rec = RecordingContents::read(&path).unwrap();
    // Default decimation: every control tick (= camera frame) is logged, so the
    // logged ticks are 0, 1, 2, ... up to the last.
    let ticks: Vec<i64> = rec
        .scalars(paths::ERROR_TRANSLATION, paths::TIMELINE_TICK)
        .iter()
        .map(|s| s.time)
        .collect();
    assert_eq!(ticks, (0..ticks.len() as i64).collect::<Vec<_>>());
    let events: Vec<String> = rec
        .text_log(paths::EVENTS, paths::TIMELINE_TICK)
        .into_iter()
        .map(|(_, text)| text)
        .collect();
    assert!(
        events.iter().any(|e| e.starts_with("taught:")),
        "{events:?}"
    );
    assert!(
        events.iter().any(|e| e.starts_with("converged at")),
        "{events:?}"
    );
}

#[test]
fn interrupted_run_leaves_a_valid_recording_and_exits_130() {
    let path = scratch("interrupted.rrd");
    // A run that cannot end by itself within the test: a long budget and a
    // convergence hold longer than that budget.
    let child = Command::new(env!("CARGO_BIN_EXE_servo"))
        .args(["run", "default", "--json", "--rrd", path.to_str().unwrap()])
        .args(["--set", "duration_s=3600", "--set", "stop.hold_s=3600"])
        .args(["--set", "stop.hold_max_s=3600"])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("servo starts");
    // Wait until servoing has produced data (the file grows past the static
    // scene), then interrupt.
    let started = Instant::now();
    while std::fs::metadata(&path).map_or(0, |m| m.len()) < 64 * 1024 {
        assert!(
            started.elapsed() < Duration::from_secs(120),
            "the recording never grew"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    let status = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .expect("kill runs");
    assert!(status.success());
    let out = child.wait_with_output().unwrap();
    assert_eq!(
        out.status.code(),
        Some(130),
        "stderr: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let summary = summary(&out.stdout);
    assert_eq!(summary["stop_reason"], "interrupted");
    assert_recording_matches_summary(&path, &summary);
    let rec = RecordingContents::read(&path).unwrap();
    let events = rec.text_log(paths::EVENTS, paths::TIMELINE_TICK);
    assert!(
        events.iter().any(|(_, e)| e.starts_with("interrupted")),
        "{events:?}"
    );
}

#[test]
fn no_recording_flag_records_nothing() {
    let out = servo(&["run", "default", "--json"]);
    assert!(summary(&out.stdout)["recording"].is_null());
}

#[test]
fn spawn_without_a_viewer_on_path_says_how_to_install_it() {
    let empty = scratch("no-bin");
    std::fs::create_dir_all(&empty).ok();
    let out = Command::new(env!("CARGO_BIN_EXE_servo"))
        .args(["run", "default", "--spawn"])
        .env("PATH", &empty)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("pip install rerun-sdk==0.36.3"), "{stderr}");
}

#[test]
fn recording_flag_errors_are_bad_input() {
    let missing_dir = scratch("no-such-dir").join("run.rrd");
    let cases: [&[&str]; 3] = [
        &["run", "default", "--rrd", missing_dir.to_str().unwrap()],
        &["run", "default", "--connect", "no-port-here"],
        &["run", "default", "--rrd", "x.rrd", "--spawn"],
    ];
    for args in cases {
        let out = servo(args);
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        assert!(!out.stderr.is_empty(), "{args:?}");
    }
}
