//! The crate's errors.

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
}
