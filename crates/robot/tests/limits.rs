//! `<limit>` as urdf-rs reads it for each URDF version, and what the model and
//! the chain make of it.

use std::path::Path;

use servo_robot::{LoadOptions, Robot, RobotErrorKind};

fn robot(version: &str, joint_type: &str, limit: &str) -> Result<Robot, servo_robot::RobotError> {
    let text = format!(
        r#"<robot name="r" {version}><link name="a"/><link name="b"/>
        <joint name="j" type="{joint_type}"><parent link="a"/><child link="b"/>
        <axis xyz="0 0 2"/>{limit}</joint></robot>"#
    );
    Robot::from_urdf_str(
        &text,
        "limits.urdf",
        Path::new("."),
        &LoadOptions::default(),
    )
}

#[test]
fn urdf_1_2_omitted_limits_are_none_and_infinite_in_the_chain() {
    let robot = robot(r#"version="1.2""#, "revolute", "<limit/>").unwrap();
    let limits = robot.joints[0].limits.unwrap();
    assert_eq!(
        (limits.lower, limits.upper, limits.velocity, limits.effort),
        (None, None, None, None)
    );
    let chain = robot.chain(None, None).unwrap();
    let joint = &chain.chain.joints()[0];
    assert_eq!(
        (
            joint.limits.lower,
            joint.limits.upper,
            joint.limits.velocity
        ),
        (f64::NEG_INFINITY, f64::INFINITY, f64::INFINITY)
    );
    // The axis is normalised.
    assert_eq!(joint.axis.into_inner(), nalgebra::Vector3::z());
}

#[test]
fn zero_effort_reads_as_unknown_with_a_warning() {
    let robot = robot(
        "",
        "revolute",
        r#"<limit lower="-1" upper="1" velocity="2"/>"#,
    )
    .unwrap();
    let limits = robot.joints[0].limits.unwrap();
    assert_eq!(
        (limits.lower, limits.upper, limits.velocity, limits.effort),
        (Some(-1.0), Some(1.0), Some(2.0), None)
    );
    assert_eq!(robot.warnings.len(), 1);
    assert!(robot.warnings[0].contains("`j`") && robot.warnings[0].contains("effort"));
}

#[test]
fn continuous_joints_drop_position_limits_and_may_omit_limit() {
    let robot = robot(
        "",
        "continuous",
        r#"<limit lower="-1" upper="1" effort="3" velocity="2"/>"#,
    )
    .unwrap();
    let limits = robot.joints[0].limits.unwrap();
    assert_eq!(
        (limits.lower, limits.upper, limits.velocity, limits.effort),
        (None, None, Some(2.0), Some(3.0))
    );
    let robot = robot_without_limit("continuous");
    assert!(robot.unwrap().joints[0].limits.is_none());
    // Prismatic joints need a <limit> just as revolute ones do.
    let err = robot_without_limit("prismatic").unwrap_err();
    assert!(
        matches!(
            *err.kind,
            RobotErrorKind::MissingLimit {
                joint_type: "prismatic",
                ..
            }
        ),
        "{err}"
    );
}

fn robot_without_limit(joint_type: &str) -> Result<Robot, servo_robot::RobotError> {
    robot("", joint_type, "")
}

#[test]
fn negative_velocity_is_rejected_by_name() {
    let err = robot(
        "",
        "revolute",
        r#"<limit lower="-1" upper="1" effort="3" velocity="-2"/>"#,
    )
    .unwrap_err();
    assert!(
        matches!(
            *err.kind,
            RobotErrorKind::BadLimit {
                field: "velocity",
                ..
            }
        ),
        "{err}"
    );
    assert!(err.to_string().contains("`j`"), "{err}");
}
