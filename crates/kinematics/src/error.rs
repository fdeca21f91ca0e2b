//! Errors of the runtime calls (FK, Jacobian, IK) on bad input.

use thiserror::Error;

/// A runtime input the kinematics cannot use; every variant names the element.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum KinematicsError {
    /// `q` (or a limit/seed vector) has the wrong number of entries.
    #[error("expected {expected} joint values (one per joint of the chain), got {got}")]
    WrongJointCount {
        /// The number of entries expected (the chain's joint count).
        expected: usize,
        /// The number of entries given.
        got: usize,
    },
    /// A joint position is NaN or infinite.
    #[error("joint `{joint}` has non-finite position {value}")]
    NonFiniteJointPosition {
        /// The joint's name.
        joint: String,
        /// The position given (rad or m).
        value: f64,
    },
    /// A twist component is NaN or infinite.
    #[error(
        "twist component {component} is non-finite ({value}); twists are [vx, vy, vz, wx, wy, wz]"
    )]
    NonFiniteTwist {
        /// The component: `"vx"`, `"vy"`, `"vz"` (m/s) or `"wx"`, `"wy"`, `"wz"` (rad/s).
        component: &'static str,
        /// The value given.
        value: f64,
    },
    /// A point or pose given to the kinematics is NaN or infinite.
    #[error("the {what} is non-finite")]
    NonFinite {
        /// The input, e.g. `"pose IK target"` or `"Jacobian"`.
        what: &'static str,
    },
    /// A configuration value outside its domain.
    #[error("{parameter} = {value} is invalid: expected {expected}")]
    BadParameter {
        /// The parameter, e.g. `"control period_s"`.
        parameter: &'static str,
        /// The value given.
        value: f64,
        /// The domain it must lie in.
        expected: &'static str,
    },
}
