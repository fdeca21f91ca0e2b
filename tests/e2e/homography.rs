//! `servo homography`: the shipped example and the error paths.

use std::io::Write;
use std::process::{Command, Output, Stdio};

use serde_json::Value;

use crate::servo;

const EXAMPLE: &str = "assets/homography/example.json";

/// Runs `servo homography -` with `input` on stdin.
fn with_stdin(input: &str) -> Output {
    let mut child = Command::new(env!("CARGO_BIN_EXE_servo"))
        .args(["homography", "-"])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("the servo binary runs");
    child
        .stdin
        .take()
        .unwrap()
        .write_all(input.as_bytes())
        .unwrap();
    child.wait_with_output().unwrap()
}

fn example() -> Value {
    let text =
        std::fs::read_to_string(std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join(EXAMPLE))
            .unwrap();
    serde_json::from_str(&text).unwrap()
}

/// The JSON result of a run that must have succeeded.
fn success_json(out: &Output) -> Value {
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("stdout is JSON")
}

fn angle_deg(v: &Value) -> f64 {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap().powi(2))
        .sum::<f64>()
        .sqrt()
        .to_degrees()
}

/// A bad-input run: exit 2, nothing on stdout, one line on stderr containing `needle`.
fn assert_bad_input(out: &Output, needle: &str) {
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "stderr: {stderr}");
    assert!(out.stdout.is_empty());
    assert_eq!(stderr.trim_end().lines().count(), 1, "one line: {stderr}");
    assert!(stderr.contains(needle), "expected {needle:?} in {stderr}");
}

#[test]
fn shipped_example_recovers_the_documented_pose() {
    let out = servo(&["homography", EXAMPLE]);
    let v = success_json(&out);
    assert_eq!(v["schema"], "servo.homography/1");
    assert_eq!(v["solutions"].as_array().unwrap().len(), 4);
    assert_eq!(v["ambiguous"], false);
    let selected = v["selected"]
        .as_u64()
        .expect("the prior selects a solution") as usize;
    let solution = &v["solutions"][selected];
    assert_eq!(solution["valid"], true);
    // assets/homography/README.md: 25 deg, n* = (0.0772, -0.1930, 0.9781), x_h = (-0.3993, 0.0921, -0.0205).
    // Tolerances: 0.2 px noise on ten points over a ~250 px plate gives errors of
    // a few tenths of a degree and ~1e-2 on x_h; the bounds allow about 3x that.
    assert!(
        (angle_deg(&v["theta_u_rad"]) - 25.0).abs() < 1.0,
        "{}",
        v["theta_u_rad"]
    );
    let n: Vec<f64> = solution["n"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    let true_n = [0.0772, -0.1930, 0.9781];
    let cos: f64 = n.iter().zip(true_n).map(|(a, b)| a * b).sum();
    assert!(cos > 3f64.to_radians().cos(), "n* = {n:?}");
    let x_h: Vec<f64> = solution["x_h"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    let true_x = [-0.3993, 0.0921, -0.0205];
    let gap = x_h
        .iter()
        .zip(true_x)
        .map(|(a, b)| (a - b).powi(2))
        .sum::<f64>()
        .sqrt();
    assert!(gap < 0.05, "x_h = {x_h:?}");
    let alpha = v["alpha"].as_array().unwrap();
    assert_eq!(alpha.len(), 10);
    assert!(alpha
        .iter()
        .all(|a| (1.0..1.3).contains(&a.as_f64().unwrap())));
    assert!(v["inliers"].as_array().unwrap().iter().all(|m| m == true));
    // The noise is 0.2 px per coordinate: an RMS reprojection error of about 0.25 px.
    assert!(v["reprojection_rms_px"].as_f64().unwrap() < 0.6);
    assert!(v["condition"].as_f64().unwrap() > 1e-3);
    // Matrices as arrays of rows, G scaled to g33 = 1.
    assert_eq!(v["G"][2][2].as_f64().unwrap(), 1.0);
    assert_eq!(v["H"].as_array().unwrap().len(), 3);
}

#[test]
fn without_a_prior_two_valid_solutions_are_ambiguous() {
    let mut input = example();
    let object = input.as_object_mut().unwrap();
    object.remove("normal_prior");
    object.remove("prior_cone_deg");
    let out = with_stdin(&input.to_string());
    let v = success_json(&out);
    assert_eq!(v["selected"], Value::Null);
    assert_eq!(v["ambiguous"], true);
    assert_eq!(v["theta_u_rad"], Value::Null);
    let valid = v["solutions"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|s| s["valid"] == true)
        .count();
    assert_eq!(valid, 2);
}

#[test]
fn ransac_marks_a_gross_outlier() {
    let mut input = example();
    input["method"] = "ransac".into();
    input["ransac_threshold_px"] = 3.0.into();
    input["seed"] = 7.into();
    input["current"][4][0] = (input["current"][4][0].as_f64().unwrap() + 45.0).into();
    let out = with_stdin(&input.to_string());
    let v = success_json(&out);
    let inliers: Vec<bool> = v["inliers"]
        .as_array()
        .unwrap()
        .iter()
        .map(|m| m.as_bool().unwrap())
        .collect();
    assert_eq!(inliers, (0..10).map(|k| k != 4).collect::<Vec<_>>());
    assert!(v["selected"].is_u64());
}

#[test]
fn broken_json_is_bad_input() {
    assert_bad_input(&with_stdin("{\"intrinsics\": {"), "invalid input");
}

#[test]
fn missing_file_is_bad_input() {
    assert_bad_input(
        &servo(&["homography", "assets/homography/no-such-file.json"]),
        "cannot read",
    );
}

#[test]
fn wrong_shapes_and_unknown_keys_are_bad_input() {
    let mut input = example();
    input["desired"][2] = serde_json::json!([1.0, 2.0, 3.0]);
    assert_bad_input(
        &with_stdin(&input.to_string()),
        "desired[2]: a point is [u, v] in pixels, got 3 numbers",
    );

    let mut input = example();
    input["normal_prior"] = serde_json::json!([0.0, 1.0]);
    assert_bad_input(
        &with_stdin(&input.to_string()),
        "normal_prior: a normal is [x, y, z], got 2 numbers",
    );

    let mut input = example();
    input["current"][0] = serde_json::json!(["a", 2.0]);
    assert_bad_input(&with_stdin(&input.to_string()), "invalid type: string");

    let mut input = example();
    input["normal"] = serde_json::json!([0.0, 0.0, 1.0]);
    assert_bad_input(&with_stdin(&input.to_string()), "unknown field `normal`");

    let mut input = example();
    input["method"] = "lmeds".into();
    assert_bad_input(&with_stdin(&input.to_string()), "unknown variant `lmeds`");

    let mut input = example();
    input["intrinsics"].as_object_mut().unwrap().remove("fy");
    assert_bad_input(&with_stdin(&input.to_string()), "missing field `fy`");
}

#[test]
fn inconsistent_parameters_are_bad_input() {
    let mut input = example();
    input["intrinsics"]["fx"] = 0.0.into();
    assert_bad_input(&with_stdin(&input.to_string()), "fx = 0");

    let mut input = example();
    input.as_object_mut().unwrap().remove("normal_prior");
    assert_bad_input(
        &with_stdin(&input.to_string()),
        "prior_cone_deg needs normal_prior",
    );

    let mut input = example();
    input["seed"] = 3.into();
    assert_bad_input(
        &with_stdin(&input.to_string()),
        "apply only to \"method\": \"ransac\"",
    );

    let mut input = example();
    input["current"].as_array_mut().unwrap().pop();
    assert_bad_input(
        &with_stdin(&input.to_string()),
        "10 desired points but 9 current points",
    );
}

#[test]
fn degenerate_points_are_bad_input() {
    let mut input = example();
    input["desired"] = serde_json::json!([
        [100.0, 100.0],
        [200.0, 150.0],
        [300.0, 200.0],
        [120.0, 300.0]
    ]);
    input["current"] = serde_json::json!([
        [110.0, 100.0],
        [210.0, 160.0],
        [300.0, 220.0],
        [130.0, 310.0]
    ]);
    assert_bad_input(&with_stdin(&input.to_string()), "collinear");

    let mut input = example();
    input["desired"][5] = input["desired"][1].clone();
    assert_bad_input(
        &with_stdin(&input.to_string()),
        "desired points 1 and 5 coincide",
    );

    let mut input = example();
    input["desired"] = serde_json::json!([[100.0, 100.0], [200.0, 150.0], [300.0, 200.0]]);
    input["current"] = serde_json::json!([[110.0, 100.0], [210.0, 160.0], [300.0, 220.0]]);
    assert_bad_input(&with_stdin(&input.to_string()), "needs at least 4");
}
