//! `servo urdf FILE.xacro --xacro-arg NAME:=VALUE`, a scenario's
//! `robot.xacro_args`, and what a user without xacro is told. The first two
//! need `xacro` on PATH (`pip install xacro`); CI installs it and sets
//! SERVO25D_REQUIRE_XACRO=1, so there they cannot skip.

use std::process::Command;

const FIXTURE: &str = "crates/robot/tests/fixtures/servo_arm_xacro/servo_arm.urdf.xacro";

/// Whether `xacro` is on PATH; a test without it skips, except in CI.
fn xacro_present() -> bool {
    let found = Command::new("xacro").arg("--help").output().is_ok();
    if !found {
        assert!(
            std::env::var_os("SERVO25D_REQUIRE_XACRO").is_none(),
            "SERVO25D_REQUIRE_XACRO is set but `xacro` is not on PATH"
        );
        println!("skipped: no `xacro` on PATH (pip install xacro)");
    }
    found
}

#[test]
fn a_xacro_file_is_expanded_with_its_arguments() {
    if !xacro_present() {
        return;
    }
    let out = crate::servo(&["urdf", FIXTURE, "--xacro-arg", "prefix:=left_", "--json"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let report: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(report["base"], "left_base_link");
    assert_eq!(report["tip"], "left_flange");
    assert_eq!(report["joints"].as_array().unwrap().len(), 6);

    let out = crate::servo(&["urdf", FIXTURE, "--xacro-arg", "prefix"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("NAME:=VALUE"));
}

#[test]
fn without_xacro_on_path_the_error_says_how_to_install_it() {
    let empty = std::env::temp_dir().join(format!("servo25d-no-xacro-{}", std::process::id()));
    std::fs::create_dir_all(&empty).unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_servo"))
        .args(["urdf", FIXTURE])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .env("PATH", &empty)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("servo_arm.urdf.xacro"), "{stderr}");
    assert!(stderr.contains("pip install xacro"), "{stderr}");
    std::fs::remove_dir(empty).unwrap();
}

#[test]
fn a_scenario_runs_a_xacro_robot_with_its_arguments() {
    if !xacro_present() {
        return;
    }
    // A --set path is not relative to the working directory: give it whole.
    let file = format!("robot.file=\"{}/{FIXTURE}\"", env!("CARGO_MANIFEST_DIR"));
    let mut args = vec![
        "run",
        "default",
        "--json",
        "--set",
        &file,
        "--set",
        "robot.base_link=\"left_base_link\"",
        "--set",
        "robot.tip_link=\"left_flange\"",
        "--set",
        "mode=\"kinematic\"",
        "--set",
        "duration_s=0.5",
        "--set",
        "teach_frames=3",
    ];
    // Without the argument the links keep their unprefixed names.
    let out = crate::servo(&args);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains("`left_base_link` is not defined"),
        "{stderr}"
    );

    args.extend(["--set", "robot.xacro_args.prefix=\"left_\""]);
    let out = crate::servo(&args);
    // 0.5 s of servoing is a timeout (exit 1), with its summary.
    assert_eq!(
        out.status.code(),
        Some(1),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let summary: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(summary["stop_reason"], "timeout");
    assert_eq!(summary["overrides"]["robot.xacro_args.prefix"], "left_");
}
