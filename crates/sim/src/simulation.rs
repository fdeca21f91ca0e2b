//! The teach-and-servo loop, one file per stage of a control tick (the way
//! Rapier splits `physics_pipeline/`): a [`Simulation`] built from a scenario
//! runs any [`Controller`] and returns the [`RunSummary`], or hands the run to
//! a caller one camera frame at a time ([`Stepper`]).
//!
//! A run (DESIGN.md, "Teach then servo"):
//! 1. `setup`: the robot file, the chain, and the desired and initial joint
//!    values (a camera placement is solved by pose IK with the true mount).
//! 2. `teach`: the arm settles at the desired configuration; `teach_frames`
//!    noisy frames are averaged into p*; the taught pose is the true camera pose
//!    at the last teach frame. The arm is then placed at the initial
//!    configuration and settles again.
//! 3. Servoing, one tick per camera period T, tick k at t = k T, in the order
//!    written once in `stepper.rs`. [`Stepper::perceive`]:
//!    - `capture`: the camera images the target from the true pose and the
//!      frame is stamped with its capture time and the encoder R_0 of that
//!      instant; latency and drops decide which frame (if any) is delivered;
//!    - `perceive`: the delivered frame goes through the one path from image
//!      points to a [`servo_control::Measurement`] (the control crate's
//!      `Perceiver`, shared with its ideal loop), and returns it, a rejection
//!      or a fault.
//!
//!    Then [`Stepper::act`], with the controller's [`Command`]:
//!    - `command`: the answer becomes the twist in force, or a fault; a frame
//!      without a measurement holds the last twist;
//!    - `resolve_rates`: the plant's resolved-rate IK turns the twist into
//!      joint velocities (limits over one period), checked for joint limits and
//!      singularities;
//!    - `judge`: the convergence window (`convergence`) and the stop decision;
//!    - `actuate`: the period's physics steps under the joint servos;
//!    - `snapshot`: the tick's snapshot goes to the observers (`observer_set`;
//!      a failing observer stops the run there, as a fault), and the run's
//!      `statistics` take it.
//!
//!    Each stage returns its result or a `Fault`; the tick builds its record
//!    from the returned values.
//! 4. `safe_stop`: after a fault the arm is stepped under the servo hold
//!    until it is at rest (every |qdot| < 1e-3 rad/s), for at most 2 s.
//! 5. [`Stepper::finish`]: the run's statistics build the summary.
//!
//! The [`plant`] hides whether the arm is simulated (Rapier, servos, IK) or an
//! ideal flange moves exactly as commanded (kinematic mode): no stage matches
//! on the plant kind.

mod actuate;
#[cfg(test)]
mod camera_tests;
mod capture;
mod certify;
#[cfg(test)]
mod certify_tests;
mod command;
mod convergence;
mod drive;
mod error;
mod judge;
mod law_checks;
#[cfg(test)]
mod loop_tests;
mod observer_set;
mod perceive;
mod resolve_rates;
mod resolved;
mod run;
mod safe_stop;
mod setup;
mod snapshot;
mod statistics;
mod stepper;
#[cfg(test)]
mod stepper_tests;
mod stop_flag;
mod teach;
mod tick;
mod total_envelope;
mod view;

pub use convergence::ConvergenceWindow;
pub use error::{SimError, StepError};
pub use resolved::Simulation;
pub use safe_stop::{REST_SPEED_RAD_S, SAFE_STOP_MAX_S};
pub use statistics::FINAL_WINDOW_S;
pub use stepper::{Observation, Stepper, Tick};
pub use stop_flag::StopFlag;
pub use teach::SharedTeach;
pub use tick::{Command, Verdict};
pub use view::CameraView;
