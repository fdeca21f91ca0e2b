//! Snapshot: the tick's snapshot for the observers, with the true poses and
//! errors that only observers (never the controller) may read.

use nalgebra::Isometry3;
use servo_geometry::rotation_angle_between;

use super::run::Run;
use super::tick::{Taught, TickRecord};
use crate::observe::{LyapunovSample, Phase, Snapshot, TickEvent};
use crate::summary::PoseError;

impl Run {
    /// The true camera pose error against the taught pose.
    pub(crate) fn pose_error(&self, taught: &Taught) -> PoseError {
        let camera = self.camera_pose();
        PoseError {
            translation_m: (camera.translation.vector - taught.pose.translation.vector).norm(),
            rotation_deg: rotation_angle_between(
                &camera.rotation.to_rotation_matrix(),
                &taught.pose.rotation.to_rotation_matrix(),
            )
            .to_degrees(),
        }
    }

    /// Every robot joint's transform with the chain at `q`, the other joints
    /// at 0: the configuration the world holds.
    fn joint_transforms(&self, q: &[f64]) -> Vec<Isometry3<f64>> {
        let robot = &self.sim.robot;
        robot.joint_transforms(&self.sim.chain.robot_positions(robot, q))
    }

    /// Each chain joint's limit margin at `q`.
    fn limit_margins(&self, q: &[f64]) -> Vec<f64> {
        let joints = self.sim.chain.chain.joints();
        joints
            .iter()
            .zip(q)
            .map(|(j, &q)| j.limits.margin(q))
            .collect()
    }

    /// The snapshot of a servo tick.
    pub(crate) fn snapshot(
        &self,
        tick: u64,
        time_s: f64,
        taught: &Taught,
        record: TickRecord,
        lyapunov: Option<LyapunovSample>,
        event: Option<TickEvent>,
    ) -> Snapshot {
        let joints = self.plant.joint_state();
        let (joint_transforms, limit_margins) = match &joints {
            Some(j) => (self.joint_transforms(&j.q), self.limit_margins(&j.q)),
            None => Default::default(),
        };
        let (qdot_commanded, q_reference, q_measured, qdot_measured, torque_ratios) = match joints {
            Some(j) => (
                j.qdot_commanded,
                j.q_reference,
                j.q,
                j.qdot,
                j.torque_ratios,
            ),
            None => Default::default(),
        };
        Snapshot {
            tick,
            time_s,
            phase: Phase::Servo,
            camera_pose: self.camera_pose(),
            flange_pose: self.plant.flange_pose(),
            link_poses: self.plant.link_poses(),
            joint_transforms,
            true_error: self.pose_error(taught),
            capture_time_s: record.capture_time_s,
            e_v: record.e_v,
            e_w: record.e_w,
            frame_dropped: record.frame_dropped,
            frame_rejected: record.frame_rejected,
            features: record.features,
            image: record.image,
            vision: record.vision,
            twist: self.twist,
            ik: record.rates,
            qdot_commanded,
            q_reference,
            q_measured,
            qdot_measured,
            torque_ratios,
            limit_margins,
            lyapunov,
            event,
        }
    }
}
