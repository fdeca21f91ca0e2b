//! Resolved-rate IK: a desired base-frame twist of the tip origin to joint
//! velocities, every control tick.

use crate::dls::{damped_least_squares, Damping, SingularityMeasures};
use crate::error::KinematicsError;
use crate::SerialChain;
use nalgebra::{Isometry3, Matrix6xX, Vector3, Vector6};

/// Relative margin kept from a binding limit, so that round-off in the
/// caller's `q + qdot T` (a few units of 1e-16) cannot carry a joint past it.
pub const LIMIT_MARGIN: f64 = 1e-12;

/// Which constraint set the uniform scale of a [`RateSolution`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LimitedBy {
    /// No limit binds: `scale == 1`.
    Nothing,
    /// Joint `joint` is at its speed limit.
    Velocity {
        /// Index of the joint into [`SerialChain::joints`].
        joint: usize,
    },
    /// Joint `joint` reaches a position limit at the end of the horizon.
    Position {
        /// Index of the joint into [`SerialChain::joints`].
        joint: usize,
    },
}

/// The joint velocities for one twist, and what shaped them.
#[derive(Debug, Clone, PartialEq)]
pub struct RateSolution<'a> {
    /// The commanded joint velocities, `scale` times the DLS solution.
    pub qdot: &'a [f64],
    /// The uniform scale in `[0, 1]` applied to the whole DLS solution.
    pub scale: f64,
    /// The constraint that set `scale`.
    pub limited_by: LimitedBy,
    /// The DLS damping `lambda` used (0 away from singularities).
    pub lambda: f64,
    /// Singularity proximity at `q`.
    pub measures: SingularityMeasures,
    /// The tip pose at `q` (computed on the way).
    pub tip_pose: Isometry3<f64>,
}

/// The resolved-rate solver of one chain: owns the chain and its buffers so
/// that [`ResolvedRate::solve`] allocates nothing.
#[derive(Debug, Clone)]
pub struct ResolvedRate {
    chain: SerialChain,
    damping: Damping,
    period_s: f64,
    jacobian: Matrix6xX<f64>,
    qdot: Vec<f64>,
}

impl ResolvedRate {
    /// A solver for `chain` with the DLS `damping`, enforcing limits over a
    /// horizon of one control period `period_s > 0`.
    pub fn new(
        chain: SerialChain,
        damping: Damping,
        period_s: f64,
    ) -> Result<ResolvedRate, KinematicsError> {
        if !(period_s.is_finite() && period_s > 0.0) {
            return Err(KinematicsError::BadParameter {
                parameter: "control period_s",
                value: period_s,
                expected: "finite and > 0",
            });
        }
        let n = chain.dof();
        Ok(ResolvedRate {
            chain,
            damping,
            period_s,
            jacobian: Matrix6xX::zeros(n),
            qdot: vec![0.0; n],
        })
    }

    /// The chain this solver drives.
    pub fn chain(&self) -> &SerialChain {
        &self.chain
    }

    /// The DLS damping schedule.
    pub fn damping(&self) -> &Damping {
        &self.damping
    }

    /// The control period `T` (s): the horizon over which position limits hold.
    pub fn period_s(&self) -> f64 {
        self.period_s
    }

    /// Joint velocities that move the tip origin with the base-frame twist
    /// `[v; w]` from the measured configuration `q`.
    ///
    /// 1. `qdot_dls` = damped least squares on the tip-origin Jacobian
    ///    ([`damped_least_squares`]).
    /// 2. One scale `s` in `[0, 1]`, the largest for which, for every joint,
    ///    `|s qdot_k| <= velocity_k` (velocity limits first) and
    ///    `q_k + s qdot_k T` stays in `[lower_k, upper_k]` (position limits
    ///    over the horizon `T`), each less [`LIMIT_MARGIN`]. A joint already
    ///    past a limit has no room towards it (s = 0 if it would go further
    ///    out) and may move back freely.
    /// 3. `qdot = s qdot_dls`: the direction of the commanded motion is kept,
    ///    only its speed is reduced. `limited_by` names the joint and the
    ///    constraint that set `s` (on a tie, the first found: velocity, then
    ///    position, joints in order).
    pub fn solve(
        &mut self,
        q: &[f64],
        twist: &Vector6<f64>,
    ) -> Result<RateSolution<'_>, KinematicsError> {
        let tip_pose = self
            .chain
            .jacobian(q, &Vector3::zeros(), &mut self.jacobian)?;
        let report = damped_least_squares(&self.jacobian, twist, &self.damping, &mut self.qdot)?;

        let keep = 1.0 - LIMIT_MARGIN;
        let mut scale = 1.0;
        let mut limited_by = LimitedBy::Nothing;
        for (k, (joint, &rate)) in self.chain.joints().iter().zip(&self.qdot).enumerate() {
            let allowed = joint.limits.velocity / rate.abs() * keep;
            if allowed < scale {
                scale = allowed;
                limited_by = LimitedBy::Velocity { joint: k };
            }
        }
        for (k, ((joint, &rate), &qk)) in self
            .chain
            .joints()
            .iter()
            .zip(&self.qdot)
            .zip(q)
            .enumerate()
        {
            let room = if rate > 0.0 {
                joint.limits.upper - qk
            } else if rate < 0.0 {
                qk - joint.limits.lower
            } else {
                continue;
            };
            let allowed = room.max(0.0) / (rate.abs() * self.period_s) * keep;
            if allowed < scale {
                scale = allowed;
                limited_by = LimitedBy::Position { joint: k };
            }
        }
        for rate in &mut self.qdot {
            *rate *= scale;
        }
        Ok(RateSolution {
            qdot: &self.qdot,
            scale,
            limited_by,
            lambda: report.lambda,
            measures: report.measures,
            tip_pose,
        })
    }
}
