//! Capture: the camera ([`crate::sensor::Sensor`]) images the truth of this
//! instant (the camera pose, the links' poses) into a frame stamped with its
//! capture time and the encoder reading of R_0 at that instant; then the
//! delivery stage's latency and drops decide which frame, if any, is
//! delivered this tick.

use super::run::Run;
use super::tick::Taught;
use crate::observe::FeatureSample;
use crate::sensor::{CameraStream, Exposure, Frame, Sensor};

impl Run {
    /// Calls `image` with the sensor, the truth of this instant stamped at
    /// servo time `t`, and the camera's random stream.
    pub(crate) fn expose<R>(
        &mut self,
        t: f64,
        image: impl FnOnce(&mut dyn Sensor, &Exposure<'_>, &mut CameraStream) -> R,
    ) -> R {
        let link_poses = self.plant.link_poses();
        let exposure = Exposure {
            camera_pose: self.camera_pose(),
            link_poses: &link_poses,
            capture_time_s: t,
            flange_rotation: self.plant.measured_flange_rotation(),
            during: &self.exposure_path,
        };
        image(&mut *self.sensor, &exposure, &mut self.camera_stream)
    }

    /// Captures this tick's frame at servo time `t` and returns the frame
    /// delivered now (`None`: dropped).
    pub(crate) fn capture(&mut self, t: f64) -> Option<Frame> {
        let captured = self.expose(t, |sensor, exposure, stream| {
            sensor.capture(exposure, stream)
        });
        self.delivery.deliver(captured, &mut self.camera_stream)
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
