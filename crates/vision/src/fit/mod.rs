//! The fits of one frame's motion to the points, by concern:
//!
//! - `projection.rs`: the model both fits share, a desired point through
//!   `H = R + x_h n*^T` (eq. 13) and the projection (eqs. 3-4, 9), and its cost;
//! - `fixed_normal.rs`: the 6-parameter fit of `(R, x_h)` with `n*` held fixed,
//!   and its information matrix;
//! - `gate.rs`: that fit with a residual gate, which rejects outliers;
//! - `free_normal.rs`: the normal set free: the 8-parameter linearization of
//!   `(R, x_h, n*)`, the observability of `n*` (its standard error in one
//!   frame), and the 8-parameter fit with a Gaussian prior on `n*`;
//! - `belief.rs`: the running estimate of a branch's constant normal over
//!   frames (an information filter on `n*`), which the tracker keeps per branch.
//!
//! The small factorizations they use live in `linalg.rs`, the
//! Levenberg-Marquardt driver in `optimize.rs`.

mod belief;
mod fixed_normal;
mod free_normal;
mod gate;
mod projection;

pub use fixed_normal::{
    fit_fixed_normal, fixed_normal_information, FixedNormalFit, MAX_FIT_ITERATIONS,
};
pub use free_normal::normal_standard_error;
pub use gate::MIN_INLIERS;

pub(crate) use belief::NormalBelief;
pub(crate) use fixed_normal::{absorbed_in_common, masked_cost};
pub(crate) use free_normal::masked_normal_standard_error;
pub(crate) use gate::{gated_fit, GateSettings, GateWork};
