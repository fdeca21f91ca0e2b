//! The scenario's camera: the one place that matches on the feature mode.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use servo_robot::Robot;
use servo_scenario::{Config, FeatureMode};

use super::formation::Imager;
use super::interface::{CameraStream, Sensor};
use super::optics::Optics;
use super::projected_camera::ProjectedCamera;
use super::rendered_camera::RenderedCamera;
use super::tag_camera::TagCamera;
use crate::sensor::link_shapes::LinkShapes;
use crate::sensor::render::RenderError;

/// The scenario's camera (the one place that matches on the feature mode),
/// the links it sees being those of `robot` with the camera on link `tip`.
pub fn for_scenario(
    config: &Config,
    robot: &Robot,
    tip: usize,
) -> Result<Box<dyn Sensor>, RenderError> {
    let c = &config.camera;
    Ok(match c.features {
        FeatureMode::Projected => Box::new(ProjectedCamera::new(
            Optics {
                model: c.model(),
                width: c.width_px,
                height: c.height_px,
            },
            config,
            LinkShapes::seen_by_camera(robot, tip)?,
        )),
        FeatureMode::Rendered => {
            let imager = Imager::for_scenario(config, LinkShapes::seen_by_camera(robot, tip)?)?;
            match &config.target.tags {
                None => Box::new(RenderedCamera::new(imager, config)),
                Some(layout) => Box::new(TagCamera::new(
                    imager,
                    layout.tags.iter().map(|(id, _)| *id).collect(),
                )?),
            }
        }
    })
}

/// The camera's random stream of a scenario.
pub fn stream_of(config: &Config) -> CameraStream {
    ChaCha8Rng::seed_from_u64(config.seed)
}
