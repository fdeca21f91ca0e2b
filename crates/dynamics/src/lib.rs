//! Rigid-body dynamics of serial chains, `M(q) qddot + C(q, qdot) qdot + g(q)
//! = tau`, for the controllers and certificates that need a believed model of
//! the arm (the simulator's truth is Rapier's, in `sim`).
//!
//! Pure f64 mathematics on nalgebra over `servo_kinematics`' chains: no I/O.
//! The `robot` crate builds the bodies from a URDF's inertials.
//!
//! - [`Inertia`]: mass, centre of mass and rotational inertia, validated,
//!   moved between frames and summed.
//! - [`ChainDynamics`]: one body per joint and gravity;
//!   [`ChainDynamics::inverse_dynamics`] (recursive Newton-Euler),
//!   [`ChainDynamics::mass_matrix`] (composite rigid bodies),
//!   [`ChainDynamics::coriolis_matrix`] (with `Mdot - 2 C` skew-symmetric),
//!   [`ChainDynamics::gravity_torques`]; a payload at the tip
//!   ([`ChainDynamics::with_payload`]) and believed parameter error
//!   ([`ChainDynamics::scaled`]).
//! - [`ComputedTorque`]: joint-velocity tracking on the believed model, the
//!   baseline law of the torque interface.
//! - [`Backstepping`]: integrator backstepping of the robust 2.5D law, with
//!   its [`TwistRamp`] between camera frames and its gain conditions
//!   ([`BacksteppingRates`]; docs/control-backstepping.md).

mod backstepping;
mod error;
mod inertia;
mod model;
mod spatial;
mod tracking;

pub use backstepping::{
    Backstepping, BacksteppingGains, BacksteppingRates, BacksteppingTorques, CouplingWeights,
    TwistRamp,
};
pub use error::DynamicsError;
pub use inertia::Inertia;
pub use model::{ChainDynamics, RigidBodyTerms};
pub use tracking::{ComputedTorque, IntegralReference};
