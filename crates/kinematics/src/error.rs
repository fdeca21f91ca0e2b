//! Errors of the runtime calls (FK, Jacobian, IK) on bad input.

use thiserror::Error;

/// A runtime input the kinematics cannot use; every variant names the element.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum KinematicsError {
    /// `q` (or a limit/seed vector) has the wrong number of entries.
    #[error("expected {expected} joint values (one per joint of the chain), got {got}")]
    WrongJointCount { expected: usize, got: usize },
    /// A joint position is NaN or infinite.
    #[error("joint `{joint}` has non-finite position {value}")]
    NonFiniteJointPosition { joint: String, value: f64 },
    /// A twist component is NaN or infinite.
    #[error(
        "twist component {component} is non-finite ({value}); twists are [vx, vy, vz, wx, wy, wz]"
    )]
    NonFiniteTwist { component: &'static str, value: f64 },
    /// A point or pose given to the kinematics is NaN or infinite.
    #[error("the {what} is non-finite")]
    NonFinite { what: &'static str },
    /// A configuration value outside its domain.
    #[error("{parameter} = {value} is invalid: expected {expected}")]
    BadParameter {
        parameter: &'static str,
        value: f64,
        expected: &'static str,
    },
}
