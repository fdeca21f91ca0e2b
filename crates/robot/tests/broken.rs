//! Every broken fixture gives its own error, and the message names the file and
//! the element at fault.

use std::path::{Path, PathBuf};

use servo_robot::{LoadOptions, MeshLoading, Robot, RobotError, RobotErrorKind};

fn broken(file: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures/broken")
        .join(file)
}

/// Loading then extracting the default chain, the way `servo urdf FILE` does.
fn load_and_chain(file: &str) -> RobotError {
    let options = LoadOptions::default().with_meshes(MeshLoading::Skip);
    match Robot::from_file(broken(file), &options) {
        Err(err) => err,
        Ok(robot) => robot
            .chain(None, None)
            .expect_err("a broken fixture fails to load or to give a chain"),
    }
}

fn check(file: &str, is_kind: fn(&RobotErrorKind) -> bool, names: &[&str]) {
    let err = load_and_chain(file);
    let message = err.to_string();
    assert!(is_kind(&err.kind), "{file}: unexpected error {message}");
    assert!(
        message.contains(file),
        "{file}: the message does not name the file: {message}"
    );
    for name in names {
        assert!(
            message.contains(name),
            "{file}: the message does not name {name}: {message}"
        );
    }
}

#[test]
fn undefined_link() {
    check(
        "undefined_link.urdf",
        |k| matches!(k, RobotErrorKind::UndefinedLink { role: "child", .. }),
        &["`elbow_joint`", "`forearm`"],
    );
}

#[test]
fn zero_axis() {
    check(
        "zero_axis.urdf",
        |k| matches!(k, RobotErrorKind::BadAxis { .. }),
        &["`elbow_joint`", "[0.0, 0.0, 0.0]"],
    );
}

#[test]
fn non_finite_axis() {
    check(
        "nan_axis.urdf",
        |k| {
            matches!(
                k,
                RobotErrorKind::BadAxis {
                    joint_type: "continuous",
                    ..
                }
            )
        },
        &["`elbow_joint`", "NaN"],
    );
}

#[test]
fn floating_joint_in_the_chain() {
    check(
        "floating_in_chain.urdf",
        |k| {
            matches!(
                k,
                RobotErrorKind::UnsupportedJointInChain {
                    joint_type: "floating",
                    ..
                }
            )
        },
        &["`free_joint`", "floating"],
    );
}

#[test]
fn planar_joint_in_the_chain() {
    check(
        "planar_in_chain.urdf",
        |k| {
            matches!(
                k,
                RobotErrorKind::UnsupportedJointInChain {
                    joint_type: "planar",
                    ..
                }
            )
        },
        &["`slide_joint`", "planar"],
    );
}

#[test]
fn mimic_joint_in_the_chain() {
    check(
        "mimic_in_chain.urdf",
        |k| matches!(k, RobotErrorKind::MimicInChain { .. }),
        &["`coupled_joint`", "`shoulder_joint`"],
    );
}

#[test]
fn two_parents() {
    check(
        "two_parents.urdf",
        |k| matches!(k, RobotErrorKind::TwoParents { .. }),
        &["`forearm`", "`elbow_joint`", "`shortcut_joint`"],
    );
}

#[test]
fn cycle() {
    check(
        "cycle.urdf",
        |k| matches!(k, RobotErrorKind::Cycle { .. }),
        &["loop_a", "loop_b", "`base_link`"],
    );
}

#[test]
fn two_roots() {
    check(
        "two_roots.urdf",
        |k| matches!(k, RobotErrorKind::Roots { .. }),
        &["base_link", "spare_link"],
    );
}

#[test]
fn missing_limit() {
    check(
        "missing_limit.urdf",
        |k| matches!(k, RobotErrorKind::MissingLimit { .. }),
        &["`elbow_joint`", "<limit"],
    );
}

#[test]
fn inverted_limits() {
    check(
        "inverted_limits.urdf",
        |k| matches!(k, RobotErrorKind::InvertedLimits { .. }),
        &["`elbow_joint`", "swap"],
    );
}

#[test]
fn zero_velocity_limit_in_the_chain() {
    // The model keeps `velocity="0"` (a frozen joint is legal URDF); the chain refuses it.
    let robot = Robot::from_file(broken("zero_velocity.urdf"), &LoadOptions::default()).unwrap();
    assert_eq!(
        robot.joint("elbow_joint").unwrap().limits.unwrap().velocity,
        Some(0.0)
    );
    check(
        "zero_velocity.urdf",
        |k| {
            matches!(
                k,
                RobotErrorKind::BadLimit {
                    field: "velocity",
                    ..
                }
            )
        },
        &["`elbow_joint`", "velocity", "= 0"],
    );
}

#[test]
fn undefined_mimic_target() {
    check(
        "undefined_mimic_target.urdf",
        |k| matches!(k, RobotErrorKind::UndefinedMimicTarget { .. }),
        &["`finger_joint`", "`gripper_drive`"],
    );
}

#[test]
fn duplicate_link() {
    check(
        "duplicate_link.urdf",
        |k| matches!(k, RobotErrorKind::DuplicateLink { .. }),
        &["`upper_arm`"],
    );
}

#[test]
fn duplicate_joint() {
    check(
        "duplicate_joint.urdf",
        |k| matches!(k, RobotErrorKind::DuplicateJoint { .. }),
        &["`shoulder_joint`"],
    );
}

#[test]
fn bad_geometry() {
    check(
        "bad_geometry.urdf",
        |k| matches!(k, RobotErrorKind::BadGeometry { .. }),
        &["`forearm`", "<visual> 0", "radius", "-0.04"],
    );
}

#[test]
fn negative_mass() {
    check(
        "negative_mass.urdf",
        |k| matches!(k, RobotErrorKind::BadInertial { .. }),
        &["`forearm`", "mass", "-1.5"],
    );
}

#[test]
fn non_finite_origin() {
    check(
        "nonfinite_origin.urdf",
        |k| matches!(k, RobotErrorKind::NonFinite { what: "xyz", .. }),
        &["`elbow_joint` <origin>", "inf"],
    );
}

#[test]
fn malformed_xml() {
    check(
        "malformed.urdf",
        |k| matches!(k, RobotErrorKind::Parse(_)),
        &["not a valid URDF"],
    );
}

#[test]
fn unreadable_file() {
    let err = Robot::from_file(broken("no_such_file.urdf"), &LoadOptions::default()).unwrap_err();
    assert!(matches!(*err.kind, RobotErrorKind::Read(_)));
    assert!(err.to_string().contains("no_such_file.urdf"), "{err}");
}

#[test]
fn string_sources_are_named_in_errors() {
    let text = r#"<robot name="r"><link name="a"/><link name="b"/>
        <joint name="j" type="revolute"><parent link="a"/><child link="a"/>
        <limit lower="0" upper="1" velocity="1" effort="1"/></joint></robot>"#;
    let err = Robot::from_urdf_str(
        text,
        "generated robot",
        Path::new("."),
        &LoadOptions::default(),
    )
    .unwrap_err();
    assert!(matches!(*err.kind, RobotErrorKind::SelfJoint { .. }));
    assert!(
        err.to_string().starts_with("generated robot: joint `j`"),
        "{err}"
    );
    let err = Robot::from_urdf_str(
        "<robot name=\"r\"/>",
        "empty",
        Path::new("."),
        &LoadOptions::default(),
    )
    .unwrap_err();
    assert!(matches!(*err.kind, RobotErrorKind::NoLinks), "{err}");
}

/// A scratch directory unique to this test process.
fn scratch(test: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("servo-robot-{test}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// A sparse file of `bytes` zeros: its size without writing it.
fn sized_file(path: &Path, bytes: u64) {
    std::fs::File::create(path).unwrap().set_len(bytes).unwrap();
}

#[test]
fn a_robot_file_over_the_size_limit_is_refused_naming_the_file_and_the_limit() {
    let file = scratch("big-urdf").join("huge.urdf");
    sized_file(&file, servo_robot::MAX_ROBOT_FILE_BYTES + 1);
    let err = Robot::from_file(&file, &LoadOptions::default()).unwrap_err();
    let message = err.to_string();
    assert!(
        matches!(*err.kind, RobotErrorKind::TooLarge { .. }),
        "{message}"
    );
    for part in [
        "huge.urdf",
        "67108864 bytes (64 MiB)",
        "check that the path",
    ] {
        assert!(message.contains(part), "no `{part}` in: {message}");
    }
}

#[test]
fn a_mesh_file_over_the_size_limit_is_refused_naming_the_mesh_and_the_limit() {
    let dir = scratch("big-mesh");
    sized_file(&dir.join("huge.stl"), servo_robot::MAX_MESH_FILE_BYTES + 1);
    let urdf = std::fs::read_to_string(broken("corrupt_mesh.urdf"))
        .unwrap()
        .replace("corrupt.stl", "huge.stl");
    std::fs::write(dir.join("huge_mesh.urdf"), urdf).unwrap();
    let options = LoadOptions::default().with_meshes(MeshLoading::Required);
    let err = Robot::from_file(dir.join("huge_mesh.urdf"), &options).unwrap_err();
    let message = err.to_string();
    assert!(
        matches!(*err.kind, RobotErrorKind::Mesh { .. }),
        "{message}"
    );
    for part in [
        "huge.stl",
        "268435457 bytes",
        "268435456 bytes (256 MiB)",
        "simplify the mesh",
    ] {
        assert!(message.contains(part), "no `{part}` in: {message}");
    }
}

/// A binding of the reserved prefix `xmlns` made urdf-rs's XML writer panic
/// (the fuzz target `urdf` found it); it is a parse error naming the file.
#[test]
fn a_reserved_namespace_binding_is_a_parse_error_not_a_panic() {
    let text =
        r#"<robot name="r" xmlns:xmlns="http://www.ros.org/wiki/xacro"><link name="a"/></robot>"#;
    let err = Robot::from_urdf_str(
        text,
        "reserved.urdf",
        Path::new("."),
        &LoadOptions::default().with_meshes(MeshLoading::Skip),
    )
    .expect_err("refused");
    assert!(matches!(*err.kind, RobotErrorKind::Parse(_)), "{err}");
    let message = err.to_string();
    assert!(
        message.contains("reserved.urdf") && message.contains("xmlns:xmlns"),
        "{message}"
    );
}
