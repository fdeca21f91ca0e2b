//! `servo urdf`: the shipped arm as JSON and text, a ROS-style package, and the
//! error paths (exit 2 with a message naming the culprit).

use serde_json::Value;

use crate::servo;

const ARM: &str = "urdf/servo_arm.urdf";
const PICKER: &str = "crates/robot/tests/fixtures/servo_picker_description/urdf/servo_picker.urdf";

fn json_of(args: &[&str]) -> Value {
    let out = servo(args);
    assert_eq!(
        out.status.code(),
        Some(0),
        "{args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("stdout is JSON")
}

fn numbers(value: &Value) -> Vec<f64> {
    value
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect()
}

fn matrix(value: &Value) -> Vec<Vec<f64>> {
    value.as_array().unwrap().iter().map(numbers).collect()
}

fn bad_input(args: &[&str], expected: &[&str]) {
    let out = servo(args);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{args:?}: {stderr}");
    for text in expected {
        assert!(
            stderr.contains(text),
            "{args:?}: stderr lacks {text:?}: {stderr}"
        );
    }
}

#[test]
fn shipped_arm_json_has_the_schema_fields_and_the_ur5_zero_pose() {
    let report = json_of(&["urdf", ARM, "--json"]);
    assert_eq!(report["schema"], "servo.urdf/1");
    assert_eq!(report["base"], "base_link");
    assert_eq!(report["tip"], "flange");
    let joints = report["joints"].as_array().unwrap();
    assert_eq!(joints.len(), 6);
    let first = &joints[0];
    assert_eq!(first["name"], "shoulder_pan_joint");
    assert_eq!(first["type"], "revolute");
    assert_eq!(first["parent"], "base_link");
    assert_eq!(first["child"], "shoulder_link");
    assert_eq!(numbers(&first["axis"]), [0.0, 0.0, 1.0]);
    assert_eq!(first["unit"], "rad");
    assert_eq!(first["effort"], 150.0);
    assert_eq!(numbers(&joints[1]["origin_xyz_m"]), [0.0, 0.0, 0.089159]);
    assert_eq!(
        numbers(&joints[1]["origin_rpy_rad"]),
        [std::f64::consts::FRAC_PI_2, 0.0, 0.0]
    );
    assert_eq!(joints[2]["lower"], -std::f64::consts::PI);
    assert_eq!(joints[5]["velocity"], std::f64::consts::PI);
    assert_eq!(joints[5]["effort"], 28.0);
    assert_eq!(numbers(&report["q"]), [0.0; 6]);
    let t = numbers(&report["tip_pose"]["translation_m"]);
    for (got, want) in t.iter().zip([-0.81725, -0.19145, 0.089159 - 0.09465]) {
        assert!((got - want).abs() < 1e-15, "{t:?}");
    }
    assert_eq!(matrix(&report["tip_pose"]["rotation"]).len(), 3);
    let jacobian = matrix(&report["jacobian"]);
    assert!(jacobian.len() == 6 && jacobian.iter().all(|row| row.len() == 6));
    // q = 0 is a UR wrist singularity (joints 4 and 6 parallel).
    assert!(report["sigma_min"].as_f64().unwrap() < 1e-12);
    assert!(report["manipulability"].as_f64().unwrap() < 1e-12);
    assert_eq!(report["warnings"], Value::Array(vec![]));
}

/// The JSON Jacobian against central differences of the JSON tip pose, all
/// through the binary: the columns are what `servo urdf` says they are.
#[test]
fn shipped_arm_jacobian_matches_finite_differences_of_the_printed_pose() {
    let q = [0.3, -1.1, 1.4, -0.6, 1.2, 0.5];
    let arg = |q: &[f64]| {
        q.iter()
            .map(|v| format!("{v:?}"))
            .collect::<Vec<_>>()
            .join(",")
    };
    let report = json_of(&["urdf", ARM, "--json", "--q", &arg(&q)]);
    assert_eq!(numbers(&report["q"]), q);
    let jacobian = matrix(&report["jacobian"]);
    let manipulability = report["manipulability"].as_f64().unwrap();
    assert!(manipulability > 1e-3 && report["sigma_min"].as_f64().unwrap() > 1e-3);
    let h = 1e-5;
    for joint in 0..6 {
        let pose = |sign: f64| {
            let mut shifted = q;
            shifted[joint] += sign * h;
            let r = json_of(&["urdf", ARM, "--json", "--q", &arg(&shifted)]);
            (
                numbers(&r["tip_pose"]["translation_m"]),
                matrix(&r["tip_pose"]["rotation"]),
            )
        };
        let ((tp, rp), (tm, rm)) = (pose(1.0), pose(-1.0));
        // dR/dq R^T = [w]_x, so w ~ vee(R+ R-^T) / (2h) to O(h^2).
        let mut d = [[0.0; 3]; 3];
        for (i, row) in d.iter_mut().enumerate() {
            for (j, cell) in row.iter_mut().enumerate() {
                *cell = (0..3).map(|k| rp[i][k] * rm[j][k]).sum();
            }
        }
        let w = [
            (d[2][1] - d[1][2]) / 2.0,
            (d[0][2] - d[2][0]) / 2.0,
            (d[1][0] - d[0][1]) / 2.0,
        ];
        for axis in 0..3 {
            let linear = (tp[axis] - tm[axis]) / (2.0 * h);
            let angular = w[axis] / (2.0 * h);
            // Central differences: truncation h^2 |f'''| / 6 ~ 2e-11 on a 1 m arm,
            // round-off eps / h ~ 1e-11 (the JSON prints 17 digits): 1e-8 is safe.
            assert!(
                (jacobian[axis][joint] - linear).abs() < 1e-8,
                "v{axis} q{joint}"
            );
            assert!(
                (jacobian[3 + axis][joint] - angular).abs() < 1e-8,
                "w{axis} q{joint}"
            );
        }
    }
}

#[test]
fn shipped_arm_text_shows_chain_pose_jacobian_and_measures() {
    let out = servo(&["urdf", ARM]);
    assert_eq!(out.status.code(), Some(0));
    let text = String::from_utf8_lossy(&out.stdout);
    for expected in [
        "chain `base_link` -> `flange`, 6 joints",
        "wrist_3_joint (revolute",
        "effort 28 N m",
        "translation [m]: [-0.817250000, -0.191450000, -0.005491000]",
        "Jacobian",
        "manipulability:",
        "sigma_min:",
        "warnings: none",
    ] {
        assert!(text.contains(expected), "missing {expected:?} in\n{text}");
    }
}

#[test]
fn ros_package_with_a_gripper_needs_a_tip_and_reports_the_mimic_branch() {
    bad_input(
        &["urdf", PICKER],
        &[
            "several leaves",
            "tool0",
            "finger_left",
            "finger_right",
            "camera_link",
        ],
    );
    let report = json_of(&[
        "urdf",
        PICKER,
        "--tip",
        "tool0",
        "--package-path",
        "crates/robot/tests/fixtures",
        "--q",
        "0.5,-0.25,0.1,2",
        "--json",
    ]);
    assert_eq!(report["base"], "world");
    let joints = report["joints"].as_array().unwrap();
    let names: Vec<&str> = joints.iter().map(|j| j["name"].as_str().unwrap()).collect();
    assert_eq!(
        names,
        ["turret_joint", "lift_joint", "extend_joint", "wrist_joint"]
    );
    assert_eq!(
        (joints[2]["type"].as_str(), joints[2]["unit"].as_str()),
        (Some("prismatic"), Some("m"))
    );
    assert_eq!(joints[3]["type"], "continuous");
    assert_eq!(
        (&joints[3]["lower"], &joints[3]["upper"]),
        (&Value::Null, &Value::Null)
    );
    assert_eq!(joints[3]["velocity"], 4.0);
    let warnings = report["warnings"].as_array().unwrap();
    assert_eq!(warnings.len(), 1, "{warnings:?}");
    assert!(warnings[0].as_str().unwrap().contains("finger_right_joint"));
    // A 4-joint chain: J is 6 x 4 and manipulability is sqrt(det(J^T J)).
    assert!(matrix(&report["jacobian"]).iter().all(|row| row.len() == 4));
    assert!(report["manipulability"].as_f64().unwrap() > 0.0);
}

#[test]
fn q_outside_the_limits_is_a_warning() {
    let report = json_of(&["urdf", ARM, "--json", "--q", "0,0,4,0,0,0"]);
    let warnings = report["warnings"].as_array().unwrap();
    assert_eq!(warnings.len(), 1);
    assert!(warnings[0].as_str().unwrap().contains("elbow_joint"));
}

#[test]
fn bad_input_exits_2_naming_the_culprit() {
    bad_input(
        &["urdf", ARM, "--q", "1,2"],
        &["--q has 2 values", "6 joints"],
    );
    bad_input(&["urdf", ARM, "--q", "0,0,0,0,0,zero"], &["zero"]);
    bad_input(
        &["urdf", ARM, "--q", "0,0,nan,0,0,0"],
        &["elbow_joint", "NaN"],
    );
    bad_input(
        &["urdf", ARM, "--tip", "tool0"],
        &["tip link `tool0` is not defined"],
    );
    bad_input(
        &[
            "urdf",
            ARM,
            "--base",
            "forearm_link",
            "--tip",
            "shoulder_link",
        ],
        &["`shoulder_link` is not below base link `forearm_link`"],
    );
    bad_input(
        &["urdf", "urdf/no_such_robot.urdf"],
        &["urdf/no_such_robot.urdf", "cannot read"],
    );
    bad_input(
        &["urdf", "crates/robot/tests/fixtures/broken/zero_axis.urdf"],
        &["zero_axis.urdf", "`elbow_joint`", "axis"],
    );
    bad_input(
        &[
            "urdf",
            "crates/robot/tests/fixtures/broken/mimic_in_chain.urdf",
        ],
        &["`coupled_joint`", "mimics"],
    );
}
