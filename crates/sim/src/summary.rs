//! The run summary, `servo.run/8`: what a run ends with, as a user's test or
//! `servo run --json` sees it. Every time counts from the start of servoing.
//! DESIGN.md, "The run summary", documents every field.
//!
//! Changes from `servo.run/5`: `robust_law.total_envelope` (the
//! backstepping law's `V_total` against its envelope at every physics step);
//! `robust_law.certificate.sampled_loop` names a ramped hold.
//!
//! Changes from `servo.run/4`: `max_torque_ratio` (the torque interface's
//! peak demand on the efforts, `null` in the other modes); `fault.kind`
//! `joint_speed_limit`.
//!
//! Changes from `servo.run/3`: `teach_wall_time_s`, the wall time the run
//! spent before servoing (preparing, settling, teaching), which
//! `wall_time_s` leaves out.
//!
//! Changes from `servo.run/2`: `true_check`, the verdict of the true pose
//! against `[evaluation]`'s tolerance beside the measured `converged`;
//! `convergence_rule`, the tolerance the measured rule was asked to resolve
//! and what the stated measurement resolved.
//!
//! Changes from `servo.run/1`: `warnings`; `robust_law` (the robust law's
//! assumption checks, envelope and certificate, or `null` for any other law)
//! replaces `assumptions_held`; `safe_stop`; `vision` (rejected points and
//! frames, the branch choice); `max_joint_speed_ratio` and
//! `min_limit_margin_rad` are `null` in kinematic mode.

use serde::{Deserialize, Serialize};

/// Schema tag of [`RunSummary`].
pub const SCHEMA: &str = "servo.run/8";

/// The summary's fields that time the run rather than describe it: no two
/// runs share their values, so comparisons of runs leave them out.
pub const WALL_CLOCK_FIELDS: [&str; 3] = ["teach_wall_time_s", "wall_time_s", "real_time_factor"];

/// Why a run stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StopReason {
    /// The measured errors met the convergence rule over a full window.
    Converged,
    /// `duration_s` elapsed first (a failure).
    Timeout,
    /// A fault brought the arm to a safe stop.
    Fault,
    /// Stopped from outside (SIGINT) through [`crate::StopFlag`].
    Interrupted,
}

impl StopReason {
    /// The reason as the summary's `stop_reason` spells it.
    pub fn as_str(self) -> &'static str {
        match self {
            StopReason::Converged => "converged",
            StopReason::Timeout => "timeout",
            StopReason::Fault => "fault",
            StopReason::Interrupted => "interrupted",
        }
    }
}

/// The kinds of runtime fault, as the `fault.kind` strings of the summary.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FaultKind {
    /// Fewer than 4 features visible, or the reference feature lost.
    FeaturesLost,
    /// No decomposition candidate is physically valid inside the normal cone,
    /// or the tracker rejected too many frames in a row.
    HomographyNoSolution,
    /// sigma_min below `stop.sigma_min` for longer than `stop.singular_for_s`.
    Singularity,
    /// |q_ref - q| above `servo.following_error_rad`.
    FollowingError,
    /// A joint at its position limit with the command pushing it further.
    JointLimit,
    /// The controller returned an error or a non-finite twist (a user's own law
    /// can; the shipped laws validate their input up front).
    Controller,
    /// An observer (a recorder, a CSV writer) failed; the run stops where it did.
    Observer,
    /// A link of the arm reached the plate (parry intersection test of the
    /// link shapes once per tick: the arm has no Rapier contacts).
    Collision,
    /// At the torque interface, a joint faster than its URDF speed limit.
    #[serde(rename = "joint_speed_limit")]
    JointSpeed,
}

impl FaultKind {
    /// The `fault.kind` string.
    pub fn as_str(self) -> &'static str {
        match self {
            FaultKind::FeaturesLost => "features_lost",
            FaultKind::HomographyNoSolution => "homography_no_solution",
            FaultKind::Singularity => "singularity",
            FaultKind::FollowingError => "following_error",
            FaultKind::JointLimit => "joint_limit",
            FaultKind::Controller => "controller",
            FaultKind::Observer => "observer",
            FaultKind::Collision => "collision",
            FaultKind::JointSpeed => "joint_speed_limit",
        }
    }
}

/// A fault: its kind, when (servo time) and a human-readable detail.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Fault {
    /// What failed.
    pub kind: FaultKind,
    /// When it was detected, s.
    pub time_s: f64,
    /// What happened, in words.
    pub detail: String,
}

/// True pose error of the camera against the taught pose.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PoseError {
    /// Distance between the camera centres, m.
    pub translation_m: f64,
    /// Angle between the orientations, deg.
    pub rotation_deg: f64,
}

/// Mean true pose error over the last `window_s` of the run.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct WindowError {
    /// The window, s.
    pub window_s: f64,
    /// Mean translation error, m.
    pub translation_m: f64,
    /// Mean rotation error, deg.
    pub rotation_deg: f64,
}

/// The truth's verdict (DESIGN.md, "Verdicts against the truth"): the
/// scenario's `[evaluation]` tolerance and how the true pose met it. Computed
/// after the fact from the snapshots; the loop never reads it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TrueCheck {
    /// The tolerance on the mean true translation error, m.
    pub translation_m: f64,
    /// The tolerance on the mean true rotation error, deg.
    pub rotation_deg: f64,
    /// Truly converged: no fault, and `final_error_window` within both
    /// tolerances, whatever the measured rule said.
    pub converged: bool,
    /// Declared converged by the measured rule, but not truly converged.
    pub declared_but_wrong: bool,
    /// From when every servo tick's true error stayed within both tolerances
    /// up to the stop, s; `null` when the last tick's was outside.
    pub within_since_s: Option<f64>,
    /// The angle between the plane normal n* the tracker held at the stop and
    /// the true one, deg (a wrong normal biases the pose estimate along the
    /// orbit about the plate); `null` when the tracker held none.
    pub normal_error_deg: Option<f64>,
}

/// The measured convergence rule (`[stop]`; DESIGN.md, "The convergence
/// rule"): the tolerance it was asked to resolve and the best it resolved.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ConvergenceRuleReport {
    /// `stop.true_rotation_deg`.
    pub true_rotation_deg: f64,
    /// `stop.true_translation` (|x_f| / d*).
    pub true_translation: f64,
    /// `stop.confidence`.
    pub confidence: f64,
    /// The smallest uncertainty of the rotation bound any full window
    /// reached, deg: with the stated noise and quantization, the rule cannot
    /// declare a rotation tolerance below it. `null` without a full window.
    pub resolved_rotation_deg: Option<f64>,
    /// The same for the translation (|x_h|).
    pub resolved_translation: Option<f64>,
}

/// Largest |qdot_i| / qdot_max_i over the run.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SpeedRatio {
    /// Of the commanded velocities (IK output).
    pub commanded: f64,
    /// Of the measured velocities.
    pub measured: f64,
}

/// How the arm came to rest after a fault (the servos hold the measured q).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SafeStop {
    /// Distance the flange origin moved after the fault, m.
    pub flange_travel_m: f64,
    /// Angle the flange turned after the fault, deg.
    pub flange_rotation_deg: f64,
    /// Largest |qdot_i| after the fault, rad/s.
    pub peak_joint_speed_rad_s: f64,
    /// Time from the fault until every |qdot_i| < 1e-3 rad/s; `null` when the arm
    /// was not at rest within the 2 s allowed.
    pub time_to_rest_s: Option<f64>,
}

/// Whether the robust law's assumptions held, judged with ground truth after
/// the fact; they never decide whether a run may start.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct AssumptionsHeld {
    /// The true mount angle is within the user's `theta_0_max_deg`.
    pub theta_0_within_bound: bool,
    /// The user's `z_max_m` bounds the true z1*.
    pub z_max_bounds_depth: bool,
    /// The true camera offset is within the user's `t_max_m`.
    pub t_off_within_t_max: bool,
}

impl AssumptionsHeld {
    /// Whether all of them held.
    pub fn all(&self) -> bool {
        self.theta_0_within_bound && self.z_max_bounds_depth && self.t_off_within_t_max
    }

    /// The names of those that failed.
    pub fn failed(&self) -> Vec<&'static str> {
        [
            ("theta_0_within_bound", self.theta_0_within_bound),
            ("z_max_bounds_depth", self.z_max_bounds_depth),
            ("t_off_within_t_max", self.t_off_within_t_max),
        ]
        .into_iter()
        .filter(|(_, held)| !held)
        .map(|(name, _)| name)
        .collect()
    }
}

/// The Lyapunov envelope of Theorem 1 against the true V(t), for the run's
/// sampled loop: `V(0) exp(-lambda_0 tau(t))`, where `tau` starts once the
/// first command has acted and runs at the soft start's share of the twist
/// while it ramps (`servo_control::LoopTiming`, docs/control-servos.md).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct EnvelopeCheck {
    /// The true lambda_0 (with the true mount angle and depth), 1/s.
    pub lambda_0: f64,
    /// The loop's dead time: `(camera.latency_frames + 1) T` and the
    /// modelled servos' lag, s.
    pub dead_time_s: f64,
    /// The soft start's frames (1: none).
    pub soft_start_frames: usize,
    /// max over the run of V(t) / (V(0) exp(-lambda_0 tau(t))); at most 1 when
    /// the bound held for this sampled, noisy run.
    pub worst_ratio: f64,
    /// `V_floor`: `V` at the `[evaluation]` tolerance, to first order
    /// (`rotation^2 / 2 + translation^2 / (2 z_1*)`, true `z_1*`): below it
    /// the run is within the tolerance and noise, not the law, sets `V`.
    pub lyapunov_floor: f64,
    /// `worst_ratio` over the ticks with `V(t) > V_floor` only.
    pub worst_ratio_above_floor: f64,
}

/// The backstepping law's envelope against the true `V_total` at every
/// physics step (docs/control-backstepping.md).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TotalEnvelopeCheck {
    /// The true `lambda_total` (with the true mount angle and depth), 1/s.
    pub lambda_total: f64,
    /// max over the physics steps of `V_total(t) / (V_total(0) exp(-lambda_total t))`;
    /// at most 1 when the continuous-time bound held.
    pub worst_ratio: f64,
    /// Physics steps judged.
    pub steps: u64,
    /// Of those, the steps where the law's IK was damped (near a
    /// singularity): outside the proof's case.
    pub ik_damped_steps: u64,
    /// The proof's premise that the believed model is the truth: no
    /// `[dynamics.believed]` scale, and the believed payload the true one.
    pub model_exact: bool,
    /// The proof's premise that no torque was clamped: `max_torque_ratio <= 1`.
    pub within_efforts: bool,
    /// The proof's premise that the law ran without integral action
    /// (`torque.integral_gain_per_s = 0`).
    pub without_integral_action: bool,
}

/// How the command reached the joints: the IK's scaling and the servos'
/// acceleration limit (the premises of the servos' certificate, counted).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Actuation {
    /// Servo ticks the IK resolved a twist on.
    pub ticks: u64,
    /// Of them, ticks where the IK scaled the joint velocities down (a speed
    /// or position limit over the period: `scale < 1`).
    pub ik_scaled_ticks: u64,
    /// Physics steps the velocity servos tracked a command; `null` at the
    /// torque interface, whose servos only hold.
    pub servo_steps: Option<u64>,
    /// Of them, steps whose command change the servos' acceleration limit cut:
    /// how often it acted (the servos' model lets it ramp a step over up to
    /// `beta` of a frame), not a count of broken premises.
    pub rate_limited_steps: Option<u64>,
}

/// What the robust law's gain check covered.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CertificateCoverage {
    /// The certified decay rate from the user's bounds, 1/s.
    pub lambda_0: f64,
    /// The continuous-time conditions (the corrected (49)-(52)) are a proof.
    pub continuous_time: String,
    /// What the sampled-loop condition covers, and that it is a heuristic.
    pub sampled_loop: String,
    /// Whether frame drops are covered (the hold on a drop is unbounded).
    pub drops: String,
    /// Whether the joint servos are covered: "not modelled" without them (the
    /// kinematic and torque interfaces), a heuristic with the share of a frame
    /// the rate limit ramps, the PD's lag and the soft start, or why not.
    pub servos: String,
    /// What the check does not model at all, so does not certify: without the
    /// servos, servo lag, joint speed and acceleration limits, the field of
    /// view, pixel noise; with them, `servo_control::NOT_MODELLED_WITH_SERVOS`
    /// (the IK's speed scaling and damping, the Jacobian's and inertias'
    /// change, the joints' coupling, gravity and effort limits, the field of
    /// view, pixel noise).
    pub not_modelled: Vec<String>,
}

/// The robust law's own bookkeeping; absent for every other law.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RobustLawChecks {
    /// The law's assumptions against the truth.
    pub assumptions: AssumptionsHeld,
    /// The envelope check: `null` when an assumption failed (the theorem then
    /// promises nothing), with the reason in `envelope_absent`.
    pub envelope: Option<EnvelopeCheck>,
    /// Why there is no envelope, when there is none.
    pub envelope_absent: Option<String>,
    /// At the torque interface under `law = "backstepping"`, its envelope of
    /// `V_total` at every physics step; `null` otherwise, or when an
    /// assumption failed.
    pub total_envelope: Option<TotalEnvelopeCheck>,
    /// The gain certificate and what it covers.
    pub certificate: CertificateCoverage,
}

/// What vision did over the run.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct VisionStatistics {
    /// Points the tracker's residual gate rejected, summed over frames.
    pub rejected_points: u64,
    /// Frames the tracker rejected (the fit did not converge): the twist was held.
    pub rejected_frames: u64,
    /// When the decomposition branch (the plane normal n*) was confirmed by motion, s.
    pub branch_confirmed_at_s: Option<f64>,
    /// How often the branch choice was revised before it was confirmed.
    pub branch_revisions: u32,
}

/// The summary of one run (`servo.run/4`). Field order is the JSON order.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunSummary {
    /// [`SCHEMA`].
    pub schema: String,
    /// The scenario's name.
    pub scenario: String,
    /// The controller's name.
    pub controller: String,
    /// The scenario's seed.
    pub seed: u64,
    /// `--set` overrides applied.
    pub overrides: serde_json::Map<String, serde_json::Value>,
    /// Doubts about the configuration that did not forbid running.
    pub warnings: Vec<String>,
    /// Why the run stopped.
    pub stop_reason: StopReason,
    /// `stop_reason == converged`.
    pub converged: bool,
    /// When the convergence rule first held, s.
    pub time_to_converge_s: Option<f64>,
    /// Instantaneous true error at the stop (at the fault, before the safe stop).
    pub final_error: PoseError,
    /// Mean true error over the last second before the stop.
    pub final_error_window: WindowError,
    /// The true pose against `[evaluation]`'s tolerance.
    pub true_check: TrueCheck,
    /// What the measured rule was asked to resolve and resolved.
    pub convergence_rule: ConvergenceRuleReport,
    /// The fault, when one stopped the run.
    pub fault: Option<Fault>,
    /// How the arm came to rest after the fault.
    pub safe_stop: Option<SafeStop>,
    /// Servo time at the stop, s.
    pub sim_time_s: f64,
    /// Wall time before servoing, s: preparing the run, settling and
    /// teaching (`teach_frames` frames), or copying the teach of an earlier
    /// run of the same scene (sweeps and tuning share one).
    pub teach_wall_time_s: f64,
    /// Wall time of servoing, s.
    pub wall_time_s: f64,
    /// `sim_time_s / wall_time_s`.
    pub real_time_factor: f64,
    /// `null` in kinematic mode (no joints are simulated).
    pub max_joint_speed_ratio: Option<SpeedRatio>,
    /// Closest approach of a joint to a position limit, rad; `null` in kinematic mode.
    pub min_limit_margin_rad: Option<f64>,
    /// At the torque interface, the largest |tau_i| / effort_i the torque law
    /// asked for (above 1: the effort limit clamped it); `null` in the other
    /// modes.
    pub max_torque_ratio: Option<f64>,
    /// How the command reached the joints (the IK's scaling, the servos'
    /// rate limit); `null` for the kinematic plant.
    pub actuation: Option<Actuation>,
    /// Rejected points and frames, the branch choice.
    pub vision: VisionStatistics,
    /// The robust law's checks; `null` for any other law.
    pub robust_law: Option<RobustLawChecks>,
    /// Where the run was recorded: the `.rrd` file, or the URL of the viewer it was
    /// streamed to (filled by the caller that records).
    pub recording: Option<String>,
}

impl RunSummary {
    /// The summary as one JSON object (the `--json` output and `summary.json`).
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).expect("a summary always serializes")
    }
}

#[cfg(test)]
mod tests {
    use super::StopReason;

    #[test]
    fn stop_reason_as_str_is_its_json_spelling() {
        for reason in [
            StopReason::Converged,
            StopReason::Timeout,
            StopReason::Fault,
            StopReason::Interrupted,
        ] {
            let json = serde_json::to_value(reason).unwrap();
            assert_eq!(json.as_str(), Some(reason.as_str()));
        }
    }
}
