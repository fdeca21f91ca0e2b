//! Still views of a scenario's camera, outside a run: the image the camera
//! would see at a joint configuration (the arm placed kinematically, at rest),
//! or at the true poses of a run's snapshot. `servo render` and the benchmarks
//! use them; a run renders through the same [`CameraRenderer`] and [`LinkShapes`].

use nalgebra::Isometry3;
use servo_vision::RgbImage;

use super::error::SimError;
use super::resolved::Simulation;
use crate::sensor::formation::Imager;
use crate::sensor::link_shapes::LinkShapes;
use crate::sensor::render::{CameraRenderer, RenderError};

/// A scenario's camera with the scene it looks at.
pub struct CameraView {
    imager: Imager,
}

impl CameraView {
    /// The renderer (true camera model, plate, markers, lighting).
    pub fn renderer(&self) -> &CameraRenderer {
        self.imager.renderer()
    }

    /// The links' shapes.
    pub fn links(&self) -> &LinkShapes {
        self.imager.links()
    }

    /// The renderer's image from `camera_pose` (world) with the links at
    /// `link_poses` (`(robot link index, world pose)`, as in a snapshot):
    /// the scene under its lighting, before the lens and the sensor.
    pub fn render(
        &self,
        camera_pose: &Isometry3<f64>,
        link_poses: &[(usize, Isometry3<f64>)],
    ) -> RgbImage {
        self.renderer()
            .render(camera_pose, &self.links().at(link_poses))
    }

    /// The image the scenario's camera reads out from the same still view:
    /// the lens (defocus, vignetting) and the sensor's noise, from the
    /// run's image stream (so the first frame of a run at this pose has the
    /// same noise), without motion blur.
    pub fn sensor_image(
        &self,
        camera_pose: &Isometry3<f64>,
        link_poses: &[(usize, Isometry3<f64>)],
    ) -> RgbImage {
        self.imager.clone().still(camera_pose, link_poses)
    }

    /// The depth image (camera z, m; infinite where nothing is seen) of the same view.
    pub fn depth(
        &self,
        camera_pose: &Isometry3<f64>,
        link_poses: &[(usize, Isometry3<f64>)],
    ) -> Vec<f32> {
        self.renderer()
            .depth(camera_pose, &self.links().at(link_poses))
    }
}

impl Simulation {
    /// The scenario's camera and scene, for still views.
    pub fn camera_view(&self) -> Result<CameraView, SimError> {
        let links = LinkShapes::seen_by_camera(&self.robot, self.tip).map_err(RenderError::from)?;
        Ok(CameraView {
            imager: Imager::for_scenario(self.config(), links)?,
        })
    }

    /// The true camera pose and link poses (world) with the chain at joint
    /// values `q` (base first), the arm placed kinematically (no gravity sag).
    pub fn poses_at(&self, q: &[f64]) -> (Isometry3<f64>, Vec<(usize, Isometry3<f64>)>) {
        let mut all = vec![0.0; self.robot.joints.len()];
        for (&j, &value) in self.chain.joints.iter().zip(q) {
            all[j] = value;
        }
        let poses = self.robot.link_poses(&all);
        let base = poses[self.base].inverse();
        let links: Vec<(usize, Isometry3<f64>)> = poses
            .iter()
            .enumerate()
            .map(|(link, pose)| (link, base * pose))
            .collect();
        let camera = links[self.tip].1 * self.config().mount;
        (camera, links)
    }
}
