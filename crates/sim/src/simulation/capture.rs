//! Capture: the camera images the target from the true camera pose through the
//! true camera model, in the scenario's feature mode:
//! - projected: the features' analytic pixels, with visibility (image bounds,
//!   facing, occlusion by the links) and the camera's pixel imperfections;
//! - rendered: the view rendered (plate, markers, links) and the markers
//!   detected in it ([`crate::rendered`]); a marker not found whole is unseen,
//!   with the detector's reason.
//!
//! Both modes ask the same per-tick query structure of the links
//! ([`crate::link_shapes::PosedLinks`]). The frame is stamped with its capture time
//! and the encoder reading of R_0 at that instant, then latency and drops
//! decide which frame, if any, is delivered this tick.

use nalgebra::Vector2;

use super::run::{Run, Taught};
use crate::camera::{Frame, Unseen};
use crate::link_shapes::PosedLinks;
use crate::observe::FeatureSample;

impl Run<'_> {
    /// The ideal pixel of each feature at the true camera pose, or why it is not
    /// seen, with the links posed as in `links`.
    pub(crate) fn ideal_pixels(&self, links: &PosedLinks<'_>) -> Vec<Result<Vector2<f64>, Unseen>> {
        self.camera.ideal(
            &self.camera_pose(),
            &self.features_world,
            &self.face_normal,
            |a, b| links.segment_blocked(a, b),
        )
    }

    /// Captures this tick's frame at servo time `t` and returns the frame
    /// delivered now (`None`: dropped).
    pub(crate) fn capture(&mut self, t: f64) -> Option<Frame> {
        let link_poses = self.plant.link_poses();
        let links = self.links.at(&link_poses);
        let flange_rotation = self.plant.measured_flange_rotation();
        let captured = match &mut self.rendered {
            None => {
                let ideal = self.ideal_pixels(&links);
                self.camera.measure(&ideal, t, flange_rotation)
            }
            Some(rendered) => {
                let detected =
                    rendered.frame(&(self.plant.flange_pose() * self.config.mount), &links);
                Frame {
                    pixels: detected.pixels.iter().map(|p| p.ok()).collect(),
                    unseen: detected.pixels.iter().map(|p| p.err()).collect(),
                    image: Some(detected.image),
                    capture_time_s: t,
                    flange_rotation,
                }
            }
        };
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
                unseen: None,
            })
            .collect()
    }
}
