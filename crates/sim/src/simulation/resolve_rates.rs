//! Resolve rates: the plant's resolved-rate IK turns the twist in force into
//! joint velocities on every tick (a held twist too), with the joint limits
//! over one camera period. A joint at its limit that the command pushes
//! further, or a Jacobian near-singular for longer than the scenario allows,
//! is a fault.

use servo_kinematics::LimitedBy;

use super::run::{Run, TickRecord};
use crate::summary::{Fault, FaultKind};

impl Run<'_> {
    pub(crate) fn resolve_rates(&mut self, record: &mut TickRecord, t_frame: f64) {
        let fault = |kind, detail| {
            Some(Fault {
                kind,
                time_s: t_frame,
                detail,
            })
        };
        let rates = match self.plant.resolve_rates(&self.twist) {
            Err(e) => {
                record.fault = fault(FaultKind::Singularity, format!("IK: {e}"));
                return;
            }
            Ok(None) => return,
            Ok(Some(rates)) => rates,
        };
        record.rates = Some(rates);
        let moving = self.twist.linear.norm() + self.twist.angular.norm() > 0.0;
        if let LimitedBy::Position { joint } = rates.limited_by {
            if rates.scale < 1e-9 && moving {
                let name = &self.sim.chain.chain.joints()[joint].name;
                record.fault = fault(
                    FaultKind::JointLimit,
                    format!("joint `{name}` is at its limit and the command pushes it further"),
                );
                return;
            }
        }
        let rule = self.config.singularity;
        if rates.sigma_min < rule.sigma_min {
            let since = *self.singular_since.get_or_insert(t_frame);
            if t_frame - since > rule.for_s {
                record.fault = fault(
                    FaultKind::Singularity,
                    format!(
                        "sigma_min = {:.3e} below {} for {:.2} s",
                        rates.sigma_min,
                        rule.sigma_min,
                        t_frame - since
                    ),
                );
            }
        } else {
            self.singular_since = None;
        }
    }
}
