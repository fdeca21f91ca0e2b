//! The statistics of a run, gathered tick by tick, that build its summary.

use std::collections::VecDeque;

use servo_control::{Evaluation, Evaluator};
use servo_kinematics::JointLimits;
use servo_scenario::{ConvergenceRule, TrueTolerance};

use super::convergence::{Resolution, TIME_SLACK_S};
use super::law_checks::RobustChecks;
use super::resolved::Simulation;
use crate::observe::Snapshot;
use crate::plant::StepWatcher;
use crate::summary::{
    Actuation, AssumptionsHeld, CertificateCoverage, ConvergenceRuleReport, EnvelopeCheck, Fault,
    PoseError, RobustLawChecks, RunSummary, SafeStop, SpeedRatio, StopReason, TotalEnvelopeCheck,
    TrueCheck, VisionStatistics, WindowError, SCHEMA,
};

/// Length of the window `final_error_window` averages over, s.
pub const FINAL_WINDOW_S: f64 = 1.0;

/// Everything a run's summary is built from, gathered as it goes. Memory stays
/// bounded whatever the duration: only the last [`FINAL_WINDOW_S`] of true
/// errors are kept.
#[derive(Debug, Clone)]
pub(crate) struct RunStatistics {
    scenario: String,
    seed: u64,
    overrides: serde_json::Map<String, serde_json::Value>,
    warnings: Vec<String>,
    /// The chain's joint limits (an arm only).
    joints: Option<Vec<JointLimits>>,
    max_commanded_ratio: f64,
    max_measured_ratio: f64,
    ik_ticks: u64,
    ik_scaled_ticks: u64,
    min_limit_margin: f64,
    recent_errors: VecDeque<(f64, PoseError)>,
    /// `[evaluation]`: scores the truth, steers nothing.
    tolerance: TrueTolerance,
    /// Since when every tick's true error is within `tolerance`.
    within_since: Option<f64>,
    converged_at: Option<f64>,
    vision: VisionStatistics,
    envelope_worst_ratio: f64,
    envelope_worst_ratio_above_floor: f64,
    lyapunov_floor: f64,
    assumptions: Option<AssumptionsHeld>,
}

impl RunStatistics {
    pub(crate) fn new(sim: &Simulation) -> Self {
        let config = sim.config();
        let joints = (config.mode != servo_scenario::Mode::Kinematic).then(|| {
            sim.chain()
                .chain
                .joints()
                .iter()
                .map(|j| j.limits)
                .collect()
        });
        Self {
            scenario: config.name.clone(),
            seed: config.seed,
            overrides: sim.loaded().overrides_json(),
            warnings: config.warnings.clone(),
            joints,
            max_commanded_ratio: 0.0,
            max_measured_ratio: 0.0,
            ik_ticks: 0,
            ik_scaled_ticks: 0,
            min_limit_margin: f64::INFINITY,
            recent_errors: VecDeque::new(),
            tolerance: config.evaluation,
            within_since: None,
            converged_at: None,
            vision: VisionStatistics {
                rejected_points: 0,
                rejected_frames: 0,
                branch_confirmed_at_s: None,
                branch_revisions: 0,
            },
            envelope_worst_ratio: 0.0,
            envelope_worst_ratio_above_floor: 0.0,
            lyapunov_floor: 0.0,
            assumptions: None,
        }
    }

    /// Takes the joint state at the start of servoing into the limit margin.
    pub(crate) fn watch_joints(&mut self, state: Option<&crate::plant::JointState>) {
        if let Some(state) = state {
            self.after_step(&state.q, &[]);
        }
    }

    /// The convergence rule first held at `t`.
    pub(crate) fn converged_at(&mut self, t: f64) {
        self.converged_at.get_or_insert(t);
    }

    /// The tracker's gate rejected `count` points of a frame.
    pub(crate) fn rejected_points(&mut self, count: usize) {
        self.vision.rejected_points += count as u64;
    }

    /// The tracker rejected a whole frame.
    pub(crate) fn rejected_frame(&mut self) {
        self.vision.rejected_frames += 1;
    }

    /// The tracker's branch state after the frame captured at `t`.
    pub(crate) fn vision_status(&mut self, t: f64, status: &servo_vision::NormalStatus) {
        match status {
            servo_vision::NormalStatus::Revised { .. } => self.vision.branch_revisions += 1,
            servo_vision::NormalStatus::Confirmed => {
                self.vision.branch_confirmed_at_s.get_or_insert(t);
            }
            _ => {}
        }
    }

    /// Takes a servo tick's snapshot, the evaluator's view of it, and `V` at
    /// the `[evaluation]` tolerance (`Truth::lyapunov_at_error`).
    pub(crate) fn observe(
        &mut self,
        snapshot: &Snapshot,
        evaluation: &Evaluation,
        lyapunov_floor: f64,
    ) {
        self.lyapunov_floor = lyapunov_floor;
        let t = snapshot.time_s;
        self.recent_errors.push_back((t, snapshot.true_error));
        if self.within(
            snapshot.true_error.translation_m,
            snapshot.true_error.rotation_deg,
        ) {
            self.within_since.get_or_insert(t);
        } else {
            self.within_since = None;
        }
        while self
            .recent_errors
            .front()
            .is_some_and(|(old, _)| t - old > FINAL_WINDOW_S + TIME_SLACK_S)
        {
            self.recent_errors.pop_front();
        }
        if let Some(ik) = &snapshot.ik {
            self.ik_ticks += 1;
            self.ik_scaled_ticks += u64::from(ik.scale < 1.0);
        }
        if let Some(joints) = &self.joints {
            for (qd, limits) in snapshot.qdot_commanded.iter().zip(joints) {
                self.max_commanded_ratio = self.max_commanded_ratio.max(qd.abs() / limits.velocity);
            }
        }
        if let Some(envelope) = evaluation.lyapunov_envelope {
            if envelope > 0.0 {
                let ratio = evaluation.lyapunov / envelope;
                self.envelope_worst_ratio = self.envelope_worst_ratio.max(ratio);
                if evaluation.lyapunov > lyapunov_floor {
                    self.envelope_worst_ratio_above_floor =
                        self.envelope_worst_ratio_above_floor.max(ratio);
                }
            }
        }
        if let Some(a) = &evaluation.assumptions {
            self.assumptions = Some(AssumptionsHeld {
                theta_0_within_bound: a.mount_angle_within_bound,
                z_max_bounds_depth: a.z_max_covers_z1_star,
                t_off_within_t_max: a.offset_within_bound,
            });
        }
    }

    /// The true error of the last servo tick.
    pub(crate) fn final_error(&self) -> PoseError {
        self.recent_errors
            .back()
            .map(|(_, e)| *e)
            .unwrap_or(PoseError {
                translation_m: f64::NAN,
                rotation_deg: f64::NAN,
            })
    }

    /// Whether a true error is within `[evaluation]`'s tolerance (NaN is not).
    fn within(&self, translation_m: f64, rotation_deg: f64) -> bool {
        translation_m <= self.tolerance.translation_m && rotation_deg <= self.tolerance.rotation_deg
    }

    fn true_check(
        &self,
        stop_reason: StopReason,
        window: &WindowError,
        normal_error_deg: Option<f64>,
    ) -> TrueCheck {
        let converged = stop_reason != StopReason::Fault
            && self.within(window.translation_m, window.rotation_deg);
        TrueCheck {
            translation_m: self.tolerance.translation_m,
            rotation_deg: self.tolerance.rotation_deg,
            converged,
            declared_but_wrong: stop_reason == StopReason::Converged && !converged,
            within_since_s: self.within_since,
            normal_error_deg,
        }
    }

    fn window_error(&self) -> WindowError {
        let count = self.recent_errors.len().max(1) as f64;
        let sum = |f: fn(&PoseError) -> f64| {
            self.recent_errors.iter().map(|(_, e)| f(e)).sum::<f64>() / count
        };
        WindowError {
            window_s: FINAL_WINDOW_S,
            translation_m: sum(|e| e.translation_m),
            rotation_deg: sum(|e| e.rotation_deg),
        }
    }

    fn robust_law_checks(
        &self,
        checks: &RobustChecks,
        evaluator: &Evaluator,
        drop_probability: f64,
        total_envelope: Option<TotalEnvelopeCheck>,
    ) -> RobustLawChecks {
        let assumptions = self.assumptions.unwrap_or(AssumptionsHeld {
            theta_0_within_bound: false,
            z_max_bounds_depth: false,
            t_off_within_t_max: false,
        });
        let (envelope, envelope_absent) = match evaluator.envelope() {
            Some(e) => (
                Some(EnvelopeCheck {
                    lambda_0: e.lambda_0,
                    dead_time_s: evaluator.timing().dead_time_s,
                    soft_start_frames: evaluator.timing().soft_start.frames,
                    worst_ratio: self.envelope_worst_ratio,
                    lyapunov_floor: self.lyapunov_floor,
                    worst_ratio_above_floor: self.envelope_worst_ratio_above_floor,
                }),
                None,
            ),
            None => (
                None,
                Some(format!(
                    "assumption {} failed: Theorem 1 promises no envelope",
                    assumptions.failed().join(", ")
                )),
            ),
        };
        let c = &checks.certificate;
        RobustLawChecks {
            assumptions,
            envelope,
            envelope_absent,
            total_envelope,
            certificate: CertificateCoverage {
                lambda_0: c.lambda_0,
                continuous_time: c.coverage.continuous_time.to_string(),
                sampled_loop: c.coverage.sampled.to_string(),
                drops: if drop_probability > 0.0 {
                    c.coverage.drops.to_string()
                } else {
                    format!("{} (none occur in this scenario)", c.coverage.drops)
                },
                servos: c.coverage.servos.to_string(),
                not_modelled: c
                    .coverage
                    .not_modelled
                    .iter()
                    .map(|effect| (*effect).to_owned())
                    .collect(),
            },
        }
    }

    /// Builds the summary.
    pub(crate) fn summary(&self, inputs: SummaryInputs<'_>) -> RunSummary {
        let wall = inputs.wall_time_s;
        let final_error_window = self.window_error();
        RunSummary {
            schema: SCHEMA.to_owned(),
            scenario: self.scenario.clone(),
            controller: inputs.controller,
            seed: self.seed,
            overrides: self.overrides.clone(),
            warnings: self.warnings.clone(),
            stop_reason: inputs.stop_reason,
            converged: inputs.stop_reason == StopReason::Converged,
            time_to_converge_s: self.converged_at,
            final_error: inputs.final_error,
            true_check: self.true_check(
                inputs.stop_reason,
                &final_error_window,
                inputs.normal_error_deg,
            ),
            convergence_rule: ConvergenceRuleReport {
                true_rotation_deg: inputs.rule.true_rotation_rad.to_degrees(),
                true_translation: inputs.rule.true_translation,
                confidence: inputs.rule.confidence,
                resolved_rotation_deg: inputs.resolution.map(|r| r.rotation_rad.to_degrees()),
                resolved_translation: inputs.resolution.map(|r| r.translation),
            },
            final_error_window,
            fault: inputs.fault,
            safe_stop: inputs.safe_stop,
            sim_time_s: inputs.sim_time_s,
            teach_wall_time_s: inputs.teach_wall_time_s,
            wall_time_s: wall,
            real_time_factor: if wall > 0.0 {
                inputs.sim_time_s / wall
            } else {
                f64::INFINITY
            },
            max_joint_speed_ratio: self.joints.as_ref().map(|_| SpeedRatio {
                commanded: self.max_commanded_ratio,
                measured: self.max_measured_ratio,
            }),
            min_limit_margin_rad: self.joints.as_ref().map(|_| self.min_limit_margin),
            max_torque_ratio: inputs.max_torque_ratio,
            actuation: self.joints.as_ref().map(|_| Actuation {
                ticks: self.ik_ticks,
                ik_scaled_ticks: self.ik_scaled_ticks,
                servo_steps: inputs.servo_activity.map(|a| a.steps),
                rate_limited_steps: inputs.servo_activity.map(|a| a.rate_limited_steps),
            }),
            vision: self.vision,
            robust_law: inputs.checks.as_ref().map(|c| {
                self.robust_law_checks(
                    c,
                    inputs.evaluator,
                    inputs.drop_probability,
                    inputs.total_envelope,
                )
            }),
            recording: None,
        }
    }
}

impl StepWatcher for RunStatistics {
    fn after_step(&mut self, q: &[f64], qdot: &[f64]) {
        let Some(joints) = &self.joints else { return };
        for (qd, limits) in qdot.iter().zip(joints) {
            self.max_measured_ratio = self.max_measured_ratio.max(qd.abs() / limits.velocity);
        }
        for (&q, limits) in q.iter().zip(joints) {
            self.min_limit_margin = self.min_limit_margin.min(limits.margin(q));
        }
    }
}

/// What the summary needs beyond the statistics.
pub(crate) struct SummaryInputs<'a> {
    pub controller: String,
    pub stop_reason: StopReason,
    pub fault: Option<Fault>,
    pub final_error: PoseError,
    pub safe_stop: Option<SafeStop>,
    pub sim_time_s: f64,
    pub teach_wall_time_s: f64,
    pub wall_time_s: f64,
    pub evaluator: &'a Evaluator,
    pub checks: Option<RobustChecks>,
    pub drop_probability: f64,
    pub rule: &'a ConvergenceRule,
    pub resolution: Option<Resolution>,
    /// The tracker's normal against the true one, deg.
    pub normal_error_deg: Option<f64>,
    /// The plant's peak torque demand ([`crate::plant::Plant::max_torque_ratio`]).
    pub max_torque_ratio: Option<f64>,
    /// The velocity servos' activity ([`crate::plant::Plant::servo_activity`]).
    pub servo_activity: Option<crate::plant::servo::ServoActivity>,
    /// The backstepping law's envelope check, under that law.
    pub total_envelope: Option<TotalEnvelopeCheck>,
}
