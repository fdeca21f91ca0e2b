//! The flange camera: projection of the target's features through the TRUE
//! camera model (intrinsics and Brown-Conrady lens, `p = A D(m)`) with
//! visibility (inside the image, in front of the camera, facing the marker
//! side, not occluded), and the seeded imperfections of a real camera: pixel
//! noise, quantization, outliers, frame drops and latency.
//!
//! Pixel convention (the `vision` crate's): the origin is the centre of the
//! top-left pixel, so the image covers `[-0.5, width - 0.5) x [-0.5, height - 0.5)`.

use std::collections::VecDeque;

use nalgebra::{Isometry3, Point3, Rotation3, Vector2, Vector3};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use servo_vision::CameraModel;

/// The true camera: its model (intrinsics and lens) and resolution.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sensor {
    /// The true intrinsics and distortion.
    pub model: CameraModel,
    /// Columns.
    pub width: u32,
    /// Rows.
    pub height: u32,
}

impl Sensor {
    /// Pixel of a point given in the camera frame, `p = A D(x / z, y / z)` (eqs. 3, 5
    /// through the lens): `Err(BehindCamera)` for `z <= 0`, `Err(OutsideImage)` for a
    /// ray beyond the lens model's invertible region (a barrel lens folds such rays
    /// back into the image: no real lens images them there).
    pub fn project(&self, p: &Vector3<f64>) -> Result<Vector2<f64>, Unseen> {
        if p.z.is_nan() || p.z <= 0.0 {
            return Err(Unseen::BehindCamera);
        }
        let m = p.xy() / p.z;
        if !self.model.distortion().is_invertible_at(&m) {
            return Err(Unseen::OutsideImage);
        }
        Ok(self.model.normalized_to_pixel(&m))
    }

    /// Is the pixel inside the image?
    pub fn contains(&self, pixel: &Vector2<f64>) -> bool {
        pixel.x >= -0.5
            && pixel.y >= -0.5
            && pixel.x < f64::from(self.width) - 0.5
            && pixel.y < f64::from(self.height) - 0.5
    }
}

pub use servo_scenario::Imperfections;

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
    pub image: Option<std::sync::Arc<servo_vision::RgbImage>>,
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
    /// Rendered mode: the detector found no blob of the marker's colour.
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

/// The camera: model, imperfections, its random stream and latency queue.
pub struct Camera {
    /// The true camera model and image size.
    pub model: Sensor,
    /// Noise, quantization, outliers, drops and latency, seeded.
    pub imperfections: Imperfections,
    rng: ChaCha8Rng,
    noise: Normal<f64>,
    queue: VecDeque<Option<Frame>>,
}

impl Camera {
    /// A camera drawing its imperfections from `rng`, with an empty latency queue.
    pub fn new(model: Sensor, imperfections: Imperfections, rng: ChaCha8Rng) -> Self {
        let noise = Normal::new(0.0, imperfections.noise_px.max(0.0))
            .expect("a finite non-negative standard deviation");
        Self {
            model,
            imperfections,
            rng,
            noise,
            queue: VecDeque::new(),
        }
    }

    /// The ideal pixel of each feature and why it is not seen, from the true
    /// camera pose (world), the features and the marker-face normal (world),
    /// and an occlusion test on world segments (camera centre to feature).
    pub fn ideal(
        &self,
        camera_pose: &Isometry3<f64>,
        features_world: &[Vector3<f64>],
        face_normal_world: &Vector3<f64>,
        occluded: impl Fn(&Vector3<f64>, &Vector3<f64>) -> bool,
    ) -> Vec<Result<Vector2<f64>, Unseen>> {
        let centre = camera_pose.translation.vector;
        features_world
            .iter()
            .map(|f| {
                let in_camera = camera_pose
                    .inverse_transform_point(&Point3::from(*f))
                    .coords;
                let pixel = self.model.project(&in_camera)?;
                if !self.model.contains(&pixel) {
                    return Err(Unseen::OutsideImage);
                }
                if (centre - f).dot(face_normal_world) <= 0.0 {
                    return Err(Unseen::BackFacing);
                }
                if occluded(&centre, f) {
                    return Err(Unseen::Occluded);
                }
                Ok(pixel)
            })
            .collect()
    }

    /// Applies noise, outliers and quantization to ideal pixels (a feature
    /// pushed out of the image by noise is not seen), stamped with the capture
    /// time and the encoder reading of R_0 at that time.
    pub fn measure(
        &mut self,
        ideal: &[Result<Vector2<f64>, Unseen>],
        capture_time_s: f64,
        flange_rotation: Rotation3<f64>,
    ) -> Frame {
        let imp = self.imperfections;
        let pixels = ideal
            .iter()
            .map(|pixel| {
                let mut p = *pixel.as_ref().ok()?;
                if imp.noise_px > 0.0 {
                    p += Vector2::new(
                        self.noise.sample(&mut self.rng),
                        self.noise.sample(&mut self.rng),
                    );
                }
                if imp.outlier_probability > 0.0
                    && self.rng.random::<f64>() < imp.outlier_probability
                {
                    let angle = self.rng.random_range(0.0..std::f64::consts::TAU);
                    // Uniform in the disc: radius ~ sqrt(u).
                    let radius = imp.outlier_px * self.rng.random::<f64>().sqrt();
                    p += Vector2::new(angle.cos(), angle.sin()) * radius;
                }
                if imp.quantize {
                    p = p.map(f64::round);
                }
                self.model.contains(&p).then_some(p)
            })
            .collect();
        Frame {
            pixels,
            unseen: ideal.iter().map(|p| p.as_ref().err().copied()).collect(),
            image: None,
            capture_time_s,
            flange_rotation,
        }
    }

    /// Pushes this tick's capture and returns the frame the controller gets
    /// now: the one captured `latency_frames` ticks ago, or `None` when that
    /// frame was dropped. Before the queue fills, the oldest frame is repeated
    /// (a camera that has just started delivers its first image late).
    pub fn deliver(&mut self, captured: Frame) -> Option<Frame> {
        let dropped = self.imperfections.drop_probability > 0.0
            && self.rng.random::<f64>() < self.imperfections.drop_probability;
        self.queue.push_back((!dropped).then_some(captured));
        while self.queue.len() > self.imperfections.latency_frames + 1 {
            self.queue.pop_front();
        }
        self.queue.front().cloned().flatten()
    }

    /// Forgets queued frames (after teaching, before servoing).
    pub fn reset_queue(&mut self) {
        self.queue.clear();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    fn model() -> Sensor {
        Sensor {
            model: CameraModel::pinhole(
                servo_vision::Intrinsics::new(800.0, 810.0, 319.5, 239.5, 0.0).unwrap(),
            ),
            width: 640,
            height: 480,
        }
    }

    fn camera(imperfections: Imperfections) -> Camera {
        Camera::new(model(), imperfections, ChaCha8Rng::seed_from_u64(7))
    }

    #[test]
    fn projection_and_visibility_rules() {
        // Camera at z = 1 looking down -z of the world (optical axis = world -z).
        let pose = Isometry3::new(
            Vector3::new(0.0, 0.0, 1.0),
            Vector3::new(std::f64::consts::PI, 0.0, 0.0),
        );
        let up = Vector3::z();
        let features = [
            Vector3::new(0.0, 0.0, 0.0),  // centre
            Vector3::new(0.1, 0.0, 0.0),  // right
            Vector3::new(0.0, 0.0, 2.0),  // behind the camera
            Vector3::new(10.0, 0.0, 0.0), // outside the image
            Vector3::new(0.0, 0.05, 0.0), // occluded by the test's blocker
        ];
        let cam = camera(Imperfections::NONE);
        let blocked = |_: &Vector3<f64>, f: &Vector3<f64>| (f.y - 0.05).abs() < 1e-12;
        let seen = cam.ideal(&pose, &features, &up, blocked);
        // Round-off of the rotation by pi (sin(pi) = 1.2e-16) moves pixels by ~1e-13.
        assert!((seen[0].unwrap() - Vector2::new(319.5, 239.5)).norm() < 1e-12);
        // x_world = 0.1 -> x_cam = 0.1 (rotation by pi about x keeps x), depth 1.
        assert!((seen[1].unwrap() - Vector2::new(319.5 + 80.0, 239.5)).norm() < 1e-12);
        assert_eq!(seen[2], Err(Unseen::BehindCamera));
        assert_eq!(seen[3], Err(Unseen::OutsideImage));
        assert_eq!(seen[4], Err(Unseen::Occluded));
        // The same plate seen from below: back-facing.
        let below = cam.ideal(&pose, &features[..1], &(-up), |_, _| false);
        assert_eq!(below[0], Err(Unseen::BackFacing));
    }

    #[test]
    fn noise_has_the_stated_standard_deviation_and_is_seeded() {
        let imperfections = Imperfections {
            noise_px: 0.3,
            ..Imperfections::NONE
        };
        let ideal = vec![Ok(Vector2::new(300.0, 200.0)); 20_000];
        let frame = camera(imperfections).measure(&ideal, 0.0, Rotation3::identity());
        let again = camera(imperfections).measure(&ideal, 0.0, Rotation3::identity());
        assert_eq!(frame, again, "same seed, same noise");
        let errors: Vec<f64> = frame.pixels.iter().map(|p| p.unwrap().x - 300.0).collect();
        let mean = errors.iter().sum::<f64>() / errors.len() as f64;
        let sd =
            (errors.iter().map(|e| (e - mean).powi(2)).sum::<f64>() / errors.len() as f64).sqrt();
        // Standard error of the sd estimate: 0.3 / sqrt(2 n) = 0.0015; allow 4 of them.
        assert!((sd - 0.3).abs() < 0.006, "sd {sd}");
        assert!(
            mean.abs() < 4.0 * 0.3 / (errors.len() as f64).sqrt(),
            "mean {mean}"
        );
    }

    #[test]
    fn quantization_rounds_and_outliers_stay_within_their_radius() {
        let imperfections = Imperfections {
            quantize: true,
            outlier_probability: 0.5,
            outlier_px: 20.0,
            ..Imperfections::NONE
        };
        let ideal = vec![Ok(Vector2::new(300.3, 200.6)); 2000];
        let frame = camera(imperfections).measure(&ideal, 0.0, Rotation3::identity());
        let mut outliers = 0;
        for p in frame.pixels.iter().map(|p| p.unwrap()) {
            assert_eq!(p, p.map(f64::round));
            let d = (p - Vector2::new(300.3, 200.6)).norm();
            // Rounding moves a point by at most sqrt(2)/2 px.
            assert!(d <= 20.0 + 0.71);
            if d > 0.71 {
                outliers += 1;
            }
        }
        // Binomial(2000, 0.5 * P(r > 0.71 px) ~ 0.5): 1000 +- 22 (1 sd); allow 5 sd.
        assert!((outliers as f64 - 1000.0).abs() < 120.0, "{outliers}");
    }

    #[test]
    fn latency_delays_by_whole_frames_and_drops_lose_frames() {
        let frame = |i: usize| Frame {
            pixels: vec![Some(Vector2::new(i as f64, 0.0))],
            unseen: vec![None],
            image: None,
            capture_time_s: i as f64,
            flange_rotation: Rotation3::identity(),
        };
        let mut late = camera(Imperfections {
            latency_frames: 2,
            ..Imperfections::NONE
        });
        let delivered: Vec<f64> = (0..6)
            .map(|i| late.deliver(frame(i)).unwrap().pixels[0].unwrap().x)
            .collect();
        assert_eq!(delivered, [0.0, 0.0, 0.0, 1.0, 2.0, 3.0]);

        let mut lossy = camera(Imperfections {
            drop_probability: 0.05,
            ..Imperfections::NONE
        });
        let lost = (0..20_000)
            .filter(|&i| lossy.deliver(frame(i)).is_none())
            .count();
        // Binomial(20000, 0.05): 1000 +- 31; allow 5 sd.
        assert!((lost as f64 - 1000.0).abs() < 155.0, "{lost}");
    }
}
