//! servo-sim: the sandbox. The only crate that knows Rapier and parry.
//!
//! It builds a Rapier multibody world from the `robot` crate's model, drives
//! the joints through velocity-interface servos, captures the target with a
//! flange camera, and runs the teach-and-servo loop of DESIGN.md with any
//! controller, ending in a [`RunSummary`]. Scenarios are the `servo-scenario`
//! crate's, re-exported as [`scenario`].

#![warn(missing_docs)]

pub mod bench;
mod convert;
pub mod observe;
pub mod plant;
pub mod sensor;
pub mod simulation;
pub mod summary;

#[cfg(test)]
mod test_support;

pub use servo_control::Measurement;
pub use servo_scenario as scenario;
pub use servo_scenario::{Config, LoadedScenario, Scenario, ScenarioError};
pub use servo_vision::RgbImage;
pub use simulation::{SharedTeach, SimError, Simulation, StopFlag};
pub use summary::{Fault, FaultKind, RunSummary, StopReason};
