//! Running a resolved scenario to its stop: the loop over the [`Stepper`],
//! with the scenario's own law or a caller's controller.

use servo_control::Controller;

use super::error::SimError;
use super::law_checks::RobustChecks;
use super::resolved::Simulation;
use super::stepper::Stepper;
use super::stop_flag::StopFlag;
use super::teach::SharedTeach;
use super::tick::Command;
use crate::observe::Observer;
use crate::summary::RunSummary;

impl Simulation {
    /// Prepares and teaches a run for the controller named `controller`, to
    /// be stepped one camera frame at a time by the caller ([`Stepper`]).
    /// The run gets no law-specific checks: the envelope and the assumptions
    /// belong to the scenario's own robust law ([`Simulation::run_default`]).
    pub fn stepper<'o>(
        &self,
        controller: &str,
        observers: Vec<Box<dyn Observer + 'o>>,
        stop: &StopFlag,
    ) -> Result<Stepper<'o>, SimError> {
        self.stepper_sharing(controller, observers, stop, &mut SharedTeach::new())
    }

    /// [`Simulation::stepper`], starting from `teach`'s taught state when it
    /// taught this scene (else teaching, and keeping the teach there), as
    /// [`Simulation::run_default_sharing`] does for the scenario's own law.
    pub fn stepper_sharing<'o>(
        &self,
        controller: &str,
        observers: Vec<Box<dyn Observer + 'o>>,
        stop: &StopFlag,
        teach: &mut SharedTeach,
    ) -> Result<Stepper<'o>, SimError> {
        Stepper::start(self, controller, None, observers, stop, teach)
    }

    /// Runs the scenario's own controller, with the bookkeeping of its law (the
    /// robust law's envelope and assumption checks).
    pub fn run_default(
        &self,
        observers: &mut [&mut dyn Observer],
        stop: &StopFlag,
    ) -> Result<RunSummary, SimError> {
        self.run_default_sharing(&mut SharedTeach::new(), observers, stop)
    }

    /// [`Simulation::run_default`], starting from `teach`'s taught state when
    /// it taught this scene (else teaching, and keeping the teach there): the
    /// laws of one sweep case teach once.
    pub fn run_default_sharing(
        &self,
        teach: &mut SharedTeach,
        observers: &mut [&mut dyn Observer],
        stop: &StopFlag,
    ) -> Result<RunSummary, SimError> {
        let mut controller = self.controller()?;
        let checks = RobustChecks::of_scenario(self.config());
        let stepper = Stepper::start(
            self,
            controller.name(),
            checks,
            boxed(observers),
            stop,
            teach,
        )?;
        drive(stepper, &mut *controller)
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
    /// // The true camera pose error at the stop, against the taught pose,
    /// // within `default`'s 1 mm: the truth agrees with the measured verdict.
    /// assert!(summary.final_error.translation_m < 1e-3);
    /// assert!(summary.true_check.converged);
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
        let stepper = self.stepper(controller.name(), boxed(observers), stop)?;
        drive(stepper, controller)
    }
}

/// The observers of a call, as the stepper holds them.
fn boxed<'o>(observers: &'o mut [&mut dyn Observer]) -> Vec<Box<dyn Observer + 'o>> {
    observers
        .iter_mut()
        .map(|o| Box::new(&mut **o) as Box<dyn Observer + 'o>)
        .collect()
}

/// Steps a run to its stop with `controller` answering every measured frame.
fn drive(stepper: Stepper<'_>, controller: &mut dyn Controller) -> Result<RunSummary, SimError> {
    stepper.drive(|measurement| Command::from(controller.compute(measurement)))
}
