//! Observers: what the loop hands out every control tick.
//!
//! A control tick is one camera period of servoing (a whole number of physics
//! steps); its [`Snapshot`] is taken at the end of the tick's last physics
//! step, so `time_s` is the simulated servo time after that step. The loop
//! calls [`Observer::on_start`] once after teaching (time 0), then
//! [`Observer::on_tick`] for every tick: tick k's frame is captured at
//! t = k T and its snapshot taken after the period's physics, at (k + 1) T;
//! the final tick (always delivered, with `event` set) is taken at the stop
//! without further physics. Then [`Observer::on_finish`] with the summary.
//!
//! Observers may read ground truth (true poses, V(t)): they are the recorder,
//! the CSV export and tests, never a controller.
//!
//! This interface is stable: the recorder (`crates/record`) builds on it.

use nalgebra::{Isometry3, Vector2, Vector3};
use servo_vision::PlanarMotion;

use crate::scenario::Mode;
use crate::summary::{Fault, PoseError, RunSummary, StopReason};

/// Static facts of a run, known once teaching is done.
#[derive(Debug, Clone)]
pub struct RunInfo<'a> {
    pub scenario: &'a crate::Scenario,
    /// The robot model the world was built from (links addressed by index).
    pub robot: &'a servo_robot::Robot,
    /// Robot joint indices of the actuated chain, base first.
    pub chain_joints: &'a [usize],
    pub controller: &'a str,
    pub mode: Mode,
    /// Intrinsics, pixels: `[fx, fy, cx, cy]`, and the resolution.
    pub intrinsics: [f64; 4],
    pub resolution: [u32; 2],
    /// Target frame in the world.
    pub target_pose: Isometry3<f64>,
    /// Feature positions in the target frame, by ID (index).
    pub features_in_target: &'a [Vector3<f64>],
    /// The desired image p*, by ID.
    pub desired_pixels: &'a [Vector2<f64>],
    /// The taught camera pose (true simulated pose at teach time), world frame.
    pub taught_camera_pose: Isometry3<f64>,
    /// True mount: camera pose in the flange frame (ground truth).
    pub mount: Isometry3<f64>,
    /// Camera period and physics step, seconds.
    pub camera_period_s: f64,
    pub physics_dt_s: f64,
}

/// One feature in this tick's image.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FeatureSample {
    pub id: u32,
    /// Measured pixel (noise, quantization, outliers applied); `None` when not
    /// seen (outside the image, behind the camera, occluded, or frame dropped).
    pub pixel: Option<Vector2<f64>>,
    /// The desired pixel p*.
    pub desired_pixel: Vector2<f64>,
}

/// What the IK did with this tick's twist.
#[derive(Debug, Clone, PartialEq)]
pub struct IkSample {
    /// Uniform scale applied to the joint velocities (1 = unscaled).
    pub scale: f64,
    /// What limited the scale (e.g. `velocity joint 3`, `position joint 5`), `None` when unscaled.
    pub limited_by: Option<String>,
    /// Smallest singular value of the Jacobian.
    pub sigma_min: f64,
    /// sqrt(det(J J^T)).
    pub manipulability: f64,
    /// Damping factor of the least-squares solve (0 when undamped).
    pub damping: f64,
}

/// Ground-truth Lyapunov check of the control crate's evaluator.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LyapunovSample {
    /// V(t) of eq. (53).
    pub v: f64,
    /// V(0) exp(-lambda_0 t).
    pub v_envelope: f64,
    /// ||z(t)|| and its envelope sqrt(lambda_4/lambda_3) ||z(0)|| exp(-lambda_0 t / 2).
    pub z_norm: f64,
    pub z_envelope: f64,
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
    /// True camera and flange poses, world frame.
    pub camera_pose: Isometry3<f64>,
    pub flange_pose: Isometry3<f64>,
    /// True poses of the simulated robot links, `(robot link index, pose)`
    /// (empty in kinematic mode).
    pub link_poses: Vec<(usize, Isometry3<f64>)>,
    /// True camera pose error against the taught pose.
    pub true_error: PoseError,
    /// Measured errors of this tick's frame (eqs. 17, 21-24), when vision succeeded.
    pub e_v: Option<Vector3<f64>>,
    pub e_w: Option<Vector3<f64>>,
    /// Whether this tick's frame was dropped (the last twist is held).
    pub frame_dropped: bool,
    /// Features of the frame the controller used this tick (after latency).
    pub features: Vec<FeatureSample>,
    /// The vision result of that frame.
    pub vision: Option<PlanarMotion>,
    /// The commanded end-effector twist (base frame: flange origin velocity, angular velocity).
    pub twist_linear: Vector3<f64>,
    pub twist_angular: Vector3<f64>,
    pub ik: Option<IkSample>,
    /// Joint states: commanded velocity (IK output), servo reference, measured.
    pub qdot_commanded: Vec<f64>,
    pub q_reference: Vec<f64>,
    pub q_measured: Vec<f64>,
    pub qdot_measured: Vec<f64>,
    /// Ground-truth Lyapunov function and envelopes (robust law only).
    pub lyapunov: Option<LyapunovSample>,
    /// Set on the final tick.
    pub event: Option<TickEvent>,
}

/// Anything that watches a run. All methods have empty defaults.
pub trait Observer {
    fn on_start(&mut self, _info: &RunInfo<'_>) {}
    fn on_tick(&mut self, _snapshot: &Snapshot) {}
    fn on_finish(&mut self, _summary: &RunSummary) {}
}

impl<O: Observer + ?Sized> Observer for &mut O {
    fn on_start(&mut self, info: &RunInfo<'_>) {
        (**self).on_start(info)
    }
    fn on_tick(&mut self, snapshot: &Snapshot) {
        (**self).on_tick(snapshot)
    }
    fn on_finish(&mut self, summary: &RunSummary) {
        (**self).on_finish(summary)
    }
}

/// An observer that keeps every snapshot (for tests and small runs).
#[derive(Debug, Default, Clone)]
pub struct History {
    pub snapshots: Vec<Snapshot>,
}

impl Observer for History {
    fn on_tick(&mut self, snapshot: &Snapshot) {
        self.snapshots.push(snapshot.clone());
    }
}

/// Writes `trajectory.csv`: time; true and measured errors; q, qdot commanded
/// and measured; the twist; the IK's scale, sigma_min and damping. One row per tick.
pub struct CsvTrajectory<W: std::io::Write> {
    out: W,
    error: Option<std::io::Error>,
    header_written: bool,
}

impl<W: std::io::Write> CsvTrajectory<W> {
    pub fn new(out: W) -> Self {
        Self {
            out,
            error: None,
            header_written: false,
        }
    }

    /// The first write error, if any (observers cannot fail mid-run).
    pub fn finish(mut self) -> std::io::Result<W> {
        if let Some(e) = self.error.take() {
            return Err(e);
        }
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
        let (v, w) = (s.twist_linear, s.twist_angular);
        let _ = write!(row, ",{},{},{},{},{},{}", v.x, v.y, v.z, w.x, w.y, w.z);
        match &s.ik {
            Some(ik) => {
                let _ = write!(row, ",{},{},{}", ik.scale, ik.sigma_min, ik.damping);
            }
            None => row.push_str(",,,"),
        }
        writeln!(self.out, "{row}")
    }
}

impl<W: std::io::Write> Observer for CsvTrajectory<W> {
    fn on_tick(&mut self, snapshot: &Snapshot) {
        if self.error.is_none() {
            if let Err(e) = self.write_row(snapshot) {
                self.error = Some(e);
            }
        }
    }
}
