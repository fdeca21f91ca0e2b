//! The one path from a frame's pixels to a measurement: what the `Perceiver` returns,
//! what it refuses, and that the ideal loop's vision path is that path.

#[path = "../examples/common/mod.rs"]
mod common;

use nalgebra::{Isometry3, Rotation3, Unit, Vector2, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use servo_control::ideal_loop::{IdealLoop, Perception, Timing};
use servo_control::{
    Controller, EndEffectorTwist, Measurement, Perceived, Perceiver, PerceptionError,
    ReferenceFeature, Truth, Validation,
};
use servo_vision::{CameraModel, Distortion, HomographyTracker, TrackerConfig};

/// A law that never moves (the ideal loop needs one).
struct Still;

impl Controller for Still {
    fn name(&self) -> &str {
        "still"
    }
    fn validate(&self) -> Result<Validation, servo_control::ControlError> {
        Ok(Validation::default())
    }
    fn compute(
        &mut self,
        _: &Measurement,
    ) -> Result<EndEffectorTwist, servo_control::ControlError> {
        Ok(EndEffectorTwist::default())
    }
}

fn tracker() -> HomographyTracker {
    let prior = Unit::new_normalize(common::desired_camera().rotation.inverse() * -Vector3::z());
    HomographyTracker::from_config(TrackerConfig {
        normal_cone: 0.1,
        ..TrackerConfig::new(prior, common::intrinsics())
    })
    .expect("valid prior")
}

/// The plate's pixels seen from a camera pose, by feature ID (0 = centre, 1-4 corners).
fn pixels(camera: &Isometry3<f64>) -> Vec<Option<Vector2<f64>>> {
    common::plate(false)
        .iter()
        .map(|p| {
            let local = camera.inverse_transform_point(&p.position).coords;
            Some(common::intrinsics().project(&local).expect("in front"))
        })
        .collect()
}

fn perceiver() -> Perceiver {
    let taught: Vec<(u32, Vector2<f64>)> = pixels(&common::desired_camera())
        .into_iter()
        .enumerate()
        .map(|(id, p)| (id as u32, p.expect("seen")))
        .collect();
    Perceiver::new(
        common::intrinsics(),
        &taught,
        ReferenceFeature::NearestDesiredPrincipalPoint,
        tracker(),
    )
    .expect("valid taught image")
}

fn start(seed: u64) -> Isometry3<f64> {
    common::StartSampler::default()
        .sample(&mut ChaCha8Rng::seed_from_u64(seed), &common::plate(false))
}

/// The perceived features, depth ratios and errors against the truth of the
/// plate seen from `camera` (the normalized points to `tolerance`, the ratios
/// and errors to 1e-9), and the delivered pixels kept.
fn assert_measures_the_truth(
    p: &Perceived,
    frame: &[Option<Vector2<f64>>],
    camera: &Isometry3<f64>,
    tolerance: f64,
) {
    let desired = common::desired_camera();
    for (f, point) in p.measurement.features.iter().zip(common::plate(false)) {
        assert_eq!(Some(f.pixel), frame[f.id as usize]);
        let now = camera.inverse_transform_point(&point.position);
        let goal = desired.inverse_transform_point(&point.position);
        assert!((f.normalized - now.coords.xy() / now.z).norm() < tolerance);
        assert!((f.desired_normalized - goal.coords.xy() / goal.z).norm() < tolerance);
        assert!(
            (f.alpha - goal.z / now.z).abs() < 1e-9,
            "{} vs {}",
            f.alpha,
            goal.z / now.z
        );
    }
    let truth = Truth::from_poses(
        camera,
        &desired,
        &common::plate(false)[0].position,
        &Isometry3::identity(),
    );
    let (e_w, e_v) = truth.errors();
    assert!((p.e_w - e_w).norm() < 1e-9, "{} vs {e_w}", p.e_w);
    assert!((p.e_v - e_v).norm() < 1e-9, "{} vs {e_v}", p.e_v);
}

/// Noise-free pixels give the true normalized points, depth ratios and errors; the
/// measurement carries the capture time, the period and the encoder rotation handed in.
#[test]
fn a_frame_becomes_the_measurement_of_its_capture_time() {
    let camera = start(1);
    let mut perceiver = perceiver();
    let r0 = Rotation3::from_scaled_axis(Vector3::new(0.3, -0.2, 0.1));
    let frame = pixels(&camera);
    let p = perceiver.perceive(&frame, &r0, 1.25, 1.0 / 30.0).unwrap();
    let m = &p.measurement;
    assert_eq!(m.time_s, 1.25);
    assert_eq!(m.camera_period_s, 1.0 / 30.0);
    assert_eq!(m.flange_rotation, r0);
    assert!(m.check().is_ok());
    assert_eq!(p.reference_id, 0);
    assert_eq!(p.ids, vec![0, 1, 2, 3, 4]);
    assert!(p.estimate.initial);
    // Noise-free pixels through a pinhole: the normalized points to round-off.
    assert_measures_the_truth(&p, &frame, &camera, 1e-12);
}

/// Fewer than 4 features, or the reference lost: a typed error that says how many and
/// which, and the tracker is not touched.
#[test]
fn lost_features_are_named_and_counted() {
    let mut perceiver = perceiver();
    let r0 = Rotation3::identity();
    let mut frame = pixels(&start(2));
    frame[1] = None;
    frame[2] = None;
    let err = perceiver.perceive(&frame, &r0, 0.0, 0.01).unwrap_err();
    assert_eq!(
        err,
        PerceptionError::FeaturesLost {
            visible: 3,
            taught: 5,
            reference_id: 0,
            reference_visible: true,
            lost: vec![1, 2],
        }
    );
    assert_eq!(
        err.to_string(),
        "features lost: 3 of 5 visible (at least 4 needed), reference feature 0 visible; not seen: [1, 2]"
    );
    let mut frame = pixels(&start(2));
    frame[0] = None;
    let err = perceiver.perceive(&frame, &r0, 0.0, 0.01).unwrap_err();
    assert!(
        matches!(&err, PerceptionError::FeaturesLost { visible: 4, reference_visible: false, lost, .. } if lost == &[0]),
        "{err}"
    );
    assert!(
        err.to_string().contains("reference feature 0 lost"),
        "{err}"
    );
    assert_eq!(perceiver.tracker().normal(), None);
    let err = perceiver.perceive(&frame[..4], &r0, 0.0, 0.01).unwrap_err();
    assert_eq!(
        err,
        PerceptionError::FrameSize {
            expected: 5,
            got: 4
        }
    );
}

/// A frame the tracker cannot use (all points on one image line) is a vision error.
#[test]
fn a_tracker_failure_is_a_vision_error() {
    let mut perceiver = perceiver();
    let frame: Vec<Option<Vector2<f64>>> = (0..5)
        .map(|k| Some(Vector2::new(100.0 + 40.0 * f64::from(k), 200.0)))
        .collect();
    let err = perceiver
        .perceive(&frame, &Rotation3::identity(), 0.0, 0.01)
        .unwrap_err();
    assert!(matches!(err, PerceptionError::Vision(_)), "{err}");
    assert!(err.to_string().starts_with("vision: "), "{err}");
}

#[test]
fn refuses_an_unusable_taught_image() {
    let pixel = |k: u32| Vector2::new(100.0 + 50.0 * f64::from(k), 100.0 + 30.0 * f64::from(k * k));
    let make = |taught: &[(u32, Vector2<f64>)], reference| {
        Perceiver::new(common::intrinsics(), taught, reference, tracker()).unwrap_err()
    };
    let four: Vec<_> = (0..4).map(|k| (k, pixel(k))).collect();
    assert_eq!(
        make(&four[..3], ReferenceFeature::default()).to_string(),
        "taught image: 3 features; the homography needs at least 4"
    );
    let mut twice = four.clone();
    twice[3].0 = 1;
    assert_eq!(
        make(&twice, ReferenceFeature::default()).to_string(),
        "taught image: feature id 1 appears twice"
    );
    let mut nan = four.clone();
    nan[2].1.x = f64::NAN;
    assert!(make(&nan, ReferenceFeature::default())
        .to_string()
        .contains("feature 2 has a non-finite pixel"));
    assert!(make(&four, ReferenceFeature::Id(9))
        .to_string()
        .contains("the reference feature Id(9) is not taught"));
}

/// The ideal loop's vision path is the perceiver: the same pixels through a perceiver
/// built from the same desired image give the same measurement, bit for bit.
#[test]
fn the_ideal_loop_vision_path_is_the_perceiver() {
    let camera = start(3);
    let mount = common::mount(0.4, &Vector3::y(), Vector3::zeros());
    let mut ideal = IdealLoop::new(
        common::scene(&camera, mount, false, false),
        Timing::ZeroOrderHold {
            camera_period_s: 0.02,
        },
        Perception::Vision(Box::new(tracker())),
        Still,
    )
    .unwrap();
    let via_loop = ideal.measure().unwrap();
    let mut perceiver = perceiver();
    let direct = perceiver
        .perceive(
            &pixels(&ideal.camera()),
            &ideal.flange().rotation.to_rotation_matrix(),
            0.0,
            0.02,
        )
        .unwrap()
        .measurement;
    assert_eq!(via_loop, direct);
    // The loop hands back the tracker it advanced: established on that frame.
    let Perception::Vision(tracker) = ideal.perception() else {
        panic!("vision");
    };
    assert_eq!(tracker.normal(), perceiver.tracker().normal());
    assert!(tracker.normal().is_some());
}

/// A strong but realistic lens (barrel, with tangential terms).
fn lens() -> Distortion {
    Distortion::new(-0.28, 0.09, 0.0015, -0.0012, 0.01).expect("finite")
}

/// The plate's pixels through a distorting camera, by feature ID.
fn distorted_pixels(camera: &Isometry3<f64>) -> Vec<Option<Vector2<f64>>> {
    let model = CameraModel::new(common::intrinsics(), lens());
    common::plate(false)
        .iter()
        .map(|p| {
            let local = camera.inverse_transform_point(&p.position).coords;
            Some(model.project(&local).expect("in front"))
        })
        .collect()
}

fn distorted_perceiver(believed: CameraModel) -> Perceiver {
    let taught: Vec<(u32, Vector2<f64>)> = distorted_pixels(&common::desired_camera())
        .into_iter()
        .enumerate()
        .map(|(id, p)| (id as u32, p.expect("seen")))
        .collect();
    Perceiver::with_camera(
        believed,
        &taught,
        ReferenceFeature::NearestDesiredPrincipalPoint,
        tracker(),
    )
    .expect("valid taught image")
}

/// Pixels from a distorting camera, perceived with the same believed lens, give the
/// undistorted truth to 1e-9 (normalized points, depth ratios, errors); the
/// measurement keeps the delivered pixels. Ignoring the lens misses by far more.
#[test]
fn a_believed_lens_is_undone_before_vision_sees_the_points() {
    let believed = CameraModel::new(common::intrinsics(), lens());
    let camera = start(3);
    let frame = distorted_pixels(&camera);
    let r0 = Rotation3::identity();
    let p = distorted_perceiver(believed)
        .perceive(&frame, &r0, 0.5, 0.01)
        .unwrap();
    // Through the believed lens, inverted by iteration: to 1e-9.
    assert_measures_the_truth(&p, &frame, &camera, 1e-9);

    // The same pixels read as a pinhole: the lens's error reaches the measurement.
    let ignored = distorted_perceiver(CameraModel::pinhole(common::intrinsics()))
        .perceive(&frame, &r0, 0.5, 0.01)
        .unwrap();
    let miss = ignored.measurement.features[1].normalized - p.measurement.features[1].normalized;
    assert!(
        miss.norm() > 1e-3,
        "ignoring the lens changed m by only {miss}"
    );
}

/// A delivered pixel beyond the believed lens's fold has no ray: a typed error.
#[test]
fn a_pixel_the_lens_cannot_undistort_is_refused() {
    // Pure barrel k1 = -0.3: image radii beyond 0.703 (normalized) have no ray.
    let fold = Distortion::new(-0.3, 0.0, 0.0, 0.0, 0.0).expect("finite");
    let believed = CameraModel::new(common::intrinsics(), fold);
    let mut perceiver = distorted_perceiver(believed);
    let mut frame = distorted_pixels(&start(4));
    // Normalized radius 1.5 at f = 800 px: beyond the barrel's largest image radius.
    frame[2] = Some(Vector2::new(319.5 + 1200.0, 239.5));
    let err = perceiver
        .perceive(&frame, &Rotation3::identity(), 0.0, 0.01)
        .unwrap_err();
    assert!(
        matches!(err, PerceptionError::Undistortion { id: 2, .. }),
        "{err}"
    );
}
