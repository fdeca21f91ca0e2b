//! Actuate and advance: the period's physics steps, each one a servo update
//! (the commanded joint velocities rate-limited and integrated into the
//! reference the joint motors track) followed by a Rapier step. A following
//! error stops the period at the step where it appears, as a fault; a link
//! touching the plate at the end of the period is a `collision` fault.

use super::judge::RunStatistics;
use super::run::Run;
use crate::summary::{Fault, FaultKind};

impl Run<'_> {
    /// Advances the camera period that starts at `t_frame`; `time` becomes the
    /// servo time after the last step taken. Returns the fault that cut the
    /// period short, or the collision at its end, if any.
    pub(crate) fn actuate(
        &mut self,
        t_frame: f64,
        time: &mut f64,
        stats: &mut RunStatistics,
    ) -> Option<Fault> {
        let result = self.plant.advance(self.steps_per_frame, self.dt, stats);
        let steps = match &result {
            Ok(()) => self.steps_per_frame,
            Err(fault) => fault.steps_done,
        };
        *time = t_frame + steps as f64 * self.dt;
        let Err(fault) = result else {
            let link = self.plant.plate_contact()?;
            return Some(Fault {
                kind: FaultKind::Collision,
                time_s: *time,
                detail: format!(
                    "link `{}` touches the target plate",
                    self.sim.robot.links[link].name
                ),
            });
        };
        let joint = &self.sim.chain.chain.joints()[fault.error.joint].name;
        Some(Fault {
            kind: FaultKind::FollowingError,
            time_s: *time,
            detail: format!(
                "joint `{joint}`: |q_ref - q| = {:.4} rad above {}",
                fault.error.error_rad, self.config.servo.following_error_rad
            ),
        })
    }
}
