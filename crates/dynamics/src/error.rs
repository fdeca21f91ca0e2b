//! The crate's errors.

use servo_kinematics::KinematicsError;
use thiserror::Error;

/// What a dynamics model refuses.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum DynamicsError {
    /// A body's mass or inertia is not physical.
    #[error("{body}: {why}")]
    BadInertia {
        /// The body (a link, a joint's body or the payload).
        body: String,
        /// What is wrong.
        why: String,
    },
    /// One inertia per joint of the chain is needed.
    #[error("{bodies} body inertias for a chain of {joints} joints: expected one per joint")]
    BodyCount {
        /// Inertias given.
        bodies: usize,
        /// Joints of the chain.
        joints: usize,
    },
    /// A scale of the believed parameters is not positive and finite.
    #[error("believed {what} scale {value}: expected finite and > 0")]
    BadScale {
        /// `mass` or `inertia`.
        what: &'static str,
        /// The scale given.
        value: f64,
    },
    /// A gravity vector with a non-finite component.
    #[error("gravity {0:?} m/s^2: expected finite components")]
    BadGravity([f64; 3]),
    /// A joint vector of the wrong length.
    #[error("{what}: expected {expected} values (one per joint), got {got}")]
    WrongLength {
        /// `q`, `qdot` or `qddot`.
        what: &'static str,
        /// The chain's joint count.
        expected: usize,
        /// Values given.
        got: usize,
    },
    /// A joint value that is NaN or infinite.
    #[error("{what} of joint `{joint}` is {value}: expected finite")]
    NonFinite {
        /// `q`, `qdot` or `qddot`.
        what: &'static str,
        /// The joint.
        joint: String,
        /// The value given.
        value: f64,
    },
    /// A tracking gain that is not positive and finite.
    #[error("tracking gain {0} 1/s: expected finite and > 0")]
    BadGain(f64),
    /// A parameter outside its range.
    #[error("{what} {value}: expected {expected}")]
    BadParameter {
        /// The parameter.
        what: &'static str,
        /// The value given.
        value: f64,
        /// Its range.
        expected: &'static str,
    },
    /// A coupling damping that does not dominate the coupling it must.
    #[error(
        "coupling_damping_s (k_d) = {value_s} s: the backstepping proof needs k_d above \
         max(1/(4 c_w), 1/(6 c_v)) = {minimum_s} s for the kinematic law's rates; raise it"
    )]
    CouplingDampingTooSmall {
        /// The damping given, s.
        value_s: f64,
        /// The least the conditions allow (exclusive), s.
        minimum_s: f64,
    },
    /// A law that needs a square Jacobian on another chain.
    #[error("the backstepping law needs 6 joints (a square Jacobian); the chain has {joints}")]
    NotSixJoints {
        /// The chain's joint count.
        joints: usize,
    },
    /// The kinematics refused an input.
    #[error(transparent)]
    Kinematics(#[from] KinematicsError),
}
