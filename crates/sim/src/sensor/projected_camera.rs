//! The projected camera: the target's features projected through the TRUE
//! camera model with visibility (inside the image, in front of the camera,
//! facing the marker side, not occluded by a link), then the point effects of
//! a real detector's output ([`super::point_effects`]).

use nalgebra::{Isometry3, Point3, Rotation3, Vector2, Vector3};
use servo_scenario::Config;

use super::interface::{CameraStream, Exposure, Frame, Sensor, Unseen};
use super::optics::Optics;
use super::point_effects::{self, PointEffect};
use crate::sensor::link_shapes::LinkShapes;

/// Features projected through the true optics.
#[derive(Clone)]
pub struct ProjectedCamera {
    optics: Optics,
    features_world: Vec<Vector3<f64>>,
    face_normal_world: Vector3<f64>,
    links: LinkShapes,
    effects: Vec<Box<dyn PointEffect>>,
}

impl ProjectedCamera {
    /// The camera of `config`'s target and imperfections, seeing `links`.
    pub fn new(optics: Optics, config: &Config, links: LinkShapes) -> Self {
        let target = &config.target;
        Self::with_effects(
            optics,
            target
                .features
                .iter()
                .map(|f| (target.pose * Point3::from(*f)).coords)
                .collect(),
            target.pose.rotation * Vector3::z(),
            links,
            point_effects::of_imperfections(&config.camera.imperfections),
        )
    }

    /// A camera of features at `features_world` on a face whose normal is
    /// `face_normal_world`, with the given point effects, in order.
    pub fn with_effects(
        optics: Optics,
        features_world: Vec<Vector3<f64>>,
        face_normal_world: Vector3<f64>,
        links: LinkShapes,
        effects: Vec<Box<dyn PointEffect>>,
    ) -> Self {
        Self {
            optics,
            features_world,
            face_normal_world,
            links,
            effects,
        }
    }

    /// The ideal pixel of each feature at the true camera pose, or why it is
    /// not seen, with the links at `link_poses` (world).
    pub fn ideal(
        &self,
        camera_pose: &Isometry3<f64>,
        link_poses: &[(usize, Isometry3<f64>)],
    ) -> Vec<Result<Vector2<f64>, Unseen>> {
        let links = self.links.at(link_poses);
        let centre = camera_pose.translation.vector;
        self.features_world
            .iter()
            .map(|f| {
                let in_camera = camera_pose
                    .inverse_transform_point(&Point3::from(*f))
                    .coords;
                let pixel = self.optics.project(&in_camera)?;
                if !self.optics.contains(&pixel) {
                    return Err(Unseen::OutsideImage);
                }
                if (centre - f).dot(&self.face_normal_world) <= 0.0 {
                    return Err(Unseen::BackFacing);
                }
                if links.segment_blocked(&centre, f) {
                    return Err(Unseen::Occluded);
                }
                Ok(pixel)
            })
            .collect()
    }

    /// Applies the point effects to ideal pixels (a feature pushed out of the
    /// image is not seen), stamped with the capture time and R_0.
    pub fn measure(
        &mut self,
        ideal: &[Result<Vector2<f64>, Unseen>],
        capture_time_s: f64,
        flange_rotation: Rotation3<f64>,
        stream: &mut CameraStream,
    ) -> Frame {
        let pixels = ideal
            .iter()
            .map(|pixel| {
                let mut p = *pixel.as_ref().ok()?;
                for effect in &mut self.effects {
                    p = effect.apply(p, stream);
                }
                self.optics.contains(&p).then_some(p)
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
}

impl Sensor for ProjectedCamera {
    fn teach_frame(
        &mut self,
        exposure: &Exposure<'_>,
        stream: &mut CameraStream,
    ) -> Result<Vec<Vector2<f64>>, String> {
        let ideal = self.ideal(&exposure.camera_pose, exposure.link_poses);
        if let Some((i, reason)) = ideal
            .iter()
            .enumerate()
            .find_map(|(i, seen)| seen.as_ref().err().map(|r| (i, r)))
        {
            return Err(format!(
                "feature {i} is not seen at the desired pose ({}); every feature must be visible where the image is taught",
                reason.as_str()
            ));
        }
        let frame = self.measure(&ideal, 0.0, exposure.flange_rotation, stream);
        frame
            .pixels
            .iter()
            .enumerate()
            .map(|(i, pixel)| {
                pixel.ok_or_else(|| {
                    format!("feature {i} left the image under pixel noise at the desired pose; move it away from the border")
                })
            })
            .collect()
    }

    fn taught(&mut self, _pixels: &[Vector2<f64>]) {}

    fn capture(&mut self, exposure: &Exposure<'_>, stream: &mut CameraStream) -> Frame {
        let ideal = self.ideal(&exposure.camera_pose, exposure.link_poses);
        self.measure(
            &ideal,
            exposure.capture_time_s,
            exposure.flange_rotation,
            stream,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use servo_scenario::Imperfections;

    fn optics() -> Optics {
        Optics {
            model: servo_vision::CameraModel::pinhole(
                servo_vision::Intrinsics::new(800.0, 810.0, 319.5, 239.5, 0.0).unwrap(),
            ),
            width: 640,
            height: 480,
        }
    }

    fn camera(
        features: Vec<Vector3<f64>>,
        face: Vector3<f64>,
        imperfections: Imperfections,
    ) -> ProjectedCamera {
        ProjectedCamera::with_effects(
            optics(),
            features,
            face,
            LinkShapes::default(),
            point_effects::of_imperfections(&imperfections),
        )
    }

    fn stream() -> CameraStream {
        CameraStream::seed_from_u64(7)
    }

    #[test]
    fn projection_and_visibility_rules() {
        // Camera at z = 1 looking down -z of the world (optical axis = world -z).
        let pose = Isometry3::new(
            Vector3::new(0.0, 0.0, 1.0),
            Vector3::new(std::f64::consts::PI, 0.0, 0.0),
        );
        let up = Vector3::z();
        let features = vec![
            Vector3::new(0.0, 0.0, 0.0),  // centre
            Vector3::new(0.1, 0.0, 0.0),  // right
            Vector3::new(0.0, 0.0, 2.0),  // behind the camera
            Vector3::new(10.0, 0.0, 0.0), // outside the image
        ];
        let cam = camera(features.clone(), up, Imperfections::NONE);
        let seen = cam.ideal(&pose, &[]);
        // Round-off of the rotation by pi (sin(pi) = 1.2e-16) moves pixels by ~1e-13.
        assert!((seen[0].unwrap() - Vector2::new(319.5, 239.5)).norm() < 1e-12);
        // x_world = 0.1 -> x_cam = 0.1 (rotation by pi about x keeps x), depth 1.
        assert!((seen[1].unwrap() - Vector2::new(319.5 + 80.0, 239.5)).norm() < 1e-12);
        assert_eq!(seen[2], Err(Unseen::BehindCamera));
        assert_eq!(seen[3], Err(Unseen::OutsideImage));
        // The same plate seen from below: back-facing.
        let below = camera(features[..1].to_vec(), -up, Imperfections::NONE).ideal(&pose, &[]);
        assert_eq!(below[0], Err(Unseen::BackFacing));
    }

    #[test]
    fn noise_has_the_stated_standard_deviation_and_is_seeded() {
        let imperfections = Imperfections {
            noise_px: 0.3,
            ..Imperfections::NONE
        };
        let ideal = vec![Ok(Vector2::new(300.0, 200.0)); 20_000];
        let measure = || {
            camera(Vec::new(), Vector3::z(), imperfections).measure(
                &ideal,
                0.0,
                Rotation3::identity(),
                &mut stream(),
            )
        };
        let frame = measure();
        assert_eq!(frame, measure(), "same seed, same noise");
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
        let frame = camera(Vec::new(), Vector3::z(), imperfections).measure(
            &ideal,
            0.0,
            Rotation3::identity(),
            &mut stream(),
        );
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

    /// A new point effect is one type: here a constant offset (a calibration
    /// drift), inserted after the noise.
    #[derive(Clone)]
    struct Drift(Vector2<f64>);

    impl PointEffect for Drift {
        fn apply(&mut self, pixel: Vector2<f64>, _stream: &mut CameraStream) -> Vector2<f64> {
            pixel + self.0
        }
    }

    #[test]
    fn a_new_point_effect_is_one_type_in_the_list() {
        let ideal = vec![Ok(Vector2::new(300.0, 200.0)); 100];
        let mut effects = point_effects::of_imperfections(&Imperfections {
            noise_px: 0.3,
            ..Imperfections::NONE
        });
        effects.push(Box::new(Drift(Vector2::new(2.0, -1.0))));
        let mut drifting = ProjectedCamera::with_effects(
            optics(),
            Vec::new(),
            Vector3::z(),
            LinkShapes::default(),
            effects,
        );
        let drifted = drifting.measure(&ideal, 0.0, Rotation3::identity(), &mut stream());
        let plain = camera(
            Vec::new(),
            Vector3::z(),
            Imperfections {
                noise_px: 0.3,
                ..Imperfections::NONE
            },
        )
        .measure(&ideal, 0.0, Rotation3::identity(), &mut stream());
        for (d, p) in drifted.pixels.iter().zip(&plain.pixels) {
            // The same noise draws, then the drift.
            assert_eq!(d.unwrap(), p.unwrap() + Vector2::new(2.0, -1.0));
        }
    }
}
