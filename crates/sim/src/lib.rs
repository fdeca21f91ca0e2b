//! servo-sim: the sandbox. The only crate that knows Rapier and parry.
//!
//! It builds a Rapier multibody world from the `robot` crate's model, drives
//! the joints through velocity-interface servos, captures the target with a
//! flange camera, and runs the teach-and-servo loop of DESIGN.md with any
//! controller, ending in a [`RunSummary`].

pub mod camera;
#[allow(dead_code)] // used by the world builder, which lands with the robot crate
mod convert;
pub mod scenario;
pub mod servo;
pub mod summary;

pub use scenario::{LoadedScenario, Scenario, ScenarioError};
pub use summary::{Fault, FaultKind, RunSummary, StopReason};
