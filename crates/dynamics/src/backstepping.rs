//! Integrator backstepping of the robust 2.5D law at the torque interface
//! (docs/control-backstepping.md): the visual law's twist becomes a joint
//! velocity reference, and the torques track it while damping the coupling
//! that a tracking error adds to the visual error's Lyapunov rate.
//!
//! The law knows what a real controller measures (the encoders, the believed
//! model and kinematics, the depth ratio and image point of the reference
//! feature) and the user's bounds; the mount rotation and the desired depth,
//! which the coupling contains, it dominates by nonlinear damping.

use nalgebra::{DVector, Matrix6xX, Vector6};
use servo_kinematics::{damped_least_squares, Damping};

use crate::error::DynamicsError;
use crate::model::ChainDynamics;

/// The law's twist between camera frames, made continuous: at each frame the
/// twist ramps linearly from where it is to the new one over one camera
/// period, then holds (a first-order hold, one frame late). Its value is
/// continuous and its rate piecewise constant, so the joint velocity
/// reference it makes is differentiable between frames and the law knows the
/// derivative exactly. The ramp is part of the sampled-loop analysis
/// (docs/control-backstepping.md, "The ramp in the sampled loop").
#[derive(Debug, Clone, PartialEq)]
pub struct TwistRamp {
    from: Vector6<f64>,
    to: Vector6<f64>,
    start_s: f64,
    period_s: f64,
}

impl TwistRamp {
    /// A ramp at rest (the zero twist) over periods of `period_s` (> 0).
    pub fn new(period_s: f64) -> Result<TwistRamp, DynamicsError> {
        if !(period_s.is_finite() && period_s > 0.0) {
            return Err(DynamicsError::BadParameter {
                what: "twist ramp period",
                value: period_s,
                expected: "finite and > 0 s",
            });
        }
        Ok(TwistRamp {
            from: Vector6::zeros(),
            to: Vector6::zeros(),
            start_s: f64::NEG_INFINITY,
            period_s,
        })
    }

    /// The period a ramp lasts, s.
    pub fn period_s(&self) -> f64 {
        self.period_s
    }

    /// From time `now_s` on, ramp from the present value to `twist`.
    pub fn retarget(&mut self, now_s: f64, twist: Vector6<f64>) {
        self.from = self.at(now_s).0;
        self.to = twist;
        self.start_s = now_s;
    }

    /// The twist at `t_s` and its rate.
    pub fn at(&self, t_s: f64) -> (Vector6<f64>, Vector6<f64>) {
        let elapsed = (t_s - self.start_s) / self.period_s;
        if elapsed >= 1.0 {
            return (self.to, Vector6::zeros());
        }
        let rate = (self.to - self.from) / self.period_s;
        (self.from + (self.to - self.from) * elapsed.max(0.0), rate)
    }
}

/// What the law knows of the reference feature at the last camera frame: its
/// measured depth ratio `alpha_1 = z_1* / z_1` and `rho'` of (43) (with the
/// camera-offset term) at its measured image point and the user's bounds.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CouplingWeights {
    /// `alpha_1`, > 0.
    pub alpha: f64,
    /// `rho' >= ||z_1* L_v^-1 L_(v,w)|| + alpha_1 ||t_off||`, m.
    pub rho: f64,
}

impl CouplingWeights {
    /// Checks the weights: `alpha` finite and > 0, `rho` finite and >= 0.
    pub fn new(alpha: f64, rho: f64) -> Result<CouplingWeights, DynamicsError> {
        if !(alpha.is_finite() && alpha > 0.0) {
            return Err(DynamicsError::BadParameter {
                what: "coupling depth ratio alpha_1",
                value: alpha,
                expected: "finite and > 0",
            });
        }
        if !(rho.is_finite() && rho >= 0.0) {
            return Err(DynamicsError::BadParameter {
                what: "coupling bound rho'",
                value: rho,
                expected: "finite and >= 0 m",
            });
        }
        Ok(CouplingWeights { alpha, rho })
    }
}

/// The gains of the backstepping law.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BacksteppingGains {
    /// `k`: the tracking error `s` decays at least as `e^(-k t)` in the inertia metric, 1/s.
    pub tracking_gain_per_s: f64,
    /// `k_d`: the nonlinear damping of the coupling, s (docs/control-backstepping.md).
    pub coupling_damping_s: f64,
    /// `E_0`: the energy that counts as one unit of the visual `V` in
    /// `V_total = V + s^T M s / (2 E_0)`, J. The damping torque is
    /// `k_d E_0 J^T W J s`; `E_0` sets its size in N m s, which the physics
    /// rate bounds (docs/control-backstepping.md, "The energy scale").
    pub energy_scale_j: f64,
}

/// The certified rates of the backstepping law on top of the kinematic law's
/// (`c_w`, `c_v` and `lambda_4` of the corrected (59) and (52)).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BacksteppingRates {
    /// `c_w - 1 / (4 k_d)`, 1/s.
    pub c_w: f64,
    /// `min(c_v, 3 c_v - 1 / (2 k_d))`, 1/s.
    pub c_v: f64,
    /// The least `k_d` the conditions allow, `max(1 / (4 c_w), 1 / (6 c_v))`, s.
    pub coupling_damping_min_s: f64,
    /// `min(min(c_w, c_v) / lambda_4, 2 k)`:
    /// `V_total(t) <= V_total(0) e^(-lambda_total t)`, 1/s (whatever `E_0`).
    pub lambda_total: f64,
}

impl BacksteppingRates {
    /// The rates for the kinematic law's `c_w`, `c_v` (1/s) and `lambda_4`,
    /// or the condition the gains break: `k > 0` and `k_d` above
    /// [`BacksteppingRates::coupling_damping_min_s`].
    pub fn new(
        kinematic_c_w: f64,
        kinematic_c_v: f64,
        lambda_4: f64,
        gains: &BacksteppingGains,
    ) -> Result<BacksteppingRates, DynamicsError> {
        let k = gains.tracking_gain_per_s;
        if !(k.is_finite() && k > 0.0) {
            return Err(DynamicsError::BadGain(k));
        }
        let k_d = gains.coupling_damping_s;
        let minimum = (1.0 / (4.0 * kinematic_c_w)).max(1.0 / (6.0 * kinematic_c_v));
        if !(k_d.is_finite() && k_d > minimum) {
            return Err(DynamicsError::CouplingDampingTooSmall {
                value_s: k_d,
                minimum_s: minimum,
            });
        }
        let c_w = kinematic_c_w - 1.0 / (4.0 * k_d);
        let c_v = kinematic_c_v.min(3.0 * kinematic_c_v - 1.0 / (2.0 * k_d));
        Ok(BacksteppingRates {
            c_w,
            c_v,
            coupling_damping_min_s: minimum,
            lambda_total: (c_w.min(c_v) / lambda_4).min(2.0 * k),
        })
    }
}

/// One evaluation of the law.
#[derive(Debug, Clone, PartialEq)]
pub struct BacksteppingTorques {
    /// The joint torques, N m.
    pub torques: DVector<f64>,
    /// `qdot_d`, the resolved-rate reference of the twist, rad/s.
    pub qdot_desired: DVector<f64>,
    /// The DLS damping used for `qdot_d`: 0 where the Jacobian is inverted
    /// exactly, the proof's case; above 0 the law has left it.
    pub ik_damping: f64,
}

/// The backstepping law on the believed `model`:
///
/// `qdot_d = J^-1 u`, `qddot_d = J^-1 (u' - Jdot qdot_d)`, `s = qdot - qdot_d`,
///
/// `tau = M (qddot_d - k s) + C qdot_d + g - k_d E_0 J^T W J s`,
/// `W = diag(alpha_1^2 I_3, (1 + rho'^2) I_3)`,
///
/// with `u` the ramped twist and `u'` its rate. The last term is the
/// nonlinear damping that dominates the coupling of `s` into the visual
/// error's `V'`: `|e_w| |J_w s| + |L_v^T e_v| (alpha_1 |J_v s| + rho' |J_w s|)`.
#[derive(Debug, Clone)]
pub struct Backstepping {
    model: ChainDynamics,
    gains: BacksteppingGains,
    damping: Damping,
    jacobian: Matrix6xX<f64>,
    jacobian_rate: Matrix6xX<f64>,
    qdot_desired: Vec<f64>,
    qddot_desired: Vec<f64>,
}

impl Backstepping {
    /// The law on the believed `model` (a chain of 6 joints: `J` must be
    /// square), inverting `J` with the DLS schedule `damping`.
    pub fn new(
        model: ChainDynamics,
        gains: BacksteppingGains,
        damping: Damping,
    ) -> Result<Backstepping, DynamicsError> {
        let dof = model.chain().dof();
        if dof != 6 {
            return Err(DynamicsError::NotSixJoints { joints: dof });
        }
        if !(gains.tracking_gain_per_s.is_finite() && gains.tracking_gain_per_s > 0.0) {
            return Err(DynamicsError::BadGain(gains.tracking_gain_per_s));
        }
        if !(gains.coupling_damping_s.is_finite() && gains.coupling_damping_s >= 0.0) {
            return Err(DynamicsError::BadParameter {
                what: "coupling damping k_d",
                value: gains.coupling_damping_s,
                expected: "finite and >= 0 s",
            });
        }
        if !(gains.energy_scale_j.is_finite() && gains.energy_scale_j > 0.0) {
            return Err(DynamicsError::BadParameter {
                what: "energy scale E_0",
                value: gains.energy_scale_j,
                expected: "finite and > 0 J",
            });
        }
        Ok(Backstepping {
            model,
            gains,
            damping,
            jacobian: Matrix6xX::zeros(dof),
            jacobian_rate: Matrix6xX::zeros(dof),
            qdot_desired: vec![0.0; dof],
            qddot_desired: vec![0.0; dof],
        })
    }

    /// The believed model.
    pub fn model(&self) -> &ChainDynamics {
        &self.model
    }

    /// The gains.
    pub fn gains(&self) -> &BacksteppingGains {
        &self.gains
    }

    /// The torques at the measured `q`, `qdot` for the twist `twist` (base
    /// frame, `[v; w]` of the tip origin) whose rate is `twist_rate`:
    /// [`Backstepping::reference`], then [`Backstepping::tracking_torques`].
    pub fn torques(
        &mut self,
        q: &[f64],
        qdot: &[f64],
        twist: &Vector6<f64>,
        twist_rate: &Vector6<f64>,
        weights: &CouplingWeights,
    ) -> Result<BacksteppingTorques, DynamicsError> {
        let (qdot_desired, qddot_desired, ik_damping) =
            self.reference(q, qdot, twist, twist_rate)?;
        let torques = self.tracking_torques(q, qdot, &qdot_desired, &qddot_desired, weights)?;
        Ok(BacksteppingTorques {
            torques,
            qdot_desired,
            ik_damping,
        })
    }

    /// `(qdot_d, qddot_d, lambda)`: the reference of `twist` at the measured
    /// `q`, its exact rate along the measured `qdot` for the twist's rate,
    /// and the DLS damping used (0: `J` inverted exactly).
    pub fn reference(
        &mut self,
        q: &[f64],
        qdot: &[f64],
        twist: &Vector6<f64>,
        twist_rate: &Vector6<f64>,
    ) -> Result<(DVector<f64>, DVector<f64>, f64), DynamicsError> {
        let chain = self.model.chain();
        chain.jacobian(q, &nalgebra::Vector3::zeros(), &mut self.jacobian)?;
        chain.jacobian_rate(q, qdot, &mut self.jacobian_rate)?;
        let report =
            damped_least_squares(&self.jacobian, twist, &self.damping, &mut self.qdot_desired)?;
        let qdot_d = DVector::from_column_slice(&self.qdot_desired);
        let reference_rate = twist_rate - &self.jacobian_rate * &qdot_d;
        damped_least_squares(
            &self.jacobian,
            &reference_rate,
            &self.damping,
            &mut self.qddot_desired,
        )?;
        Ok((
            qdot_d,
            DVector::from_column_slice(&self.qddot_desired),
            report.lambda,
        ))
    }

    /// The torques that track `qdot_r` (rate `qddot_r`) with the coupling
    /// damping: `M (qddot_r - k s) + C qdot_r + g - k_d E_0 J^T W J s`,
    /// `s = qdot - qdot_r`, with `J` of the last [`Backstepping::reference`]
    /// (at the same `q`).
    pub fn tracking_torques(
        &mut self,
        q: &[f64],
        qdot: &[f64],
        qdot_reference: &DVector<f64>,
        qddot_reference: &DVector<f64>,
        weights: &CouplingWeights,
    ) -> Result<DVector<f64>, DynamicsError> {
        let s = DVector::from_column_slice(qdot) - qdot_reference;
        let mut weighted = &self.jacobian * &s;
        let (linear, angular) = (
            weights.alpha * weights.alpha,
            1.0 + weights.rho * weights.rho,
        );
        for (i, w) in weighted.iter_mut().enumerate() {
            *w *= if i < 3 { linear } else { angular };
        }
        let k = self.gains.tracking_gain_per_s;
        let acceleration = qddot_reference - &s * k;
        let terms = self.model.rigid_body_terms(q, qdot)?;
        Ok(
            terms.mass * acceleration + terms.coriolis * qdot_reference + terms.gravity
                - self.jacobian.transpose()
                    * weighted
                    * (self.gains.coupling_damping_s * self.gains.energy_scale_j),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn twist(seed: f64) -> Vector6<f64> {
        Vector6::from_fn(|i, _| (seed * (i as f64 + 1.0)).sin())
    }

    #[test]
    fn the_ramp_is_continuous_and_its_rate_is_its_derivative() {
        let period = 0.032;
        let mut ramp = TwistRamp::new(period).unwrap();
        assert_eq!(ramp.at(0.0), (Vector6::zeros(), Vector6::zeros()));
        let mut t = 0.0;
        for frame in 0..6 {
            // Frames a little irregular, a long hold in the middle (a drop).
            let before = ramp.at(t).0;
            ramp.retarget(t, twist(frame as f64 + 0.5));
            assert!(
                (ramp.at(t).0 - before).amax() < 1e-15,
                "continuous at a frame"
            );
            let h = 1e-6;
            for x in [0.1, 0.5, 0.9] {
                let s = t + x * period;
                let central = (ramp.at(s + h).0 - ramp.at(s - h).0) / (2.0 * h);
                assert!((central - ramp.at(s).1).amax() < 1e-8, "rate at {s}");
            }
            let next = if frame == 3 { 3.0 * period } else { period };
            if frame == 3 {
                assert_eq!(ramp.at(t + 2.0 * period), (twist(3.5), Vector6::zeros()));
            }
            t += next * (1.0 + 0.01 * frame as f64);
        }
    }

    #[test]
    fn the_rates_follow_the_damping_conditions() {
        let gains = |k_d| BacksteppingGains {
            tracking_gain_per_s: 20.0,
            coupling_damping_s: k_d,
            energy_scale_j: 1.0,
        };
        // c_w = 0.1, c_v = 0.2: k_d > max(1/0.4, 1/1.2) = 2.5 s.
        let rates = BacksteppingRates::new(0.1, 0.2, 0.5, &gains(5.0)).unwrap();
        assert!((rates.coupling_damping_min_s - 2.5).abs() < 1e-15);
        assert!((rates.c_w - 0.05).abs() < 1e-15);
        assert!((rates.c_v - 0.2).abs() < 1e-15, "3 c_v - 1/(2 k_d) = 0.5");
        assert!((rates.lambda_total - 0.1).abs() < 1e-15);
        for k_d in [2.5, 1.0, -1.0, f64::NAN] {
            let error = BacksteppingRates::new(0.1, 0.2, 0.5, &gains(k_d)).unwrap_err();
            assert!(error.to_string().contains("coupling_damping_s"), "{error}");
        }
        // c_v binds when the translation is slow: 1/(6 c_v) = 3.33 s.
        let rates = BacksteppingRates::new(1.0, 0.05, 0.5, &gains(4.0)).unwrap();
        assert!((rates.c_v - (0.15 - 0.125)).abs() < 1e-15);
        let slow_tracking = BacksteppingGains {
            tracking_gain_per_s: 0.01,
            coupling_damping_s: 10.0,
            energy_scale_j: 1.0,
        };
        let rates = BacksteppingRates::new(0.1, 0.2, 0.5, &slow_tracking).unwrap();
        assert!((rates.lambda_total - 0.02).abs() < 1e-15, "2 k binds");
    }
}
