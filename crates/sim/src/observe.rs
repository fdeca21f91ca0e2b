//! Observers: what the loop hands out every control tick.
//!
//! A control tick is one camera period of servoing (a whole number of physics
//! steps); its [`Snapshot`] is taken at the end of the tick's last physics
//! step, so `time_s` is the simulated servo time after that step. The loop
//! calls [`Observer::on_start`] once after teaching (time 0), then
//! [`Observer::on_tick`] for every tick: tick k's frame is captured at
//! t = k T and its snapshot taken after the period's physics, at (k + 1) T;
//! the tick that stops the run (`event` set) is taken at the stop without
//! further physics. After a fault the safe stop follows, one snapshot per
//! camera period with `phase` [`Phase::SafeStop`]. Then
//! [`Observer::on_finish`] with the summary.
//!
//! Observers are fallible sinks of values: a failing observer stops the run at
//! the tick where it failed (an `observer` fault, then the safe stop). One that
//! may fail without consequence must say so itself, by returning `Ok`.
//!
//! Observers may read ground truth (true poses, V(t)): they are the recorder,
//! the CSV export and tests, never a controller.

use nalgebra::{Isometry3, Vector2, Vector3};
use servo_control::EndEffectorTwist;
use servo_scenario::{Config, Scenario};
use servo_vision::PlanarMotion;

pub use crate::plant::RateResolution;
use crate::summary::{Fault, PoseError, RunSummary, StopReason};

/// What an observer's failure carries.
pub type ObserverError = Box<dyn std::error::Error + Send + Sync>;

/// Static facts of a run, known once teaching is done.
#[derive(Debug, Clone)]
pub struct RunInfo<'a> {
    /// The flat scenario.
    pub scenario: &'a Scenario,
    /// Its validated configuration (the true camera, mount, target, rates).
    pub config: &'a Config,
    /// The robot model the world was built from (links addressed by index).
    pub robot: &'a servo_robot::Robot,
    /// Robot joint indices of the actuated chain, base first.
    pub chain_joints: &'a [usize],
    /// The controller's name.
    pub controller: &'a str,
    /// Feature positions in the target frame, by ID (index).
    pub features_in_target: &'a [Vector3<f64>],
    /// The desired image p*, by ID.
    pub desired_pixels: &'a [Vector2<f64>],
    /// The taught camera pose (true simulated pose at teach time), world frame.
    pub taught_camera_pose: Isometry3<f64>,
    /// Camera period, s.
    pub camera_period_s: f64,
}

/// One feature in the frame the controller got this tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FeatureSample {
    /// The feature's ID.
    pub id: u32,
    /// Measured pixel (noise, quantization, outliers applied); `None` when not
    /// seen (outside the image, behind the camera, occluded, or frame dropped).
    pub pixel: Option<Vector2<f64>>,
    /// The desired pixel p*.
    pub desired_pixel: Vector2<f64>,
    /// Whether the tracker used it (seen and inside its residual gate).
    pub used: bool,
    /// Why it is not seen: the projection's reason, or the detector's report in
    /// rendered mode (`None` when seen, or when the frame was dropped).
    pub unseen: Option<crate::sensor::Unseen>,
}

/// Ground-truth Lyapunov check of the control crate's evaluator.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LyapunovSample {
    /// V(t) of eq. (53).
    pub v: f64,
    /// V(0) exp(-lambda_0 t).
    pub v_envelope: f64,
    /// ||z(t)||.
    pub z_norm: f64,
    /// Its envelope sqrt(lambda_4/lambda_3) ||z(0)|| exp(-lambda_0 t / 2) (eqs. 48, 62 corrected).
    pub z_envelope: f64,
}

/// Which part of the run a snapshot belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Phase {
    /// The controller is in charge.
    Servo,
    /// After a fault: the servos hold the measured position.
    SafeStop,
}

/// Why this tick is special.
#[derive(Debug, Clone, PartialEq)]
pub enum TickEvent {
    /// The last tick: the run stopped for this reason (fault details in the summary).
    Stopped(StopReason, Option<Fault>),
}

/// The state of one control tick.
#[derive(Debug, Clone, PartialEq)]
pub struct Snapshot {
    /// Control tick index, 0 at the start of servoing.
    pub tick: u64,
    /// Servo time, seconds.
    pub time_s: f64,
    /// Servoing or the safe stop after a fault.
    pub phase: Phase,
    /// True camera pose, world frame.
    pub camera_pose: Isometry3<f64>,
    /// True flange pose, world frame.
    pub flange_pose: Isometry3<f64>,
    /// True poses of the simulated robot links, `(robot link index, pose)`
    /// (empty in kinematic mode).
    pub link_poses: Vec<(usize, Isometry3<f64>)>,
    /// Every robot joint's transform, indexed like
    /// [`servo_robot::Robot::joints`]: the pose of its child link in its parent
    /// link, [`servo_robot::Robot::joint_transforms`] of the chain at
    /// `q_measured` and every other joint at 0, where the world holds them;
    /// between two links of `link_poses`, their relative pose. (A mimic joint
    /// off the chain follows its rule here but is held at 0 by the world: the
    /// two differ where the rule does not give 0.) Empty in kinematic mode.
    pub joint_transforms: Vec<Isometry3<f64>>,
    /// True camera pose error against the taught pose.
    pub true_error: PoseError,
    /// Capture time of the frame the controller got this tick (latency: earlier
    /// than the tick); `None` when the frame was dropped.
    pub capture_time_s: Option<f64>,
    /// Measured translation error e_v of that frame (eqs. 21-24), when vision succeeded.
    pub e_v: Option<Vector3<f64>>,
    /// Measured rotation error e_w = u theta (eq. 17), when vision succeeded.
    pub e_w: Option<Vector3<f64>>,
    /// Whether this tick's frame was dropped (the last twist is held).
    pub frame_dropped: bool,
    /// Whether the tracker rejected this tick's frame (the last twist is held).
    pub frame_rejected: bool,
    /// Features of the frame the controller got this tick.
    pub features: Vec<FeatureSample>,
    /// The rendered image of that frame (rendered mode; `None` when dropped).
    pub image: Option<std::sync::Arc<servo_vision::RgbImage>>,
    /// The vision result of that frame.
    pub vision: Option<PlanarMotion>,
    /// The twist in force (base frame: flange origin velocity, angular velocity).
    pub twist: EndEffectorTwist,
    /// What the IK did with it (`None` in kinematic mode).
    pub ik: Option<RateResolution>,
    /// Joint states: commanded velocity (IK output), servo reference, measured
    /// (empty in kinematic mode).
    pub qdot_commanded: Vec<f64>,
    /// The servo reference.
    pub q_reference: Vec<f64>,
    /// Encoder positions.
    pub q_measured: Vec<f64>,
    /// Encoder velocities.
    pub qdot_measured: Vec<f64>,
    /// At the torque interface, each joint's torque as the law last asked for
    /// it over its effort (empty otherwise; 0 while the servos hold).
    pub torque_ratios: Vec<f64>,
    /// Each chain joint's distance to its nearer position limit at
    /// `q_measured` ([`servo_kinematics::JointLimits::margin`]: negative beyond
    /// it, `+inf` without position limits); the summary's
    /// `min_limit_margin_rad` is the least of the same margin over every
    /// physics step. Empty in kinematic mode.
    pub limit_margins: Vec<f64>,
    /// Ground-truth Lyapunov function and envelopes (robust law only, while its
    /// assumptions hold).
    pub lyapunov: Option<LyapunovSample>,
    /// Set on the tick that stops the run, and on the last safe-stop tick.
    pub event: Option<TickEvent>,
}

/// Anything that watches a run. All methods have defaults that accept.
/// `Send`, so that a [`Stepper`](crate::simulation::Stepper) may move
/// between threads (Python steps one with the GIL released).
pub trait Observer: Send {
    /// A short name for fault details ("recorder", "trajectory.csv").
    fn name(&self) -> &str;
    /// Once, after teaching.
    fn on_start(&mut self, _info: &RunInfo<'_>) -> Result<(), ObserverError> {
        Ok(())
    }
    /// Every tick.
    fn on_tick(&mut self, _snapshot: &Snapshot) -> Result<(), ObserverError> {
        Ok(())
    }
    /// Once, with the summary.
    fn on_finish(&mut self, _summary: &RunSummary) -> Result<(), ObserverError> {
        Ok(())
    }
}

impl<O: Observer + ?Sized> Observer for &mut O {
    fn name(&self) -> &str {
        (**self).name()
    }
    fn on_start(&mut self, info: &RunInfo<'_>) -> Result<(), ObserverError> {
        (**self).on_start(info)
    }
    fn on_tick(&mut self, snapshot: &Snapshot) -> Result<(), ObserverError> {
        (**self).on_tick(snapshot)
    }
    fn on_finish(&mut self, summary: &RunSummary) -> Result<(), ObserverError> {
        (**self).on_finish(summary)
    }
}

/// An observer that keeps every snapshot (for tests and small runs).
#[derive(Debug, Default, Clone)]
pub struct History {
    /// Every snapshot received, in tick order.
    pub snapshots: Vec<Snapshot>,
}

impl Observer for History {
    fn name(&self) -> &str {
        "history"
    }
    fn on_tick(&mut self, snapshot: &Snapshot) -> Result<(), ObserverError> {
        self.snapshots.push(snapshot.clone());
        Ok(())
    }
}

/// Writes `trajectory.csv`: time; true and measured errors; q, qdot commanded
/// and measured; the twist; the IK's scale, sigma_min and damping; the true
/// `V(t)` and its envelope (the robust law's, empty otherwise). One row per tick.
/// A write error stops the run at that tick (an `observer` fault).
pub struct CsvTrajectory<W: std::io::Write> {
    out: W,
    header_written: bool,
}

impl<W: std::io::Write> CsvTrajectory<W> {
    /// A writer of `trajectory.csv` rows into `out`.
    pub fn new(out: W) -> Self {
        Self {
            out,
            header_written: false,
        }
    }

    /// Flushes and returns the writer.
    pub fn finish(mut self) -> std::io::Result<W> {
        self.out.flush()?;
        Ok(self.out)
    }

    fn write_row(&mut self, s: &Snapshot) -> std::io::Result<()> {
        use std::fmt::Write as _;
        let n = s.q_measured.len();
        if !self.header_written {
            let mut header = String::from(
                "time_s,true_translation_m,true_rotation_deg,e_v_x,e_v_y,e_v_z,e_w_x,e_w_y,e_w_z",
            );
            for name in ["qdot_cmd", "q_ref", "q", "qdot"] {
                for i in 0..n {
                    let unit = if name.starts_with("qdot") {
                        "rad_s"
                    } else {
                        "rad"
                    };
                    let _ = write!(header, ",{name}_{i}_{unit}");
                }
            }
            header.push_str(",v_x_m_s,v_y_m_s,v_z_m_s,w_x_rad_s,w_y_rad_s,w_z_rad_s");
            header.push_str(",ik_scale,ik_sigma_min,ik_damping");
            header.push_str(",lyapunov,lyapunov_envelope");
            writeln!(self.out, "{header}")?;
            self.header_written = true;
        }
        let mut row = format!(
            "{},{},{}",
            s.time_s, s.true_error.translation_m, s.true_error.rotation_deg
        );
        for v in [s.e_v, s.e_w] {
            match v {
                Some(v) => {
                    let _ = write!(row, ",{},{},{}", v.x, v.y, v.z);
                }
                None => row.push_str(",,,"),
            }
        }
        for values in [
            &s.qdot_commanded,
            &s.q_reference,
            &s.q_measured,
            &s.qdot_measured,
        ] {
            for i in 0..n {
                match values.get(i) {
                    Some(v) => {
                        let _ = write!(row, ",{v}");
                    }
                    None => row.push(','),
                }
            }
        }
        let (v, w) = (s.twist.linear, s.twist.angular);
        let _ = write!(row, ",{},{},{},{},{},{}", v.x, v.y, v.z, w.x, w.y, w.z);
        match &s.ik {
            Some(ik) => {
                let _ = write!(row, ",{},{},{}", ik.scale, ik.sigma_min, ik.damping);
            }
            None => row.push_str(",,,"),
        }
        match &s.lyapunov {
            Some(l) => {
                let _ = write!(row, ",{},{}", l.v, l.v_envelope);
            }
            None => row.push_str(",,"),
        }
        writeln!(self.out, "{row}")
    }
}

impl<W: std::io::Write + Send> Observer for CsvTrajectory<W> {
    fn name(&self) -> &str {
        "trajectory.csv"
    }
    fn on_tick(&mut self, snapshot: &Snapshot) -> Result<(), ObserverError> {
        Ok(self.write_row(snapshot)?)
    }
}
