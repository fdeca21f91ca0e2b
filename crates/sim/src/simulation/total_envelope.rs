//! The backstepping law's envelope, judged on the truth at every physics step:
//! `V_total = V + s^T M s / 2` (docs/control-backstepping.md) against
//! `V_total(0) e^(-lambda_total t)` with the true mount angle and desired
//! depth. Evaluation only: nothing here reaches the law.

use servo_control::robust::decay_coefficients;
use servo_control::Envelope;
use servo_dynamics::{BacksteppingGains, BacksteppingRates};
use servo_scenario::Config;

use super::law_checks::RobustChecks;
use crate::plant::BacksteppingStep;
use crate::summary::TotalEnvelopeCheck;

/// `V_total` over a run, step by step.
#[derive(Debug, Clone)]
pub(crate) struct TotalEnvelope {
    lambda_total: f64,
    dt: f64,
    /// `V_total` at the first step, and the steps since.
    start: Option<f64>,
    steps: u64,
    worst_ratio: f64,
    ik_damped_steps: u64,
    model_exact: bool,
    without_integral_action: bool,
}

impl TotalEnvelope {
    /// The envelope of a run of `config` under the backstepping law, with
    /// the robust law's `checks` and the true constants `envelope`; `None`
    /// under any other law.
    pub(crate) fn of_run(
        config: &Config,
        checks: &RobustChecks,
        envelope: Option<&Envelope>,
    ) -> Option<TotalEnvelope> {
        let torque = config.torque?;
        let gains = torque.backstepping?.gains;
        let believed = config.believed_dynamics;
        let model_exact = believed.mass_scale == 1.0
            && believed.inertia_scale == 1.0
            && believed.payload == config.payload;
        let mut total =
            TotalEnvelope::new(checks, &gains, envelope, config.physics.dt_s, model_exact)?;
        total.without_integral_action = torque.integral_gain_per_s == 0.0;
        Some(total)
    }

    /// The envelope for the robust law's `checks` and the backstepping `gains`
    /// at the true constants `envelope` (none when the law's assumptions fail
    /// or the true constants give no decay: then nothing is promised), over
    /// physics steps of `dt`; `model_exact` says whether the believed
    /// dynamics are the truth (the proof's premise, judged by the simulator).
    fn new(
        checks: &RobustChecks,
        gains: &BacksteppingGains,
        envelope: Option<&Envelope>,
        dt: f64,
        model_exact: bool,
    ) -> Option<TotalEnvelope> {
        let envelope = envelope?;
        let (c_w, c_v) = decay_coefficients(&checks.gains, envelope.lambda_1);
        let rates = BacksteppingRates::new(c_w, c_v, envelope.lambda_4, gains).ok()?;
        Some(TotalEnvelope {
            lambda_total: rates.lambda_total,
            dt,
            start: None,
            steps: 0,
            worst_ratio: 0.0,
            ik_damped_steps: 0,
            model_exact,
            without_integral_action: true,
        })
    }

    /// One physics step: the true `V` of the pose after it and the step's
    /// tracking energy.
    pub(crate) fn observe(&mut self, lyapunov: f64, step: &BacksteppingStep) {
        let total = lyapunov + step.tracking_energy_j;
        let start = *self.start.get_or_insert(total);
        let t = self.steps as f64 * self.dt;
        self.steps += 1;
        self.worst_ratio = self
            .worst_ratio
            .max(total / (start * (-self.lambda_total * t).exp()));
        self.ik_damped_steps += u64::from(step.ik_damped);
    }

    /// What the summary reports, with the plant's peak torque demand.
    pub(crate) fn check(&self, max_torque_ratio: Option<f64>) -> TotalEnvelopeCheck {
        TotalEnvelopeCheck {
            lambda_total: self.lambda_total,
            worst_ratio: self.worst_ratio,
            steps: self.steps,
            ik_damped_steps: self.ik_damped_steps,
            model_exact: self.model_exact,
            within_efforts: max_torque_ratio.is_some_and(|r| r <= 1.0),
            without_integral_action: self.without_integral_action,
        }
    }
}
