//! Observe: the tick's snapshot, with the true poses and errors that only
//! observers (never the controller) may read.

use servo_control::Evaluation;
use servo_geometry::rotation_angle_between;

use super::run::{Run, Taught, TickRecord};
use crate::observe::{LyapunovSample, Observer, ObserverError, Phase, Snapshot, TickEvent};
use crate::summary::{Fault, PoseError, StopReason};

/// The run's observers. One that fails is told nothing more; the others keep
/// receiving every snapshot, the failing tick's included.
pub(crate) struct Observers<'o, 'a> {
    list: &'o mut [&'a mut dyn Observer],
    failed: Vec<bool>,
}

impl<'o, 'a> Observers<'o, 'a> {
    pub(crate) fn new(list: &'o mut [&'a mut dyn Observer]) -> Self {
        let failed = vec![false; list.len()];
        Self { list, failed }
    }

    /// Calls `call` on every observer that has not failed; returns the first
    /// new failure as `observer: error`.
    pub(crate) fn each(
        &mut self,
        mut call: impl FnMut(&mut dyn Observer) -> Result<(), ObserverError>,
    ) -> Option<String> {
        let mut first = None;
        for (observer, failed) in self.list.iter_mut().zip(&mut self.failed) {
            if *failed {
                continue;
            }
            if let Err(e) = call(&mut **observer) {
                *failed = true;
                first.get_or_insert_with(|| format!("{}: {e}", observer.name()));
            }
        }
        first
    }
}

/// The evaluator's V(t) against its envelopes, when it has them.
pub(crate) fn lyapunov_sample(evaluation: &Evaluation) -> Option<LyapunovSample> {
    Some(LyapunovSample {
        v: evaluation.lyapunov,
        v_envelope: evaluation.lyapunov_envelope?,
        z_norm: evaluation.z_norm,
        z_envelope: evaluation.z_envelope?,
    })
}

impl Run<'_> {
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

    /// The snapshot of a servo tick.
    pub(crate) fn snapshot(
        &self,
        tick: u64,
        time_s: f64,
        taught: &Taught,
        record: TickRecord,
        lyapunov: Option<LyapunovSample>,
        outcome: Option<&(StopReason, Option<Fault>)>,
    ) -> Snapshot {
        let joints = self.plant.joint_state();
        let (qdot_commanded, q_reference, q_measured, qdot_measured) = match joints {
            Some(j) => (j.qdot_commanded, j.q_reference, j.q, j.qdot),
            None => Default::default(),
        };
        Snapshot {
            tick,
            time_s,
            phase: Phase::Servo,
            camera_pose: self.camera_pose(),
            flange_pose: self.plant.flange_pose(),
            link_poses: self.plant.link_poses(),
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
            lyapunov,
            event: outcome.map(|(reason, fault)| TickEvent::Stopped(*reason, fault.clone())),
        }
    }
}
