//! Control: the 2.5D error system, the robust visual servo law of the paper
//! (eqs. 17-52, as corrected in DESIGN.md, "The paper, equation by equation"),
//! a sampling-aware gain check, baseline laws behind the same [`Controller`]
//! trait, a ground-truth [`evaluator`] that no controller can reach, and an
//! [`ideal_loop`] (a freely moving flange, exact kinematics) for checking the
//! theory in isolation from an arm.
//!
//! Pure f64 mathematics on nalgebra: no physics, no recording, no I/O.
//!
//! Frames: `R` maps F* to F, `e_w = log R`; controllers return the twist of the
//! flange in the robot base frame (`v_e` the velocity of the flange origin).
//!
//! Public API, by layer:
//! - [`Measurement`] (what a controller may see) and [`ReferenceFeature`]; the
//!   [`Controller`] trait (`name`, `validate`, `compute -> EndEffectorTwist`).
//! - [`perception`]: [`Perceiver::perceive`], the one path from a frame's pixels to a
//!   [`Measurement`] (believed intrinsics, tracker, taught image) -> [`Perceived`].
//! - [`error_system`]: `rotation_error` (17), `translation_error` (21)-(24), `l_v` (30),
//!   `l_vw` (31), `l_w` (32)-(33), `f_bound` (41), `rho` (43), `rho_prime`, `open_loop_rates` (28)-(29).
//! - [`Robust25D`] (39)-(42) with [`RobustConfig`] = [`RobustGains`] + [`RobustBounds`] +
//!   optional [`SampledLoop`] (camera period, latency, the [`actuator`]'s servos); [`check_gains`] /
//!   [`largest_certified_gains`] / [`fastest_certified_gains`] return a [`Certificate`] (lambda_0, convergence time,
//!   margins, [`Coverage`]: what is proven, what heuristic, what not covered, warnings)
//!   or a typed refusal.
//! - Baselines: [`Classic25D`], [`Ibvs`] ([`InteractionAt`]), [`Pbvs`].
//! - [`evaluator`]: [`Truth`] (ground truth, never given to a controller), [`Envelope`],
//!   [`Evaluator::observe`] -> [`Evaluation`] (V, envelopes, pose errors, assumptions).
//! - [`ideal_loop`]: `Scene` + `Timing` (zero-order hold at a camera period, or RK4
//!   continuous) + `Perception` (exact, or the vision tracker through a [`Perceiver`]) + a controller ->
//!   `IdealLoop::step() -> Snapshot`; `truth()`, `measure()`, `camera()`, `flange()`.

#![warn(missing_docs)]
// Negated comparisons (`!(x > 0.0)`) are deliberate: they reject NaN too.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

pub mod actuator;
pub mod baselines;
pub mod controller;
pub mod error_system;
pub mod evaluator;
pub mod ideal_loop;
pub mod measurement;
pub mod perception;
pub mod robust;

pub use actuator::{
    displacement_weights, mixed_loop_limit, servo_loop_limit, soft_start_frames, ServoActuator,
    ServoResponse, SoftStart, TwistHold,
};
pub use baselines::{Classic25D, Ibvs, InteractionAt, Pbvs};
pub use controller::{Controller, Validation};
pub use evaluator::{Assumptions, Envelope, Evaluation, Evaluator, LoopTiming, Truth};
pub use measurement::{EndEffectorTwist, FeatureObservation, Measurement, ReferenceFeature};
pub use perception::{Perceived, Perceiver, PerceptionError, TaughtFeature};
pub use robust::{
    check_gains, delayed_loop_limit, fastest_certified_gains, largest_certified_gains,
    minimum_k_n1, ramped_loop_limit, Certificate, CertifiedGains, Claim, Coverage, Robust25D,
    RobustBounds, RobustConfig, RobustGains, SampledLoop, SampledMargins, ServoClaim, ServoMargins,
    NOT_MODELLED, NOT_MODELLED_WITH_SERVOS, RATE_FRACTION,
};

/// Everything that can go wrong in configuring or running a law.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ControlError {
    /// A gain or bound outside its domain.
    #[error("{name} = {value}: {requirement}")]
    InvalidParameter {
        /// The parameter.
        name: &'static str,
        /// Its value.
        value: f64,
        /// What it must satisfy.
        requirement: String,
    },
    /// `theta_0_max >= 90 deg`: `(R_off + R_off^T)/2` need not be positive definite (eq. 64).
    #[error(
        "theta_0_max = {theta0_max_deg:.3} deg: the mount-rotation bound must be below 90 deg \
         (eq. 64: lambda_1 = cos(theta_0_max) must be positive); calibrate the mount to within 90 deg"
    )]
    MountBoundTooLarge {
        /// The bound, degrees.
        theta0_max_deg: f64,
    },
    /// `k_n1` at or below the derived minimum `1 / (4 lambda_1^2 k_w)`.
    #[error(
        "k_n1 = {k_n1} is not above the derived minimum 1/(4 cos^2(theta_0_max) k_w) = {minimum:.6} \
         (theta_0_max = {theta0_max_deg:.3} deg, k_w = {k_w}); choose k_n1 > {minimum:.6}"
    )]
    DampingGainTooSmall {
        /// The gain given.
        k_n1: f64,
        /// The derived minimum.
        minimum: f64,
        /// The rotational gain it was derived for.
        k_w: f64,
        /// The mount bound it was derived for, degrees.
        theta0_max_deg: f64,
    },
    /// The sampled-loop heuristic fails: `g T <= cos((theta_0_max + d pi) / (2d + 1))`
    /// with a zero-order hold (`cos(theta_0_max)` without latency;
    /// [`robust::delayed_loop_limit`]), `g T <= tan((pi/2 - theta_0_max) / (2d + 2))`
    /// with a ramp ([`robust::ramped_loop_limit`]).
    #[error(
        "sampled loop: the {which} loop gain {loop_gain:.4} 1/s times the camera period {camera_period_s:.6} s \
         is g T = {product:.4}, above the heuristic bound {bound} = {limit:.6} (theta_0_max = {theta0_max_deg:.3} deg, \
         latency d = {latency_frames} frames{hold}; half the exact stability limit of the frozen delayed loop); \
         lower the gains or the latency, or use a camera period of at most {max_period_s:.6} s"
    )]
    SampledLoopTooFast {
        /// "translational" or "rotational".
        which: &'static str,
        /// The loop gain, 1/s.
        loop_gain: f64,
        /// The camera period, s.
        camera_period_s: f64,
        /// `g T`.
        product: f64,
        /// The heuristic bound on `g T`.
        limit: f64,
        /// The bound, degrees.
        theta0_max_deg: f64,
        /// The latency the bound models, frames.
        latency_frames: usize,
        /// The bound's formula for the hold modelled (`TwistHold::bound_formula`).
        bound: &'static str,
        /// How the hold is named (`TwistHold::note`).
        hold: &'static str,
        /// The longest period these gains allow, s.
        max_period_s: f64,
    },
    /// A measurement that a law cannot use.
    #[error("bad measurement: {0}")]
    BadMeasurement(String),
    /// The configured reference feature is not in the measurement.
    #[error("the reference feature {id} is not in the measurement; choose a tracked feature")]
    MissingFeature {
        /// The missing ID.
        id: u32,
    },
    /// The measurement falls outside what the gains were checked for.
    #[error("outside the validated configuration: {0}")]
    OutsideValidatedConfiguration(String),
    /// The IBVS interaction matrix is (nearly) rank deficient.
    #[error(
        "interaction matrix is singular (condition number {condition}); the points are degenerate"
    )]
    SingularInteraction {
        /// Largest over smallest singular value.
        condition: f64,
    },
}

/// A gain or bound that must be finite and strictly positive.
pub(crate) fn positive(name: &'static str, value: f64) -> Result<(), ControlError> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(ControlError::InvalidParameter {
            name,
            value,
            requirement: "must be finite and positive".into(),
        })
    }
}
