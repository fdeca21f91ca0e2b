//! Command: the controller turns the measurement into an end-effector twist.
//! A twist that is not finite, or an error, is a fault; a dropped or rejected
//! frame never reaches this stage, so the twist in force is held.

use servo_control::{Controller, Perceived};

use super::run::{controller_fault, Run, TickRecord};
use crate::summary::{Fault, FaultKind};

impl Run<'_> {
    pub(crate) fn command(
        &mut self,
        controller: &mut dyn Controller,
        perceived: &Perceived,
        record: &mut TickRecord,
        t_frame: f64,
    ) {
        match controller.compute(&perceived.measurement) {
            Ok(twist) if twist.is_finite() => self.twist = twist,
            Ok(_) => {
                record.fault = Some(Fault {
                    kind: FaultKind::Controller,
                    time_s: t_frame,
                    detail: format!(
                        "controller `{}` returned a non-finite twist",
                        controller.name()
                    ),
                })
            }
            Err(e) => record.fault = Some(controller_fault(controller.name(), &e, t_frame)),
        }
    }
}
