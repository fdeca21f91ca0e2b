//! `servo urdf FILE.xacro --xacro-arg NAME:=VALUE`, and what a user without
//! xacro is told. The first needs `xacro` on PATH (`pip install xacro`); CI
//! installs it and sets SERVO25D_REQUIRE_XACRO=1, so there it cannot skip.

use std::process::Command;

const FIXTURE: &str = "crates/robot/tests/fixtures/servo_arm_xacro/servo_arm.urdf.xacro";

#[test]
fn a_xacro_file_is_expanded_with_its_arguments() {
    if Command::new("xacro").arg("--help").output().is_err() {
        assert!(
            std::env::var_os("SERVO25D_REQUIRE_XACRO").is_none(),
            "SERVO25D_REQUIRE_XACRO is set but `xacro` is not on PATH"
        );
        println!("skipped: no `xacro` on PATH (pip install xacro)");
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
