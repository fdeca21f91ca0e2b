//! Kinematics of serial chains: the chain type, forward kinematics, the
//! geometric Jacobian, damped resolved-rate IK with uniform limit scaling, and
//! pose IK.
//!
//! Pure f64 mathematics on nalgebra: no I/O. The `robot` crate builds a
//! [`SerialChain`] from URDF files; [`dh`] builds one from a DH table.
//!
//! Conventions: SI units (rad, m), every pose and twist in the chain's base
//! frame, twists stacked linear then angular, `[v; w]`.

mod chain;
pub mod dh;
mod dls;
mod error;
mod fk;
mod pose;
mod rate;

pub use chain::{ChainError, Joint, JointKind, JointLimits, SerialChain};
pub use dls::{
    damped_least_squares, singularity_measures, Damping, DlsReport, SingularityMeasures,
    MIN_SIGMA_THRESHOLD,
};
pub use error::KinematicsError;
pub use pose::{PoseIk, PoseIkConfig, PoseIkError, PoseIkSolution, DAMPING_FADE_ERROR};
pub use rate::{LimitedBy, RateSolution, ResolvedRate, LIMIT_MARGIN};
