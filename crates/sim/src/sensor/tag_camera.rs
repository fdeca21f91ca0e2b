//! The AprilTag camera (`target.markers = "apriltag"`, rendered mode): the
//! view rendered with the plate's tags and formed into the sensor's image
//! ([`Imager`]), as the disc camera's, then the tag36h11 detector
//! ([`servo_vision::apriltag`]) finds the tags. Tag `k`'s four corners are
//! features `4k` to `4k + 3`, in the order the detector numbers them (the
//! scenario's target takes its feature positions from the same
//! [`servo_vision::apriltag::tag_corners`]). A tag the detector does not find,
//! or finds twice, gives none of its corners that frame (`Unseen::Missing`).

use std::sync::Arc;

use nalgebra::Vector2;
use servo_vision::apriltag::{TagDetection, TagDetector};
use servo_vision::RgbImage;

use super::formation::Imager;
use super::interface::{CameraStream, Exposure, Frame, Sensor, Unseen};
use crate::sensor::render::{CameraRenderer, RenderError};

/// The rendered camera of a tag target: its imaging chain and detector, and
/// the tags' IDs in feature order.
#[derive(Clone)]
pub struct TagCamera {
    imager: Imager,
    detector: TagDetector,
    ids: Vec<u16>,
}

impl TagCamera {
    /// The camera imaging through `imager` a target carrying the tags `ids`
    /// (tag `k` is features `4k..4k + 4`).
    pub fn new(imager: Imager, ids: Vec<u16>) -> Result<Self, RenderError> {
        Ok(Self {
            imager,
            detector: TagDetector::new()?,
            ids,
        })
    }

    /// The renderer.
    pub fn renderer(&self) -> &CameraRenderer {
        self.imager.renderer()
    }

    /// The image of `exposure` and every feature's pixel in it, where found.
    fn features(&mut self, exposure: &Exposure<'_>) -> (RgbImage, Vec<Option<Vector2<f64>>>) {
        let image = self.imager.image(exposure);
        // The detector refuses only an image it cannot allocate a copy of.
        let found: Vec<TagDetection> = self.detector.detect(&image.view()).unwrap_or_default();
        let pixels = self
            .ids
            .iter()
            .flat_map(|id| {
                let mut mine = found.iter().filter(|d| d.id == *id);
                match (mine.next(), mine.next()) {
                    (Some(d), None) => d.corners_px.map(Some),
                    _ => [None; 4],
                }
            })
            .collect();
        (image, pixels)
    }
}

impl Sensor for TagCamera {
    fn teach_frame(
        &mut self,
        exposure: &Exposure<'_>,
        _stream: &mut CameraStream,
    ) -> Result<Vec<Vector2<f64>>, String> {
        let (_, pixels) = self.features(exposure);
        pixels
            .iter()
            .enumerate()
            .map(|(i, pixel)| {
                pixel.ok_or_else(|| {
                    format!(
                        "tag {} (target.tag_ids[{}], features {}-{}) is not found at the desired pose; every tag must be found where the image is taught (move the camera, or change target.tag_side_m)",
                        self.ids[i / 4],
                        i / 4,
                        4 * (i / 4),
                        4 * (i / 4) + 3
                    )
                })
            })
            .collect()
    }

    fn taught(&mut self, _pixels: &[Vector2<f64>]) {}

    fn capture(&mut self, exposure: &Exposure<'_>, _stream: &mut CameraStream) -> Frame {
        let (image, pixels) = self.features(exposure);
        Frame {
            unseen: pixels
                .iter()
                .map(|p| p.is_none().then_some(Unseen::Missing))
                .collect(),
            pixels,
            image: Some(Arc::new(image)),
            capture_time_s: exposure.capture_time_s,
            flange_rotation: exposure.flange_rotation,
        }
    }
}
