//! What every sensor is and hands out: the [`Sensor`] trait, the truth of
//! an instant it images ([`Exposure`]), the [`Frame`] it captures and why a
//! feature is [`Unseen`].

use std::sync::Arc;

use nalgebra::{Isometry3, Rotation3, Vector2};
use rand_chacha::ChaCha8Rng;
use servo_vision::{PlanarMotion, RgbImage};

/// The camera's random stream: point effects and drops draw from it in turn.
pub type CameraStream = ChaCha8Rng;

/// The truth of the instant a frame is exposed: what a camera images, never
/// what a controller is given.
#[derive(Debug, Clone, Copy)]
pub struct Exposure<'a> {
    /// The true camera pose, world.
    pub camera_pose: Isometry3<f64>,
    /// True poses of the simulated links, `(robot link index, world pose)`.
    pub link_poses: &'a [(usize, Isometry3<f64>)],
    /// Servo time of the capture, s (the frame's stamp).
    pub capture_time_s: f64,
    /// R_0 from the encoders at the capture (the frame's stamp).
    pub flange_rotation: Rotation3<f64>,
    /// The physics states within the exposure before the capture, oldest
    /// first, the first at or before the exposure's start: empty for an
    /// instantaneous exposure, and for a camera that has not moved.
    pub during: &'a [ExposedInstant],
}

/// The truth of one instant within an exposure.
#[derive(Debug, Clone, PartialEq)]
pub struct ExposedInstant {
    /// Servo time, s.
    pub time_s: f64,
    /// The true camera pose, world.
    pub camera_pose: Isometry3<f64>,
    /// True poses of the simulated links, as in [`Exposure::link_poses`].
    pub link_poses: Vec<(usize, Isometry3<f64>)>,
}

/// A camera of the loop. A clone is the same camera in the same state (its
/// effects' random streams included).
pub trait Sensor: dyn_clone::DynClone + Send {
    /// One teach frame at the desired pose: every feature's pixel, or why the
    /// image cannot be taught there (every feature must be seen whole).
    fn teach_frame(
        &mut self,
        exposure: &Exposure<'_>,
        stream: &mut CameraStream,
    ) -> Result<Vec<Vector2<f64>>, String>;

    /// Teaching is over: the taught image p*, by feature ID.
    fn taught(&mut self, pixels: &[Vector2<f64>]);

    /// One servo frame, stamped with the exposure's time and R_0.
    fn capture(&mut self, exposure: &Exposure<'_>, stream: &mut CameraStream) -> Frame;

    /// Vision's estimate from the frame just perceived: the explicit feedback
    /// of a camera that predicts the next frame from it (the rendered camera's
    /// expected marker areas). Nothing true ever comes this way.
    fn estimated(&mut self, _motion: &PlanarMotion) {}
}

dyn_clone::clone_trait_object!(Sensor);

/// One captured frame: per feature ID (index), the measured pixel when seen,
/// stamped with its capture time and the encoder reading of that instant.
///
/// The rule of the loop: an image is paired with the flange orientation read
/// when it was captured, and the controller is given the capture time, so that
/// latency delays the pair together (a real system timestamps images and looks
/// the encoders up at the stamp).
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    /// Measured pixels by feature ID; `None` when not seen.
    pub pixels: Vec<Option<Vector2<f64>>>,
    /// Why each feature is not seen (`None` where seen, or where noise pushed
    /// it out of the image).
    pub unseen: Vec<Option<Unseen>>,
    /// The rendered image (rendered mode).
    pub image: Option<Arc<RgbImage>>,
    /// Servo time of the capture, s.
    pub capture_time_s: f64,
    /// R_0 from the encoders at the capture.
    pub flange_rotation: Rotation3<f64>,
}

impl Frame {
    /// How many features are seen.
    pub fn visible_count(&self) -> usize {
        self.pixels.iter().filter(|p| p.is_some()).count()
    }
}

/// Why a feature is not seen or not used (for snapshots and fault details).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Unseen {
    /// Projected mode: behind the camera.
    BehindCamera,
    /// Projected mode: outside the image (or beyond the lens's invertible region).
    OutsideImage,
    /// Projected mode: the camera sees the plate's back.
    BackFacing,
    /// Projected mode: a link blocks the ray.
    Occluded,
    /// Rendered mode: the detector found no blob of the marker's colour (or
    /// not the tag whose corner the feature is).
    Missing,
    /// Rendered mode: the marker's blob touches the image border.
    CutByBorder,
    /// Rendered mode: the blob holds another marker's colour, or is too large.
    Merged,
    /// Rendered mode: less than 95% of the expected area is visible.
    PartlyHidden {
        /// Detected over expected area.
        visible_fraction: f64,
    },
    /// Rendered mode: the colour is in several blobs (an occluder splits it).
    Fragmented {
        /// Number of blobs.
        pieces: usize,
    },
}

impl Unseen {
    /// A short name (`partly_hidden`), for snapshots, recordings and fault details.
    pub fn as_str(&self) -> &'static str {
        match self {
            Unseen::BehindCamera => "behind_camera",
            Unseen::OutsideImage => "outside_image",
            Unseen::BackFacing => "back_facing",
            Unseen::Occluded => "occluded",
            Unseen::Missing => "missing",
            Unseen::CutByBorder => "cut_by_border",
            Unseen::Merged => "merged",
            Unseen::PartlyHidden { .. } => "partly_hidden",
            Unseen::Fragmented { .. } => "fragmented",
        }
    }
}
