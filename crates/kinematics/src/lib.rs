//! Kinematics of serial chains: the chain type, forward kinematics, the
//! geometric Jacobian, damped resolved-rate IK with uniform limit scaling, and
//! pose IK.
//!
//! Pure f64 mathematics on nalgebra: no I/O. The `robot` crate builds a
//! [`SerialChain`] from URDF files; [`dh`] builds one from a DH table.
//!
//! Conventions: SI units (rad, m), every pose and twist in the chain's base
//! frame, twists stacked linear then angular, `[v; w]`.
//!
//! - [`SerialChain`]: joints (revolute or prismatic, origin, axis, limits) and
//!   a fixed tip transform, validated once.
//! - Forward kinematics: [`SerialChain::tip_pose`], [`SerialChain::link_frames`];
//!   the geometric Jacobian of any point fixed to the tip:
//!   [`SerialChain::jacobian`]; [`singularity_measures`] (`sigma_min`,
//!   manipulability).
//! - [`damped_least_squares`] with the [`Damping`] schedule (zero above a
//!   `sigma_min` threshold; its `|qdot|` bound is documented there).
//! - [`ResolvedRate`]: a twist to joint velocities every control tick, velocity
//!   and position limits enforced by one uniform scale.
//! - [`PoseIk`]: joint values for a target tip pose, within the limits;
//!   [`PoseIk::reach_rate`]: how often it reaches random reachable poses from one seed.
//!
//! The per-tick calls allocate nothing once their buffers are sized.
//!
//! ```
//! use nalgebra::Vector6;
//! use servo_kinematics::dh::{chain_from_dh, DhRow};
//! use servo_kinematics::{Damping, JointKind, JointLimits, LimitedBy, ResolvedRate};
//! use std::f64::consts::FRAC_PI_2;
//!
//! // The UR5's DH table (a, alpha, d).
//! let table = [
//!     (0.0, FRAC_PI_2, 0.089159),
//!     (-0.425, 0.0, 0.0),
//!     (-0.39225, 0.0, 0.0),
//!     (0.0, FRAC_PI_2, 0.10915),
//!     (0.0, -FRAC_PI_2, 0.09465),
//!     (0.0, 0.0, 0.0823),
//! ];
//! let rows: Vec<DhRow> = table
//!     .iter()
//!     .enumerate()
//!     .map(|(i, &(a, alpha, d))| DhRow {
//!         name: format!("joint_{}", i + 1),
//!         kind: JointKind::Revolute,
//!         a,
//!         alpha,
//!         d,
//!         theta: 0.0,
//!         limits: JointLimits::new(-6.28, 6.28, 3.14),
//!     })
//!     .collect();
//! let chain = chain_from_dh(&rows)?;
//!
//! let mut ik = ResolvedRate::new(chain, Damping::default(), 0.01)?;
//! let q = [0.3, -1.2, 1.4, -1.6, -1.2, 0.5];
//! let twist = Vector6::new(0.05, 0.0, -0.02, 0.0, 0.0, 0.1); // [v; w], base frame
//! let solution = ik.solve(&q, &twist)?;
//! assert_eq!(solution.limited_by, LimitedBy::Nothing);
//! assert!(solution.measures.sigma_min > 0.02);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

#![warn(missing_docs)]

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
pub use pose::{PoseIk, PoseIkConfig, PoseIkError, PoseIkSolution, ReachRate, DAMPING_FADE_ERROR};
pub use rate::{LimitedBy, RateSolution, ResolvedRate, LIMIT_MARGIN};
