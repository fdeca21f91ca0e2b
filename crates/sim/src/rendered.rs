//! The rendered feature mode: the camera's view is rendered ([`crate::render`]),
//! optionally made noisy, and the markers are detected in it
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
//! # Sensor effects
//!
//! `camera.intensity_noise`: zero-mean Gaussian noise of that standard deviation
//! added to every 8-bit channel of every pixel, rounded and clamped, seeded from
//! the run's seed. Not built: motion blur and rolling shutter (the frame is
//! an instantaneous global-shutter exposure).

use std::sync::Arc;

use nalgebra::{Isometry3, Matrix2, Matrix3, Vector2};
use rand::RngCore;
use rand_chacha::ChaCha8Rng;
use servo_vision::detect::MarkerReport;
use servo_vision::detect::{Detector, DetectorConfig, ExpectedMarker, MarkerStatus};
use servo_vision::{estimate_homography, CameraModel, Method, PlanarMotion, RgbImage};

use crate::camera::Unseen;
use crate::link_shapes::PosedLinks;
use crate::render::CameraRenderer;

/// Entries of the noise table: the inverse normal CDF at `(k + 0.5) / 2^16`.
const NOISE_TABLE: usize = 1 << 16;

/// Gaussian noise on 8-bit channels, by table: each 16-bit uniform draw picks
/// a quantile of the standard normal (exact to the table's resolution, tails cut
/// at 4.3 sigma). A channel holds a whole number, so rounding `c + z` is adding
/// `round(z)`: the table holds the rounded values.
struct IntensityNoise {
    /// `round(sigma * Phi^-1((k + 0.5) / 2^16))`.
    table: Vec<i16>,
    rng: ChaCha8Rng,
}

impl IntensityNoise {
    fn new(sigma: f64, rng: ChaCha8Rng) -> Self {
        let table = (0..NOISE_TABLE)
            .map(|k| {
                let z = sigma * inverse_normal_cdf((k as f64 + 0.5) / NOISE_TABLE as f64);
                z.round().clamp(-255.0, 255.0) as i16
            })
            .collect();
        Self { table, rng }
    }

    fn apply(&mut self, image: &mut RgbImage) {
        let mut chunks = image.data.chunks_exact_mut(2);
        for pair in &mut chunks {
            let draw = self.rng.next_u32();
            for (c, bits) in pair.iter_mut().zip([draw & 0xffff, draw >> 16]) {
                *c = (i16::from(*c) + self.table[bits as usize]).clamp(0, 255) as u8;
            }
        }
        for c in chunks.into_remainder() {
            let bits = self.rng.next_u32() & 0xffff;
            *c = (i16::from(*c) + self.table[bits as usize]).clamp(0, 255) as u8;
        }
    }
}

/// `Phi^-1(p)` for `p` in `(0, 1)`: Acklam's rational approximation (relative
/// error 1.15e-9), far below an 8-bit channel's resolution.
fn inverse_normal_cdf(p: f64) -> f64 {
    const A: [f64; 6] = [
        -3.969683028665376e+01,
        2.209460984245205e+02,
        -2.759285104469687e+02,
        1.38357751867269e+02,
        -3.066479806614716e+01,
        2.506628277459239e+00,
    ];
    const B: [f64; 5] = [
        -5.447609879822406e+01,
        1.615858368580409e+02,
        -1.556989798598866e+02,
        6.680131188771972e+01,
        -1.328068155288572e+01,
    ];
    const C: [f64; 6] = [
        -7.784894002430293e-03,
        -3.223964580411365e-01,
        -2.400758277161838e+00,
        -2.549732539343734e+00,
        4.374664141464968e+00,
        2.938163982698783e+00,
    ];
    const D: [f64; 4] = [
        7.784695709041462e-03,
        3.224671290700398e-01,
        2.445134137142996e+00,
        3.754408661907416e+00,
    ];
    let tail = |q: f64| {
        (((((C[0] * q + C[1]) * q + C[2]) * q + C[3]) * q + C[4]) * q + C[5])
            / ((((D[0] * q + D[1]) * q + D[2]) * q + D[3]) * q + 1.0)
    };
    if p < 0.02425 {
        tail((-2.0 * p.ln()).sqrt())
    } else if p > 1.0 - 0.02425 {
        -tail((-2.0 * (1.0 - p).ln()).sqrt())
    } else {
        let q = p - 0.5;
        let r = q * q;
        (((((A[0] * r + A[1]) * r + A[2]) * r + A[3]) * r + A[4]) * r + A[5]) * q
            / (((((B[0] * r + B[1]) * r + B[2]) * r + B[3]) * r + B[4]) * r + 1.0)
    }
}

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

/// The rendered camera of a run: renderer, detector, noise, and the areas it expects.
pub struct RenderedCamera {
    renderer: CameraRenderer,
    detector: Detector,
    noise: Option<IntensityNoise>,
    /// What vision believes the camera is (for the expected areas).
    believed: CameraModel,
    /// Taught centroids and areas, by marker; empty before teaching.
    taught: Vec<(Vector2<f64>, f64)>,
    /// The last estimate of the motion from the taught view.
    last_motion: Option<PlanarMotion>,
}

impl RenderedCamera {
    /// A rendered camera with the detector's default thresholds; `intensity_noise`
    /// (8-bit units, 0 = none) is seeded by `rng`.
    pub fn new(
        renderer: CameraRenderer,
        believed: CameraModel,
        intensity_noise: f64,
        rng: ChaCha8Rng,
    ) -> Self {
        Self {
            renderer,
            detector: Detector::new(DetectorConfig::default()).expect("default thresholds"),
            noise: (intensity_noise > 0.0).then(|| IntensityNoise::new(intensity_noise, rng)),
            believed,
            taught: Vec::new(),
            last_motion: None,
        }
    }

    /// The renderer.
    pub fn renderer(&self) -> &CameraRenderer {
        &self.renderer
    }

    /// Renders the view from `camera_pose` (world) and adds the noise.
    fn expose(&mut self, camera_pose: &Isometry3<f64>, links: &PosedLinks<'_>) -> RgbImage {
        let mut image = self.renderer.render(camera_pose, links);
        if let Some(noise) = &mut self.noise {
            noise.apply(&mut image);
        }
        image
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
    /// (module docs); `camera_in_plate` is the true camera pose in the target frame.
    pub fn teach_frame(
        &mut self,
        camera_pose: &Isometry3<f64>,
        camera_in_plate: &Isometry3<f64>,
        links: &PosedLinks<'_>,
    ) -> Detected {
        let expected = self.renderer.true_areas_px(camera_in_plate);
        let image = self.expose(camera_pose, links);
        let reports = self.detect(&image, &expected);
        Self::detected(image, &reports)
    }

    /// Sets the taught centroids and areas (by marker) and forgets any estimate.
    pub fn set_taught(&mut self, taught: Vec<(Vector2<f64>, f64)>) {
        self.taught = taught;
        self.last_motion = None;
    }

    /// Remembers the latest motion estimate, for the next frame's expected areas.
    pub fn estimated(&mut self, motion: &PlanarMotion) {
        self.last_motion = Some(motion.clone());
    }

    /// A servo frame: the expected areas are the taught ones mapped by the last
    /// estimate, or bootstrapped from the image itself before one (module docs).
    pub fn frame(&mut self, camera_pose: &Isometry3<f64>, links: &PosedLinks<'_>) -> Detected {
        let image = self.expose(camera_pose, links);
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
