//! Teaching: settle at the desired configuration, average `teach_frames`
//! noisy frames into p* (noise would otherwise become a permanent bias of the
//! final pose), take the true camera pose as the taught pose, then place the
//! arm at the initial configuration and settle again.

use nalgebra::Vector2;

use super::plant::StepWatcher;
use super::run::{Run, Taught};
use super::SimError;

/// Watches nothing: teaching and settling are not part of the run's statistics.
struct Unwatched;

impl StepWatcher for Unwatched {
    fn after_step(&mut self, _q: &[f64], _qdot: &[f64]) {}
}

impl Run<'_> {
    /// Holds the plant still for `steps` physics steps.
    fn hold_for(&mut self, steps: usize) -> Result<(), SimError> {
        self.plant
            .advance(steps, self.dt, &mut Unwatched)
            .map_err(|fault| {
                SimError::Teach(format!(
                    "the servos cannot hold the arm still: joint {} strays {:.4} rad from its reference (stiffen servo.stiffness_nm_per_rad or raise servo.following_error_rad)",
                    fault.error.joint, fault.error.error_rad
                ))
            })
    }

    fn settle(&mut self) -> Result<(), SimError> {
        let steps = (self.config.servo.settle_s / self.dt).round() as usize;
        self.hold_for(steps)
    }

    pub(crate) fn teach(&mut self) -> Result<Taught, SimError> {
        self.settle()?;
        let n = self.features_world.len();
        let frames = self.config.teach_frames;
        let mut sums = vec![Vector2::zeros(); n];
        for _ in 0..frames {
            self.hold_for(self.steps_per_frame)?;
            let ideal = self.ideal_pixels();
            if let Some((i, reason)) = ideal
                .iter()
                .enumerate()
                .find_map(|(i, seen)| seen.as_ref().err().map(|r| (i, r)))
            {
                return Err(SimError::Teach(format!(
                    "feature {i} is not seen at the desired pose ({reason:?}); every feature must be visible where the image is taught"
                )));
            }
            let frame = self
                .camera
                .measure(&ideal, 0.0, self.plant.measured_flange_rotation());
            for (i, (pixel, sum)) in frame.pixels.iter().zip(&mut sums).enumerate() {
                let pixel = pixel.ok_or_else(|| {
                    SimError::Teach(format!("feature {i} left the image under pixel noise at the desired pose; move it away from the border"))
                })?;
                *sum += pixel;
            }
        }
        let taught = Taught {
            pose: self.camera_pose(),
            pixels: sums.iter().map(|s| s / frames as f64).collect(),
        };
        let initial = self.sim.initial_q.clone();
        self.plant.place(&initial);
        self.settle()?;
        self.camera.reset_queue();
        Ok(taught)
    }
}
