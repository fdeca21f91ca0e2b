//! The teach-and-servo loop, one file per stage of a control tick (the way
//! Rapier splits `physics_pipeline/`): a [`Simulation`] built from a scenario
//! runs any [`Controller`] and returns the [`RunSummary`].
//!
//! A run (DESIGN.md, "Teach then servo"):
//! 1. `setup`: the robot file, the chain, and the desired and initial joint
//!    values (a camera placement is solved by pose IK with the true mount).
//! 2. `teach`: the arm settles at the desired configuration; `teach_frames`
//!    noisy frames are averaged into p*; the taught pose is the true camera pose
//!    at the last teach frame. The arm is then placed at the initial
//!    configuration and settles again.
//! 3. Servoing, one tick per camera period T, tick k at t = k T:
//!    - `capture`: the camera images the target from the true pose and the
//!      frame is stamped with its capture time and the encoder R_0 of that
//!      instant; latency and drops decide which frame (if any) is delivered;
//!    - `perceive`: the delivered frame goes through the one path from image
//!      points to a [`servo_control::Measurement`] (the control crate's
//!      `Perceiver`, shared with its ideal loop);
//!    - `command`: the controller turns the measurement into a twist; a
//!      dropped or rejected frame holds the last twist;
//!    - `resolve_rates`: the plant's resolved-rate IK turns the twist into
//!      joint velocities (limits over one period);
//!    - `judge`: the convergence window and the stop decision;
//!    - `actuate`: the period's physics steps under the joint servos;
//!    - `observe`: the tick's snapshot goes to the observers (a failing
//!      observer stops the run there, as a fault).
//! 4. `safe_stop`: after a fault the arm is stepped under the servo hold
//!    until it is at rest (every |qdot| < 1e-3 rad/s), for at most 2 s.
//! 5. `judge`: the run's statistics build the summary.
//!
//! The [`plant`] hides whether the arm is simulated (Rapier, servos, IK) or an
//! ideal flange moves exactly as commanded (kinematic mode): no stage matches
//! on the plant kind.

mod actuate;
#[cfg(test)]
mod camera_tests;
mod capture;
mod command;
mod judge;
mod observe;
mod perceive;
pub mod plant;
mod resolve_rates;
mod run;
mod safe_stop;
mod setup;
mod teach;
#[cfg(test)]
mod tests;
mod view;

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

use servo_control::{ControlError, Controller};
use servo_robot::{Robot, RobotChain};
use servo_scenario::{Config, LoadedScenario, Scenario, ScenarioError};

use crate::observe::Observer;
use crate::summary::RunSummary;
use crate::world::WorldError;

pub use judge::{ConvergenceWindow, FINAL_WINDOW_S};
pub use safe_stop::{REST_SPEED_RAD_S, SAFE_STOP_MAX_S};
pub use view::CameraView;

/// Everything that stops a run from starting: all of it is the user's input.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// The scenario file, an override or a value.
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
    /// The robot file.
    #[error("robot.file: {0}")]
    Robot(#[from] servo_robot::RobotError),
    /// The robot model cannot be simulated.
    #[error("robot: {0}")]
    World(#[from] WorldError),
    /// The camera view cannot be rendered (the renderer refused the model or a mesh).
    #[error("camera: {0}")]
    Render(#[from] crate::render::RenderError),
    /// A controller's own validation refused its configuration.
    #[error("controller: {0}")]
    Controller(#[from] ControlError),
    /// A placement, a servo array or the chain does not fit the robot.
    #[error("{key}: {message}")]
    Placement {
        /// The dotted key.
        key: String,
        /// What is wrong and what is allowed.
        message: String,
    },
    /// The desired image cannot be taught.
    #[error("desired: {0}")]
    Teach(String),
    /// An observer failed before the run started or after it ended.
    #[error("{message}")]
    Observer {
        /// `observer: error`.
        message: String,
    },
}

/// A shared flag that asks a running simulation to stop (SIGINT handlers set it).
#[derive(Debug, Clone, Default)]
pub struct StopFlag(Arc<AtomicBool>);

impl StopFlag {
    /// A flag that nobody has raised.
    pub fn new() -> Self {
        Self::default()
    }
    /// Ask the run to stop at the end of the current tick (`stop_reason: interrupted`).
    pub fn request(&self) {
        self.0.store(true, Ordering::SeqCst);
    }
    /// Whether a stop was asked for.
    pub fn is_requested(&self) -> bool {
        self.0.load(Ordering::SeqCst)
    }
}

/// A scenario resolved against its robot: ready to run any controller.
pub struct Simulation {
    loaded: LoadedScenario,
    robot: Robot,
    chain: RobotChain,
    base: usize,
    tip: usize,
    desired_q: Vec<f64>,
    initial_q: Vec<f64>,
}

impl Simulation {
    /// Loads a shipped scenario or a file, applies `--set` overrides, resolves it.
    pub fn load(name_or_path: &str, overrides: &[String]) -> Result<Simulation, SimError> {
        Simulation::new(servo_scenario::load(name_or_path, overrides)?)
    }

    /// The validated configuration.
    pub fn config(&self) -> &Config {
        &self.loaded.config
    }

    /// The flat scenario (what `servo scenario print` shows).
    pub fn scenario(&self) -> &Scenario {
        &self.loaded.scenario
    }

    /// The scenario as loaded, with its overrides.
    pub fn loaded(&self) -> &LoadedScenario {
        &self.loaded
    }

    /// The robot model.
    pub fn robot(&self) -> &Robot {
        &self.robot
    }

    /// The servoed chain.
    pub fn chain(&self) -> &RobotChain {
        &self.chain
    }

    /// Joint values of the desired and initial configurations.
    pub fn configurations(&self) -> (&[f64], &[f64]) {
        (&self.desired_q, &self.initial_q)
    }

    /// The scenario's own controller (validated when the scenario was).
    pub fn controller(&self) -> Result<Box<dyn Controller + Send>, SimError> {
        let config = self.config();
        Ok(config.controller.build(
            config.camera_period_s(),
            config.camera.imperfections.latency_frames,
        )?)
    }

    /// Runs the scenario's own controller, with the bookkeeping of its law (the
    /// robust law's envelope and assumption checks).
    pub fn run_default(
        &self,
        observers: &mut [&mut dyn Observer],
        stop: &StopFlag,
    ) -> Result<RunSummary, SimError> {
        let mut controller = self.controller()?;
        let checks = run::LawChecks::of_scenario(self.config())?;
        run::Run::prepare(self)?.execute(&mut *controller, checks, observers, stop)
    }

    /// Runs `controller` (validated first) and returns the summary. A
    /// controller given here gets no law-specific checks: the envelope and the
    /// assumptions belong to the scenario's robust law alone.
    ///
    /// # Example
    ///
    /// The shipped `default` scenario on the ideal kinematic plant (no arm
    /// dynamics: a fraction of a second of wall time), servoed by its own law
    /// handed over as a user's controller would be:
    ///
    /// ```
    /// use servo_sim::{Simulation, StopFlag, StopReason};
    ///
    /// let sim = Simulation::load("default", &["mode=\"kinematic\"".to_owned()])?;
    /// let mut controller = sim.controller()?;
    /// let summary = sim.run(&mut *controller, &mut [], &StopFlag::new())?;
    /// assert_eq!(summary.stop_reason, StopReason::Converged);
    /// // The true camera pose error at the stop, against the taught pose.
    /// assert!(summary.final_error.translation_m < 1e-4);
    /// assert!(summary.robust_law.is_none(), "a given controller gets no law checks");
    /// # Ok::<(), servo_sim::SimError>(())
    /// ```
    pub fn run(
        &self,
        controller: &mut dyn Controller,
        observers: &mut [&mut dyn Observer],
        stop: &StopFlag,
    ) -> Result<RunSummary, SimError> {
        controller.validate()?;
        run::Run::prepare(self)?.execute(controller, None, observers, stop)
    }
}
