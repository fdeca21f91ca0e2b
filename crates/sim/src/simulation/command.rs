//! Command: what the controller answered becomes the twist in force, or a
//! fault. A twist that is not finite, or an error, is a fault; a frame without
//! a measurement holds the twist in force. Over the first frames a soft start
//! scales the twist (`Simulation::soft_start`: certified gains at the
//! velocity interface; one frame, no scaling, otherwise).

use servo_control::{ControlError, EndEffectorTwist};

use super::run::Run;
use super::tick::Command;
use crate::summary::{Fault, FaultKind};

impl Run {
    /// Takes `command` from the controller named `controller` at tick time `t_frame`.
    pub(crate) fn command(
        &mut self,
        controller: &str,
        command: Command,
        t_frame: f64,
    ) -> Result<(), Fault> {
        let fault = |kind, detail| Fault {
            kind,
            time_s: t_frame,
            detail,
        };
        match command {
            Command::Twist(twist) if twist.is_finite() => {
                let scale = self.soft_start.factor(self.commanded_frames);
                self.commanded_frames += 1;
                self.twist = EndEffectorTwist {
                    linear: twist.linear * scale,
                    angular: twist.angular * scale,
                };
                Ok(())
            }
            Command::Twist(_) => Err(fault(
                FaultKind::Controller,
                format!("controller `{controller}` returned a non-finite twist"),
            )),
            Command::Hold => Ok(()),
            Command::Refused(ControlError::MissingFeature { id }) => Err(fault(
                FaultKind::FeaturesLost,
                format!("the controller's feature {id} is not visible"),
            )),
            Command::Refused(error) => Err(fault(
                FaultKind::Controller,
                format!("controller `{controller}`: {error}"),
            )),
            Command::Failed(detail) => Err(fault(
                FaultKind::Controller,
                format!("controller `{controller}`: {detail}"),
            )),
        }
    }
}
