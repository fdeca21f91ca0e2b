//! One path from image points to a [`Measurement`], for every camera (ViSP's
//! `vpFeatureBuilder` is the model): the sandbox's rendered or simulated camera and
//! the vision path of [`crate::ideal_loop`] both hand the pixels of a delivered
//! frame to a [`Perceiver`], which converts them to undistorted normalized
//! coordinates with the believed camera model (intrinsics and lens distortion), runs
//! the homography tracker and pairs every seen feature with its taught (desired)
//! image point. Vision and the controller only ever see undistorted normalized
//! points; the measurement's pixels stay the delivered (distorted) ones.
//!
//! Time rule: a [`Measurement`] carries the CAPTURE time of its image, never the time
//! it reaches the controller, and the flange rotation `R_0` handed in with it must be
//! the one the encoders read at that capture. `R_0` and the image then describe the
//! same instant, as (39)-(40) assume; latency is the caller's to model (the gain
//! check's [`crate::SampledLoop::latency_frames`]).

use nalgebra::{Matrix6, Rotation3, Vector2, Vector3};
use servo_vision::{
    fixed_normal_information, CameraModel, FrameEstimate, HomographyTracker, Intrinsics, LensError,
    VisionError,
};

use crate::error_system::{rotation_error, translation_error};
use crate::measurement::{FeatureObservation, Measurement, ReferenceFeature};

/// The homography needs at least this many points.
const MIN_FEATURES: usize = 4;

/// One feature of the taught (desired) image.
#[derive(Debug, Clone, PartialEq)]
pub struct TaughtFeature {
    /// The feature's identity.
    pub id: u32,
    /// Desired image point `(u_i*, v_i*)`, px (eq. 8).
    pub pixel: Vector2<f64>,
    /// Desired normalized coordinates `m_i*` from the believed camera model (eq. 7,
    /// lens undone).
    pub normalized: Vector2<f64>,
}

/// What a [`Perceiver`] makes of one frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Perceived {
    /// What the controller receives; `time_s` is the capture time.
    pub measurement: Measurement,
    /// The tracker's estimate; its `alpha[k]` belongs to `ids[k]`.
    pub estimate: FrameEstimate,
    /// The feature playing `O_1`.
    pub reference_id: u32,
    /// `e_v` of the reference feature, eqs. (21)-(24).
    pub e_v: Vector3<f64>,
    /// `e_w = u theta = log R`, eq. (17).
    pub e_w: Vector3<f64>,
    /// The IDs of the features the tracker used, in taught order.
    pub ids: Vec<u32>,
    /// `J^T J` of the estimate's fixed-normal fit over its inlier points, in
    /// pixels (tangent order `[w; dx]` of `R <- exp(w) R`, `x_h <- x_h + dx`):
    /// with pixel noise of standard deviation `sigma` the estimate's covariance
    /// is about `sigma^2 (J^T J)^-1`. What the convergence rule weighs the
    /// frame by.
    pub pose_information: Matrix6<f64>,
}

/// Why a frame gave no [`Measurement`], or a taught image no [`Perceiver`].
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PerceptionError {
    /// The taught image is unusable.
    #[error("taught image: {0}")]
    TaughtImage(String),
    /// A frame whose slots do not match the taught image.
    #[error("the frame has {got} feature slots; the taught image has {expected}")]
    FrameSize {
        /// Features in the taught image.
        expected: usize,
        /// Slots in the frame.
        got: usize,
    },
    /// Fewer than 4 features seen, or the reference feature not seen.
    #[error(
        "features lost: {visible} of {taught} visible (at least 4 needed), reference feature {reference_id} {}; not seen: {lost:?}",
        if *reference_visible { "visible" } else { "lost" }
    )]
    FeaturesLost {
        /// Features seen.
        visible: usize,
        /// Features in the taught image.
        taught: usize,
        /// The reference feature.
        reference_id: u32,
        /// Whether the reference feature was seen.
        reference_visible: bool,
        /// The IDs not seen, in taught order.
        lost: Vec<u32>,
    },
    /// A delivered pixel that the believed lens maps to no ray (outside the lens
    /// model's invertible region).
    #[error("feature {id}: {error}")]
    Undistortion {
        /// The feature.
        id: u32,
        /// Why the pixel has no ray.
        error: LensError,
    },
    /// The tracker failed on the frame (it keeps its last good state).
    #[error("vision: {0}")]
    Vision(#[from] VisionError),
}

/// From delivered pixels to a [`Measurement`]: owns the taught image, the believed
/// camera model, the homography tracker and the resolved reference feature.
#[derive(Debug, Clone)]
pub struct Perceiver {
    camera: CameraModel,
    taught: Vec<TaughtFeature>,
    reference_slot: usize,
    tracker: HomographyTracker,
    buffers: FrameBuffers,
}

/// Per-frame buffers, kept so that a frame allocates only what it returns.
#[derive(Debug, Clone, Default)]
struct FrameBuffers {
    /// The taught slots seen in the frame, in taught order.
    seen: Vec<usize>,
    /// Their normalized points, current (`m_i`) and desired (`m_i*`), third component 1.
    current: Vec<Vector3<f64>>,
    desired: Vec<Vector3<f64>>,
}

impl Perceiver {
    /// A perceiver for the taught image `(id, desired pixel)` (slot `k` of every later
    /// frame is feature `taught[k]`; with IDs `0..n` a frame is indexed by ID), the
    /// believed intrinsics of a distortion-free camera, the reference choice
    /// (resolved here, once, on the taught image) and a tracker:
    /// [`Perceiver::with_camera`] with [`CameraModel::pinhole`].
    pub fn new(
        intrinsics: Intrinsics,
        taught: &[(u32, Vector2<f64>)],
        reference: ReferenceFeature,
        tracker: HomographyTracker,
    ) -> Result<Self, PerceptionError> {
        Self::with_camera(CameraModel::pinhole(intrinsics), taught, reference, tracker)
    }

    /// As [`Perceiver::new`], with the believed camera model: every pixel, taught or
    /// delivered, is undistorted by it (`m = D^-1(A^-1 p)`, eqs. 5, 7). Refuses fewer
    /// than 4 features, repeated IDs, non-finite pixels, taught pixels the lens maps
    /// to no ray and a reference ID that is not taught.
    pub fn with_camera(
        camera: CameraModel,
        taught: &[(u32, Vector2<f64>)],
        reference: ReferenceFeature,
        tracker: HomographyTracker,
    ) -> Result<Self, PerceptionError> {
        if taught.len() < MIN_FEATURES {
            return Err(PerceptionError::TaughtImage(format!(
                "{} features; the homography needs at least {MIN_FEATURES}",
                taught.len()
            )));
        }
        for (k, (id, pixel)) in taught.iter().enumerate() {
            if taught[..k].iter().any(|(other, _)| other == id) {
                return Err(PerceptionError::TaughtImage(format!(
                    "feature id {id} appears twice"
                )));
            }
            if !pixel.iter().all(|x| x.is_finite()) {
                return Err(PerceptionError::TaughtImage(format!(
                    "feature {id} has a non-finite pixel ({}, {})",
                    pixel.x, pixel.y
                )));
            }
        }
        let taught: Vec<TaughtFeature> = taught
            .iter()
            .map(|&(id, pixel)| {
                let normalized = camera.pixel_to_normalized(&pixel).map_err(|error| {
                    PerceptionError::TaughtImage(format!("feature {id}: {error}"))
                })?;
                Ok(TaughtFeature {
                    id,
                    pixel,
                    normalized,
                })
            })
            .collect::<Result<_, PerceptionError>>()?;
        let reference_id = reference
            .resolve(taught.iter().map(|f| (f.id, &f.normalized)))
            .ok_or_else(|| {
                PerceptionError::TaughtImage(format!(
                    "the reference feature {reference:?} is not taught"
                ))
            })?;
        let reference_slot = taught
            .iter()
            .position(|f| f.id == reference_id)
            .expect("resolved on these features");
        Ok(Self {
            camera,
            taught,
            reference_slot,
            tracker,
            buffers: FrameBuffers::default(),
        })
    }

    /// The taught image, in slot order.
    pub fn taught(&self) -> &[TaughtFeature] {
        &self.taught
    }

    /// The believed intrinsics.
    pub fn intrinsics(&self) -> &Intrinsics {
        self.camera.intrinsics()
    }

    /// The believed camera model (intrinsics and lens).
    pub fn camera(&self) -> &CameraModel {
        &self.camera
    }

    /// The ID of the feature playing `O_1`.
    pub fn reference_id(&self) -> u32 {
        self.taught[self.reference_slot].id
    }

    /// The tracker (e.g. to carry an established `n*` to another run).
    pub fn tracker(&self) -> &HomographyTracker {
        &self.tracker
    }

    /// One delivered frame: `pixels[k]` is the pixel of taught feature `k`, `None` when
    /// not seen; `flange_rotation` is `R_0` read at `capture_time_s` (the module's time
    /// rule). Needs at least 4 seen features including the reference; the tracker
    /// (eqs. 11-13) fits the seen ones, and the reference gives `e_v` (21)-(24) and
    /// `e_w` (17).
    ///
    /// # Example
    ///
    /// ```
    /// use nalgebra::{Isometry3, Point3, Rotation3, Unit, Vector2, Vector3};
    /// use servo_control::{Perceiver, PerceptionError, ReferenceFeature};
    /// use servo_vision::{HomographyTracker, Intrinsics, TrackerConfig};
    ///
    /// let a = Intrinsics::new(800.0, 800.0, 319.5, 239.5, 0.0).unwrap();
    /// // A plate 0.5 m ahead of the taught camera: centre (ID 0) and four corners.
    /// let plate = [(0.0, 0.0), (-0.1, -0.1), (0.1, -0.1), (0.1, 0.1), (-0.1, 0.1)]
    ///     .map(|(x, y)| Point3::new(x, y, 0.5));
    /// let seen_from = |camera: &Isometry3<f64>| -> Vec<Vector2<f64>> {
    ///     plate.iter().map(|p| a.project(&camera.inverse_transform_point(p).coords).unwrap()).collect()
    /// };
    /// let taught: Vec<(u32, Vector2<f64>)> =
    ///     seen_from(&Isometry3::identity()).into_iter().enumerate().map(|(i, p)| (i as u32, p)).collect();
    /// let tracker = HomographyTracker::from_config(TrackerConfig {
    ///     normal_cone: 0.3,
    ///     ..TrackerConfig::new(Unit::new_normalize(Vector3::z()), a)
    /// })
    /// .unwrap();
    /// let mut perceiver =
    ///     Perceiver::new(a, &taught, ReferenceFeature::NearestDesiredPrincipalPoint, tracker).unwrap();
    ///
    /// // The camera moved; the frame delivered now was captured at t = 2.0 s.
    /// let camera = Isometry3::new(Vector3::new(0.05, -0.03, -0.1), Vector3::new(0.1, 0.2, 0.05));
    /// let mut frame: Vec<Option<Vector2<f64>>> = seen_from(&camera).into_iter().map(Some).collect();
    /// let r_0 = Rotation3::identity(); // read from the encoders at the capture
    /// let perceived = perceiver.perceive(&frame, &r_0, 2.0, 1.0 / 30.0).unwrap();
    /// assert_eq!(perceived.measurement.time_s, 2.0);
    /// assert_eq!(perceived.reference_id, 0);
    /// // e_w = log R: the camera turned by |(0.1, 0.2, 0.05)| rad.
    /// assert!((perceived.e_w.norm() - Vector3::new(0.1f64, 0.2, 0.05).norm()).abs() < 1e-9);
    ///
    /// // Two corners hidden: too few features for the homography.
    /// frame[1] = None;
    /// frame[3] = None;
    /// let lost = perceiver.perceive(&frame, &r_0, 2.1, 1.0 / 30.0).unwrap_err();
    /// assert!(matches!(lost, PerceptionError::FeaturesLost { visible: 3, .. }));
    /// ```
    pub fn perceive(
        &mut self,
        pixels: &[Option<Vector2<f64>>],
        flange_rotation: &Rotation3<f64>,
        capture_time_s: f64,
        camera_period_s: f64,
    ) -> Result<Perceived, PerceptionError> {
        if pixels.len() != self.taught.len() {
            return Err(PerceptionError::FrameSize {
                expected: self.taught.len(),
                got: pixels.len(),
            });
        }
        let FrameBuffers {
            seen,
            current,
            desired,
        } = &mut self.buffers;
        seen.clear();
        seen.extend((0..pixels.len()).filter(|&k| pixels[k].is_some()));
        let reference_visible = pixels[self.reference_slot].is_some();
        if seen.len() < MIN_FEATURES || !reference_visible {
            return Err(PerceptionError::FeaturesLost {
                visible: seen.len(),
                taught: self.taught.len(),
                reference_id: self.taught[self.reference_slot].id,
                reference_visible,
                lost: self
                    .taught
                    .iter()
                    .zip(pixels)
                    .filter(|(_, pixel)| pixel.is_none())
                    .map(|(taught, _)| taught.id)
                    .collect(),
            });
        }
        // The only place a delivered pixel becomes a normalized point.
        current.clear();
        desired.clear();
        for &k in seen.iter() {
            let (taught, pixel) = (&self.taught[k], pixels[k].expect("seen"));
            let m = self.camera.pixel_to_normalized(&pixel).map_err(|error| {
                PerceptionError::Undistortion {
                    id: taught.id,
                    error,
                }
            })?;
            current.push(m.push(1.0));
            desired.push(taught.normalized.push(1.0));
        }
        let metric = self.camera.intrinsics().pixel_metric();
        let estimate = self.tracker.update(desired, current)?;
        let inlier_desired: Vec<Vector2<f64>> = desired
            .iter()
            .zip(&estimate.inliers)
            .filter(|(_, &inlier)| inlier)
            .map(|(m, _)| m.xy())
            .collect();
        let pose_information = fixed_normal_information(
            &inlier_desired,
            &estimate.motion.normal,
            &estimate.motion.rotation,
            &estimate.motion.x_h,
            &metric,
        );
        let features: Vec<FeatureObservation> = seen
            .iter()
            .zip(current.iter())
            .zip(&estimate.alpha)
            .map(|((&k, m), &alpha)| {
                let taught = &self.taught[k];
                FeatureObservation {
                    id: taught.id,
                    pixel: pixels[k].expect("seen"),
                    desired_pixel: taught.pixel,
                    normalized: m.xy(),
                    desired_normalized: taught.normalized,
                    alpha,
                }
            })
            .collect();
        let reference_id = self.reference_id();
        let reference = features
            .iter()
            .find(|f| f.id == reference_id)
            .expect("the reference feature is seen");
        let e_v = translation_error(
            &reference.normalized,
            &reference.desired_normalized,
            reference.alpha,
        );
        let ids = features.iter().map(|f| f.id).collect();
        Ok(Perceived {
            e_w: rotation_error(&estimate.motion.rotation),
            e_v,
            reference_id,
            ids,
            pose_information,
            measurement: Measurement {
                features,
                motion: estimate.motion.clone(),
                flange_rotation: *flange_rotation,
                time_s: capture_time_s,
                camera_period_s,
            },
            estimate,
        })
    }
}

#[cfg(test)]
mod tests {
    use nalgebra::{Isometry3, Matrix6, Point3, Rotation3, Unit, Vector2, Vector3, Vector6};
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use rand_distr::{Distribution, Normal};
    use servo_vision::{HomographyTracker, Intrinsics, TrackerConfig};

    use super::Perceiver;
    use crate::measurement::ReferenceFeature;

    /// The pose information predicts the estimate's scatter: over 3000 frames
    /// with 0.3 px of pixel noise near the taught pose, the sample covariance of
    /// `[log R; x_h]` along each eigenvector of `sigma^2 (J^T J)^-1` is within
    /// 12% of the prediction (3000 draws resolve a variance to 2.6%; the
    /// linearization and the tracker's normal belief account for the rest).
    #[test]
    fn the_pose_information_predicts_the_estimates_scatter_under_pixel_noise() {
        let a = Intrinsics::new(800.0, 800.0, 319.5, 239.5, 0.0).unwrap();
        let plate: Vec<Point3<f64>> = [
            (-0.080, -0.070),
            (0.070, -0.080),
            (0.085, 0.060),
            (-0.060, 0.080),
            (0.000, -0.030),
            (0.030, 0.025),
            (-0.035, 0.010),
            (0.050, -0.045),
        ]
        .iter()
        .map(|&(x, y)| Point3::new(x, y, 0.45))
        .collect();
        let seen_from = |camera: &Isometry3<f64>| -> Vec<Vector2<f64>> {
            plate
                .iter()
                .map(|p| {
                    a.project(&camera.inverse_transform_point(p).coords)
                        .unwrap()
                })
                .collect()
        };
        let taught: Vec<(u32, Vector2<f64>)> = seen_from(&Isometry3::identity())
            .into_iter()
            .enumerate()
            .map(|(i, p)| (i as u32, p))
            .collect();
        let tracker = HomographyTracker::from_config(TrackerConfig {
            noise_px: 0.3,
            ..TrackerConfig::new(Unit::new_normalize(Vector3::z()), a)
        })
        .unwrap();
        let mut perceiver = Perceiver::new(
            a,
            &taught,
            ReferenceFeature::NearestDesiredPrincipalPoint,
            tracker,
        )
        .unwrap();
        // 2 mm and 0.2 deg from the taught pose, as a converged loop sits.
        let camera = Isometry3::new(
            Vector3::new(0.002, -0.001, 0.001),
            Vector3::new(0.002, -0.003, 0.001),
        );
        let exact = seen_from(&camera);
        let noise = Normal::new(0.0, 0.3).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let (mut samples, mut information) = (Vec::new(), Matrix6::zeros());
        for k in 0..3000 {
            let frame: Vec<Option<Vector2<f64>>> = exact
                .iter()
                .map(|p| Some(p + Vector2::new(noise.sample(&mut rng), noise.sample(&mut rng))))
                .collect();
            let perceived = perceiver
                .perceive(&frame, &Rotation3::identity(), k as f64 * 0.032, 0.032)
                .unwrap();
            let motion = &perceived.measurement.motion;
            samples.push(Vector6::new(
                perceived.e_w.x,
                perceived.e_w.y,
                perceived.e_w.z,
                motion.x_h.x,
                motion.x_h.y,
                motion.x_h.z,
            ));
            information += perceived.pose_information;
        }
        let n = samples.len() as f64;
        let mean = samples.iter().sum::<Vector6<f64>>() / n;
        let sample = samples
            .iter()
            .map(|s| (s - mean) * (s - mean).transpose())
            .sum::<Matrix6<f64>>()
            / (n - 1.0);
        let predicted = (information / n).try_inverse().unwrap() * 0.3f64.powi(2);
        let eigen = predicted.symmetric_eigen();
        for (i, value) in eigen.eigenvalues.iter().enumerate() {
            let v = eigen.eigenvectors.column(i);
            let ratio = (v.transpose() * sample * v)[(0, 0)] / value;
            assert!(
                (0.88..1.12).contains(&ratio),
                "eigenvector {i} ({value:.3e}): sample / predicted variance = {ratio:.3}"
            );
        }
    }
}
