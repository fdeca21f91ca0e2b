//! Capture: the camera images the target from the true camera pose, with
//! visibility (image bounds, facing, occlusion by the plant's links) and the
//! camera's imperfections; the frame is stamped with its capture time and the
//! encoder reading of R_0 at that instant, then latency and drops decide which
//! frame, if any, is delivered this tick.

use nalgebra::Vector2;

use super::run::{Run, Taught};
use crate::camera::{Frame, Unseen};
use crate::observe::FeatureSample;

impl Run<'_> {
    /// The ideal pixel of each feature at the true camera pose, or why it is not seen.
    pub(crate) fn ideal_pixels(&self) -> Vec<Result<Vector2<f64>, Unseen>> {
        let pose = self.camera_pose();
        let plant = &*self.plant;
        self.camera
            .ideal(&pose, &self.features_world, &self.face_normal, |a, b| {
                plant.segment_blocked(a, b)
            })
    }

    /// Captures this tick's frame at servo time `t` and returns the frame
    /// delivered now (`None`: dropped).
    pub(crate) fn capture(&mut self, t: f64) -> Option<Frame> {
        let ideal = self.ideal_pixels();
        let captured = self
            .camera
            .measure(&ideal, t, self.plant.measured_flange_rotation());
        self.camera.deliver(captured)
    }

    /// Every feature unseen (a dropped frame), with its desired pixel.
    pub(crate) fn unseen_features(&self, taught: &Taught) -> Vec<FeatureSample> {
        taught
            .pixels
            .iter()
            .enumerate()
            .map(|(i, p)| FeatureSample {
                id: i as u32,
                pixel: None,
                desired_pixel: *p,
                used: false,
            })
            .collect()
    }
}
