//! The rendered camera: the camera's view is rendered ([`crate::sensor::render`])
//! and formed into the sensor's image ([`crate::sensor::formation`]), and the markers are detected in it
//! ([`servo_vision::detect`]); a marker the detector does not report whole is
//! not used, and the frame says why ([`Unseen`]).
//!
//! # Expected areas: the previous estimate, not the truth
//!
//! The detector judges "partly hidden" (< 95% of the expected area) and "merged"
//! (> 1/0.95 of it) against an expected image area per marker. In the loop that
//! area comes from what vision measured, never from the simulator's truth: the
//! taught area `a_i*` of marker `i` (measured at teach time) mapped by the
//! previous frame's estimated homography `H` (the tracker's, eq. 13). The plane
//! maps `m* -> m = H m* / (h_3^T m*)`, whose Jacobian determinant is
//! `det H / (h_3^T m*)^3`; through the believed lens, pixel areas change by
//! `det dD(m) / det dD(m*)` on top. So
//!
//! ```text
//! a_i = a_i* |det H| / (h_3^T m_i*)^3 * det dD(m_i) / det dD(m_i*)
//! ```
//!
//! which accounts for depth (the depth ratio alpha of eq. 14 enters through
//! `h_3^T m*`) and for foreshortening of a tilted view, where the taught area
//! scaled by `1 / alpha^2` alone misses the tilt. The estimate lags one frame
//! (at 30 Hz the approach changes an area by well under 1% per frame, against a
//! 5% tolerance).
//!
//! Before the first estimate (the first frame, which may start far from the
//! taught view) the frame bootstraps its own areas from three detections of the
//! same image, none of them using the truth: (1) with the taught areas times 16,
//! so that every marker seen as one blob comes back "partly hidden" with its
//! measured area; (2) with each such marker's own measured area, so that each
//! comes back detected with its blob's centroid; (3) with the areas mapped by a
//! homography fitted (DLT, believed-undistorted points) to those centroids, as
//! above. The frame is (3)'s report. A partly hidden marker's blob enters the
//! fit of (2) slightly biased but is judged in (3) against its mapped area, so it
//! is reported, not used. With fewer than 4 blobs the frame is instead judged
//! against the taught areas times the median ratio of measured to taught area
//! (the global change of scale). (A global scale alone, judged in (2), lost
//! every marker whose area a tilted first view changes by more than 5% from the
//! median, and a hidden marker could then leave fewer than 4.)
//!
//! At teach time the expected areas are the truth's
//! ([`CameraRenderer::true_areas_px`] at the true pose): teaching is the simulator's setup, like its check that every
//! feature is seen where the image is taught; what is taught is the measured area.
//!
//! The imaging chain ([`Imager`]: exposure, lens, the sensor's noise) forms
//! every frame, teach frames included, before the detector sees it.

use std::sync::Arc;

use nalgebra::{Isometry3, Matrix2, Matrix3, Vector2};
use servo_scenario::Config;
use servo_vision::detect::MarkerReport;
use servo_vision::detect::{Detector, DetectorConfig, ExpectedMarker, MarkerStatus};
use servo_vision::{estimate_homography, CameraModel, Method, PlanarMotion, RgbImage};

use super::formation::Imager;
use super::interface::{CameraStream, Exposure, Frame, Sensor, Unseen};
use crate::sensor::render::CameraRenderer;

/// One rendered and detected frame.
#[derive(Debug, Clone)]
pub struct Detected {
    /// Per marker (feature ID): its centroid when detected whole, else why not.
    pub pixels: Vec<Result<Vector2<f64>, Unseen>>,
    /// Per marker: the detected area, px^2, when detected.
    pub areas_px: Vec<Option<f64>>,
    /// The image the detector saw.
    pub image: Arc<RgbImage>,
}

/// What a detector status means for the loop: a centroid, or why there is none.
pub fn unseen_of(status: &MarkerStatus) -> Result<Vector2<f64>, Unseen> {
    match status {
        MarkerStatus::Detected(d) => Ok(d.centroid_px),
        MarkerStatus::Missing => Err(Unseen::Missing),
        MarkerStatus::CutByBorder => Err(Unseen::CutByBorder),
        MarkerStatus::Merged { .. } => Err(Unseen::Merged),
        MarkerStatus::PartlyHidden { visible_fraction } => Err(Unseen::PartlyHidden {
            visible_fraction: *visible_fraction,
        }),
        MarkerStatus::Fragmented { pieces, .. } => Err(Unseen::Fragmented { pieces: *pieces }),
    }
}

/// The rendered camera of a run: its imaging chain, detector, and the areas
/// it expects.
#[derive(Clone)]
pub struct RenderedCamera {
    imager: Imager,
    detector: Detector,
    /// What vision believes the camera is (for the expected areas).
    believed: CameraModel,
    /// The target frame in the world (the true camera pose in it sets the
    /// expected areas of a teach frame).
    plate_pose: Isometry3<f64>,
    /// Frames averaged into the taught image, and each marker's mean area so far.
    teach_frames: usize,
    teach_areas: Vec<f64>,
    /// Taught centroids and areas, by marker; empty before teaching.
    taught: Vec<(Vector2<f64>, f64)>,
    /// The last estimate of the motion from the taught view.
    last_motion: Option<PlanarMotion>,
}

impl RenderedCamera {
    /// The rendered camera of `config` (its believed model, target and teach
    /// frames), imaging through `imager`, with the detector's default thresholds.
    pub fn new(imager: Imager, config: &Config) -> Self {
        Self {
            imager,
            detector: Detector::new(DetectorConfig::default()).expect("default thresholds"),
            believed: config.vision.believed,
            plate_pose: config.target.pose,
            teach_frames: config.teach_frames,
            teach_areas: vec![0.0; config.target.features.len()],
            taught: Vec::new(),
            last_motion: None,
        }
    }

    /// The renderer.
    pub fn renderer(&self) -> &CameraRenderer {
        self.imager.renderer()
    }

    /// Detects the markers in `image` expecting `expected_px` (area per marker, px^2).
    fn detect(&self, image: &RgbImage, expected_px: &[f64]) -> Vec<MarkerReport> {
        let expected: Vec<ExpectedMarker> = expected_px
            .iter()
            .enumerate()
            .map(|(id, &area_px)| ExpectedMarker {
                id: id as u32,
                area_px,
            })
            .collect();
        self.detector
            .detect(&image.view(), &expected)
            .expect("IDs within the palette (validated), areas finite and > 0")
    }

    /// The frame of `reports` on `image`.
    fn detected(image: RgbImage, reports: &[MarkerReport]) -> Detected {
        Detected {
            pixels: reports.iter().map(|r| unseen_of(&r.status)).collect(),
            areas_px: reports
                .iter()
                .map(|r| match &r.status {
                    MarkerStatus::Detected(d) => Some(d.area_px),
                    _ => None,
                })
                .collect(),
            image: Arc::new(image),
        }
    }

    /// A teach frame: the expected areas are the truth's at the true pose
    /// (module docs).
    pub fn teach_detection(&mut self, exposure: &Exposure<'_>) -> Detected {
        let camera_in_plate = self.plate_pose.inverse() * exposure.camera_pose;
        let expected = self.renderer().true_areas_px(&camera_in_plate);
        let image = self.imager.image(exposure);
        let reports = self.detect(&image, &expected);
        Self::detected(image, &reports)
    }

    /// A servo frame: the expected areas are the taught ones mapped by the last
    /// estimate, or bootstrapped from the image itself before one (module docs).
    pub fn detection(&mut self, exposure: &Exposure<'_>) -> Detected {
        let image = self.imager.image(exposure);
        let reports = match &self.last_motion {
            Some(motion) => {
                let h = motion.homography();
                let expected = self.mapped_areas(&h);
                self.detect(&image, &expected)
            }
            None => self.bootstrap(&image),
        };
        Self::detected(image, &reports)
    }

    /// The taught areas mapped by the plane homography `h` (normalized
    /// coordinates, taught to current); a marker where the map is degenerate
    /// keeps its taught area.
    fn mapped_areas(&self, h: &Matrix3<f64>) -> Vec<f64> {
        self.taught
            .iter()
            .map(|(pixel, area)| {
                area_scale(&self.believed, h, pixel).map_or(*area, |scale| area * scale)
            })
            .collect()
    }

    /// The three detections of a frame without an estimate (module docs).
    fn bootstrap(&self, image: &RgbImage) -> Vec<MarkerReport> {
        const WIDE: f64 = 16.0;
        let taught: Vec<f64> = self.taught.iter().map(|(_, a)| *a).collect();
        let wide: Vec<f64> = taught.iter().map(|a| a * WIDE).collect();
        // Each marker's measured area when it is one blob; its taught area otherwise.
        let measured: Vec<Option<f64>> = self
            .detect(image, &wide)
            .iter()
            .zip(&taught)
            .map(|(report, area)| match report.status {
                MarkerStatus::PartlyHidden { visible_fraction } => {
                    Some(visible_fraction * WIDE * area)
                }
                MarkerStatus::Detected(d) => Some(d.area_px),
                _ => None,
            })
            .collect();
        let own: Vec<f64> = measured
            .iter()
            .zip(&taught)
            .map(|(m, a)| m.unwrap_or(*a))
            .collect();
        let (from, to): (Vec<Vector2<f64>>, Vec<Vector2<f64>>) = self
            .detect(image, &own)
            .iter()
            .zip(&self.taught)
            .filter_map(|(report, (taught_px, _))| {
                let MarkerStatus::Detected(d) = &report.status else {
                    return None;
                };
                Some((
                    self.believed.pixel_to_normalized(taught_px).ok()?,
                    self.believed.pixel_to_normalized(&d.centroid_px).ok()?,
                ))
            })
            .unzip();
        if from.len() >= 4 {
            if let Ok(fit) = estimate_homography(&from, &to, Method::Dlt) {
                let expected = self.mapped_areas(&fit.matrix);
                return self.detect(image, &expected);
            }
        }
        let mut ratios: Vec<f64> = measured
            .iter()
            .zip(&taught)
            .filter_map(|(m, a)| Some(m.as_ref()? / a))
            .collect();
        if ratios.is_empty() {
            return self.detect(image, &taught);
        }
        ratios.sort_by(f64::total_cmp);
        let scale = ratios[ratios.len() / 2];
        let scaled: Vec<f64> = taught.iter().map(|a| a * scale).collect();
        self.detect(image, &scaled)
    }
}

impl Sensor for RenderedCamera {
    fn teach_frame(
        &mut self,
        exposure: &Exposure<'_>,
        _stream: &mut CameraStream,
    ) -> Result<Vec<Vector2<f64>>, String> {
        let detected = self.teach_detection(exposure);
        let frames = self.teach_frames as f64;
        for (area, detected_area) in self.teach_areas.iter_mut().zip(&detected.areas_px) {
            *area += detected_area.unwrap_or(0.0) / frames;
        }
        detected
            .pixels
            .iter()
            .enumerate()
            .map(|(i, pixel)| pixel.map_err(|reason| {
                format!("marker {i} is not detected whole at the desired pose ({}); every marker must be seen whole where the image is taught (move the camera, or change target.marker_radius_m)", reason.as_str())
            }))
            .collect()
    }

    /// Keeps the taught centroids with their mean areas and forgets any estimate.
    fn taught(&mut self, pixels: &[Vector2<f64>]) {
        self.taught = pixels
            .iter()
            .copied()
            .zip(self.teach_areas.iter().copied())
            .collect();
        self.last_motion = None;
    }

    fn capture(&mut self, exposure: &Exposure<'_>, _stream: &mut CameraStream) -> Frame {
        let detected = self.detection(exposure);
        Frame {
            pixels: detected.pixels.iter().map(|p| p.ok()).collect(),
            unseen: detected.pixels.iter().map(|p| p.err()).collect(),
            image: Some(detected.image),
            capture_time_s: exposure.capture_time_s,
            flange_rotation: exposure.flange_rotation,
        }
    }

    /// Remembers the latest motion estimate, for the next frame's expected areas.
    fn estimated(&mut self, motion: &PlanarMotion) {
        self.last_motion = Some(motion.clone());
    }
}

/// The factor by which the plane homography `h` (normalized coordinates, taught
/// view to current, any scale and sign) changes image areas at the taught pixel
/// `taught_px`, through the believed camera (module docs); `None` where it is
/// not finite and positive.
pub fn area_scale(
    believed: &CameraModel,
    h: &Matrix3<f64>,
    taught_px: &Vector2<f64>,
) -> Option<f64> {
    let m_star = believed.pixel_to_normalized(taught_px).ok()?;
    let q = h * m_star.push(1.0);
    let w = q.z;
    let m = q.xy() / w;
    let lens = |m: &Vector2<f64>| -> f64 {
        let j: Matrix2<f64> = believed.distortion().jacobian(m);
        j.determinant()
    };
    let scale = (h.determinant() / (w * w * w)).abs() * lens(&m) / lens(&m_star);
    (scale.is_finite() && scale > 0.0).then_some(scale)
}
