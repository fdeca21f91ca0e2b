//! The flange camera behind one interface, as the plant is behind
//! [`crate::plant::Plant`] (ViSP's robots behind `vpRobot`). A
//! [`Sensor`] images the truth of one instant ([`Exposure`]) into a [`Frame`]:
//!
//! - [`ProjectedCamera`]: the features' analytic pixels through the true
//!   camera model, with visibility (image bounds, facing, occlusion by the
//!   links) and the [`point_effects`] of a real detector's output (noise,
//!   outliers, quantization);
//! - [`RenderedCamera`]: the view rendered (plate, markers, links, under the
//!   scenario's lighting), formed over the exposure through the lens
//!   ([`formation`]: motion blur, defocus, vignetting), the sensor's
//!   [`image_effects`] applied (shot and read noise), and the markers
//!   detected in it; [`TagCamera`] the same chain with AprilTags on the plate
//!   and their corners detected.
//!
//! Latency and drops are one [`Delivery`] stage that both share. The camera's
//! random stream ([`CameraStream`], seeded from the scenario's seed) is shared
//! by the point effects and the delivery's drops; image effects draw from a
//! stream of their own, so that an image's noise does not shift the drops.
//!
//! Pixel convention (the `vision` crate's): the origin is the centre of the
//! top-left pixel, so the image covers `[-0.5, width - 0.5) x [-0.5, height - 0.5)`.

mod delivery;
pub mod formation;
pub mod image_effects;
mod interface;
pub mod link_shapes;
mod of_scenario;
mod optics;
pub mod point_effects;
mod projected_camera;
pub mod render;
mod rendered_camera;
mod tag_camera;

pub use delivery::Delivery;
pub use interface::{CameraStream, ExposedInstant, Exposure, Frame, Sensor, Unseen};
pub use of_scenario::{for_scenario, stream_of};
pub use optics::Optics;
pub use projected_camera::ProjectedCamera;
pub use rendered_camera::{area_scale, unseen_of, Detected, RenderedCamera};
pub use servo_scenario::Imperfections;
pub use tag_camera::TagCamera;
