//! The run summary, `servo.run/1`: what a run ends with, as a user's test or
//! `servo run --json` sees it. Every time counts from the start of servoing.

use serde::{Deserialize, Serialize};

/// Schema tag of [`RunSummary`].
pub const SCHEMA: &str = "servo.run/1";

/// Why a run stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StopReason {
    /// The measured errors stayed under the scenario's thresholds for `stop.hold_s`.
    Converged,
    /// `duration_s` elapsed first (a failure).
    Timeout,
    /// A fault brought the arm to a safe stop.
    Fault,
    /// Stopped from outside (SIGINT) through [`crate::StopFlag`].
    Interrupted,
}

/// The kinds of runtime fault, as the `fault.kind` strings of the summary.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FaultKind {
    /// Fewer than 4 features visible, or the reference feature lost.
    FeaturesLost,
    /// Both decomposition candidates inside the normal cone on the first frame.
    HomographyAmbiguous,
    /// No decomposition candidate is physically valid (or none inside the cone).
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
}

impl FaultKind {
    /// The `fault.kind` string.
    pub fn as_str(self) -> &'static str {
        match self {
            FaultKind::FeaturesLost => "features_lost",
            FaultKind::HomographyAmbiguous => "homography_ambiguous",
            FaultKind::HomographyNoSolution => "homography_no_solution",
            FaultKind::Singularity => "singularity",
            FaultKind::FollowingError => "following_error",
            FaultKind::JointLimit => "joint_limit",
            FaultKind::Controller => "controller",
        }
    }
}

/// A fault: its kind, when (servo time) and a human-readable detail.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Fault {
    pub kind: FaultKind,
    pub time_s: f64,
    pub detail: String,
}

/// True pose error of the camera against the taught pose.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PoseError {
    pub translation_m: f64,
    pub rotation_deg: f64,
}

/// Mean true pose error over the last `window_s` of the run.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct WindowError {
    pub window_s: f64,
    pub translation_m: f64,
    pub rotation_deg: f64,
}

/// Largest |qdot_i| / qdot_max_i over the run.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SpeedRatio {
    pub commanded: f64,
    pub measured: f64,
}

/// Whether the robust law's assumptions held, from ground truth.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct AssumptionsHeld {
    pub theta_0_within_bound: bool,
    pub z_max_bounds_depth: bool,
    pub t_off_within_t_max: bool,
}

/// The summary of one run (`servo.run/1`). Field order is the JSON order.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunSummary {
    pub schema: String,
    pub scenario: String,
    pub controller: String,
    pub seed: u64,
    pub overrides: serde_json::Map<String, serde_json::Value>,
    pub stop_reason: StopReason,
    pub converged: bool,
    pub time_to_converge_s: Option<f64>,
    /// Instantaneous true error at the stop.
    pub final_error: PoseError,
    pub final_error_window: WindowError,
    pub fault: Option<Fault>,
    pub sim_time_s: f64,
    pub wall_time_s: f64,
    pub real_time_factor: f64,
    pub max_joint_speed_ratio: SpeedRatio,
    pub min_limit_margin_rad: f64,
    pub assumptions_held: AssumptionsHeld,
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
