//! Perceive: the delivered frame goes through the control crate's
//! [`Perceiver`], the one path from image points to a `Measurement` that the
//! ideal loop shares. The tracker's inlier mask marks which points were used;
//! a frame the tracker rejects (its fit did not converge) is not used and the
//! last twist is held, as for a dropped frame, until [`MAX_REJECTED_IN_A_ROW`]
//! frames in a row make it a fault.

use servo_control::{Perceived, Perceiver, PerceptionError};
use servo_dynamics::CouplingWeights;
use servo_scenario::Law;
use servo_vision::VisionError;

use super::run::Run;
use super::tick::{PerceivedFrame, Taught, Vision};
use crate::observe::FeatureSample;
use crate::sensor::Frame;
use crate::summary::{Fault, FaultKind};

/// Consecutive rejected frames after which vision has failed: at 30 Hz a third
/// of a second of holding a stale twist.
pub const MAX_REJECTED_IN_A_ROW: usize = 10;

impl Run {
    /// Perceives one frame delivered at tick time `t_frame`.
    pub(crate) fn perceive(
        &mut self,
        frame: Frame,
        t_frame: f64,
        perceiver: &mut Perceiver,
        taught: &Taught,
    ) -> PerceivedFrame {
        let mut features: Vec<FeatureSample> = frame
            .pixels
            .iter()
            .zip(&frame.unseen)
            .zip(&taught.pixels)
            .enumerate()
            .map(|(i, ((pixel, unseen), desired))| FeatureSample {
                id: i as u32,
                pixel: *pixel,
                desired_pixel: *desired,
                used: false,
                unseen: *unseen,
            })
            .collect();
        let t = frame.capture_time_s;
        let vision = match perceiver.perceive(&frame.pixels, &frame.flange_rotation, t, self.period)
        {
            Ok(perceived) => {
                self.rejected_in_a_row = 0;
                for (id, inlier) in perceived.ids.iter().zip(&perceived.estimate.inliers) {
                    if let Some(sample) = features.get_mut(*id as usize) {
                        sample.used = *inlier;
                    }
                }
                Vision::Measured(Box::new(perceived))
            }
            Err(PerceptionError::Vision(VisionError::FitDidNotConverge { .. })) => {
                self.rejected_in_a_row += 1;
                Vision::Rejected((self.rejected_in_a_row >= MAX_REJECTED_IN_A_ROW).then(|| Fault {
                    kind: FaultKind::HomographyNoSolution,
                    time_s: t_frame,
                    detail: format!(
                        "the tracker rejected {MAX_REJECTED_IN_A_ROW} frames in a row (its fit did not converge)"
                    ),
                }))
            }
            Err(error) => {
                let kind = match &error {
                    PerceptionError::FeaturesLost { .. } => FaultKind::FeaturesLost,
                    // The taught image and the frames come from the same camera: a
                    // mismatch cannot happen, and would be vision's fault if it did.
                    PerceptionError::Vision(_)
                    | PerceptionError::Undistortion { .. }
                    | PerceptionError::TaughtImage(_)
                    | PerceptionError::FrameSize { .. } => FaultKind::HomographyNoSolution,
                };
                Vision::Failed(Fault {
                    kind,
                    time_s: t_frame,
                    detail: error.to_string(),
                })
            }
        };
        PerceivedFrame {
            features,
            capture_time_s: t,
            image: frame.image,
            vision,
        }
    }

    /// Hands vision's estimate to the camera, for a camera that predicts the
    /// next frame from it (the rendered camera's expected marker areas), and
    /// the robust law's coupling weights at this measurement to the plant,
    /// for a torque law that dominates that coupling. A measurement the law
    /// cannot weigh (its reference feature unseen) leaves the last weights:
    /// the law refuses the same measurement, and the run stops on it.
    pub(crate) fn feed_back(&mut self, perceived: &Perceived) {
        self.sensor.estimated(&perceived.measurement.motion);
        if let Law::Robust(law) = &self.sim.config().controller.law {
            let weights = law
                .coupling(&perceived.measurement)
                .ok()
                .and_then(|(alpha, rho)| CouplingWeights::new(alpha, rho).ok());
            if let Some(weights) = weights {
                self.plant.measured_coupling(weights);
            }
        }
    }
}
