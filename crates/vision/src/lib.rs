//! Vision: the pinhole camera model (eqs. 3-8), the projective homography of
//! eq. (9), the Euclidean homography of eq. (12), its decomposition (13), and
//! solution tracking over a sequence of frames.
//!
//! Pure f64 mathematics on nalgebra: no I/O, no physics, no recording.
//!
//! Conventions (DESIGN.md, "Frames and conventions"): `R` maps F* coordinates
//! to F coordinates, `m_bar = R m_bar* + x_f`, `x_h = x_f / d*`, and the plane
//! normal `n*` is expressed in F* with `n*^T m_i* > 0`. Pixels: `(0, 0)` is the
//! centre of the top-left pixel (see [`camera`]).
//!
//! Public API, by layer:
//! - [`Intrinsics`]: `new` (validating), `matrix`, `pixel_to_normalized`
//!   (`m = A^-1 p`), `normalized_to_pixel`, `project` (behind the camera is an error).
//! - [`estimate_homography`] with a [`Method`] (`Exact4`, `Dlt`, `Refined`,
//!   `Robust`) on 2D points in any one unit (pixels give `G`, normalized
//!   image-plane points give a projective `H`); [`refine`]; [`reprojection_errors`].
//! - [`euclidean_homography`] (`H = A^-1 G A`), [`decompose`] (all solutions of
//!   `H = R + x_h n*^T` with validity), [`depth_ratios`] (`alpha_i`),
//!   [`select_by_prior`].
//! - [`HomographyTracker`]: `from_config(TrackerConfig)`, `update(desired,
//!   current) -> FrameEstimate` (with the inlier mask and the [`NormalStatus`] of
//!   the branch), on normalized coordinates `m_i*`, `m_i`;
//!   [`fit_fixed_normal`], [`fixed_normal_information`] and [`normal_standard_error`]
//!   for the 6-parameter fit and the observability of `n*` (the module [`fit`]
//!   holds the tracker's fits by concern).
//! - Pixels: [`CameraModel`] (intrinsics + Brown-Conrady [`Distortion`]: pixel to
//!   undistorted normalized point in one call), [`image`] (the RGB8 image types,
//!   [`RgbImage`] owned and [`ImageView`] borrowed), [`detect`] (marker centroids
//!   from an RGB8 image, or why not), [`perspective`] (a disc's image centroid is
//!   not its centre's projection: the bias in closed form, and exact moments
//!   through the lens), [`raster`] (coverage-weighted plate renderer),
//!   [`blur`] (a disc blur of per-pixel size: defocus), [`apriltag`]
//!   (tag36h11 cells to draw, and a detector of tags' corners).
//! - [`synthetic`]: random planar scenes with ground truth (tests, benches, tables).
//! - [`VisionError`]: every failure, typed, with a conditioning figure where the
//!   geometry is degenerate.

#![warn(missing_docs)]
// Negated comparisons (`!(x > 0.0)`) are deliberate throughout: they reject NaN too.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use nalgebra::{Matrix3, Rotation3, Unit, Vector2, Vector3};

pub mod apriltag;
pub mod blur;
pub mod camera;
pub mod decomposition;
pub mod detect;
pub mod distortion;
pub mod error;
pub mod fit;
pub mod homography;
pub mod image;
mod linalg;
mod optimize;
pub mod perspective;
pub mod raster;
pub mod synthetic;
pub mod tracking;

pub use camera::Intrinsics;
pub use decomposition::{
    decompose, depth_ratios, euclidean_homography, projective_homography, select_by_prior,
    Candidate, Decomposition, Selection,
};
pub use detect::{
    chroma_noise, Detection, Detector, DetectorConfig, ExpectedMarker, MarkerReport, MarkerStatus,
    PALETTE,
};
pub use distortion::{CameraModel, Distortion, LensError};
pub use error::{View, VisionError};
pub use fit::{fit_fixed_normal, fixed_normal_information, normal_standard_error, FixedNormalFit};
pub use homography::{
    estimate_homography, refine, reprojection_errors, transfer, validate_correspondences,
    HomographyEstimate, Method, Refinement, RobustOptions,
};
pub use image::{channel, ImageError, ImageView, RgbImage};
pub use perspective::{centre_from_centroid, projected_disc, DiscInCamera, ProjectedDisc};
pub use raster::{Disc, Plate, PlateScene, RenderOptions, Renderer, Tag, TagCells};
pub use tracking::{
    FrameEstimate, HomographyTracker, NormalStatus, TrackerConfig, DEFAULT_NOISE_PX,
    DEFAULT_NORMAL_CONE_DEG, DEFAULT_OUTLIER_GATE,
};

/// One solution of the decomposition `H = R + x_h n*^T` (eq. 13).
///
/// This is the contract between `vision` and the crates above it: the control
/// crate's measurements carry it, and the tracker returns it every frame.
#[derive(Debug, Clone, PartialEq)]
pub struct PlanarMotion {
    /// `R`: maps coordinates in the desired camera frame F* to the current frame F.
    pub rotation: Rotation3<f64>,
    /// `x_h = x_f / d*`: the origin of F* seen from F, scaled by the unknown plane distance.
    pub x_h: Vector3<f64>,
    /// `n*`: the unit plane normal in F*, oriented so that `n*^T m_i* > 0`.
    pub normal: Unit<Vector3<f64>>,
}

impl PlanarMotion {
    /// `H = R + x_h n*^T` (eq. 13), the Euclidean homography of this motion.
    pub fn homography(&self) -> Matrix3<f64> {
        self.rotation.matrix() + self.x_h * self.normal.transpose()
    }
}

/// Normalized points `m` (third component > 0, usually 1) as image-plane
/// coordinates `(m_x / m_z, m_y / m_z)`; a non-finite point or `m_z <= 0` is
/// [`VisionError::NonFinite`].
pub fn image_plane(view: View, points: &[Vector3<f64>]) -> Result<Vec<Vector2<f64>>, VisionError> {
    points
        .iter()
        .enumerate()
        .map(|(index, m)| {
            let p = Vector2::new(m.x / m.z, m.y / m.z);
            if m.z > 0.0 && p.x.is_finite() && p.y.is_finite() {
                Ok(p)
            } else {
                Err(VisionError::NonFinite { view, index })
            }
        })
        .collect()
}
