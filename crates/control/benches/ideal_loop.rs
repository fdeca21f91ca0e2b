//! One iteration of the ideal kinematic loop: project 4 markers, run the vision
//! tracker (fixed-normal fit), the robust law, and the exact SE(3) integration of
//! the held twist. `cargo bench -p servo-control --bench ideal_loop`.

use criterion::{criterion_group, criterion_main, Criterion};
use nalgebra::{Isometry3, Point3, Translation3, Unit, UnitQuaternion, Vector3};
use servo_control::ideal_loop::{IdealLoop, Perception, Scene, TargetPoint, Timing};
use servo_control::{
    largest_certified_gains, ReferenceFeature, Robust25D, RobustBounds, RobustConfig, SampledLoop,
    TwistHold,
};
use servo_vision::{HomographyTracker, Intrinsics, TrackerConfig};

fn build(vision: bool) -> IdealLoop<Robust25D> {
    let down = UnitQuaternion::from_scaled_axis(Vector3::x() * std::f64::consts::PI);
    let desired = Isometry3::rotation(Vector3::x() * 0.17)
        * Isometry3::from_parts(Translation3::new(0.0, 0.0, 0.5), down);
    let points = [(-0.08, -0.08), (0.08, -0.08), (0.08, 0.08), (-0.08, 0.08)]
        .iter()
        .enumerate()
        .map(|(k, &(x, y))| TargetPoint {
            id: k as u32,
            position: Point3::new(x, y, 0.0),
        })
        .collect();
    let mount = Isometry3::from_parts(
        Translation3::new(0.0, 0.0, 0.0),
        UnitQuaternion::from_scaled_axis(Vector3::new(1.0, 1.0, 0.0).normalize() * 0.5),
    );
    let start_camera = desired
        * Isometry3::from_parts(
            Translation3::new(0.02, -0.01, -0.03),
            UnitQuaternion::from_scaled_axis(Vector3::new(0.03, -0.03, 0.1)),
        );
    let scene = Scene {
        points,
        desired_camera: desired,
        mount,
        start_flange: start_camera * mount.inverse(),
        intrinsics: Intrinsics::new(800.0, 800.0, 319.5, 239.5, 0.0).unwrap(),
        image_size_px: Some((640.0, 480.0)),
        truth_reference: ReferenceFeature::default(),
    };
    let bounds = RobustBounds {
        z_max_m: 0.6,
        theta0_max_rad: 0.6,
        t_max_m: 0.0,
    };
    let sampled = SampledLoop {
        camera_period_s: 1.0 / 120.0,
        z_min_m: 0.4,
        reference_offset_max: 0.5,
        latency_frames: 0,
        hold: TwistHold::ZeroOrder,
        servos: None,
    };
    let gains = largest_certified_gains(0.5, 1.1, 0.9, &bounds, Some(&sampled)).unwrap();
    let law = Robust25D::new(RobustConfig {
        gains,
        bounds,
        sampled: Some(sampled),
        reference: ReferenceFeature::default(),
    })
    .unwrap();
    let prior = Unit::new_normalize(desired.rotation.inverse() * -Vector3::z());
    let tracker = HomographyTracker::from_config(TrackerConfig {
        normal_cone: 0.5,
        ..TrackerConfig::new(prior, scene.intrinsics)
    })
    .unwrap();
    IdealLoop::new(
        scene,
        Timing::ZeroOrderHold {
            camera_period_s: 1.0 / 120.0,
        },
        if vision {
            Perception::Vision(Box::new(tracker))
        } else {
            Perception::Exact
        },
        law,
    )
    .unwrap()
}

fn run(c: &mut Criterion, name: &str, vision: bool) {
    let mut ideal = build(vision);
    let mut steps = 0usize;
    c.bench_function(name, |b| {
        b.iter(|| {
            // Restart every 1200 frames (10 s) so the loop keeps servoing, not idling at the goal.
            if steps.is_multiple_of(1200) {
                ideal = build(vision);
                ideal.step().expect("first frame"); // the free decomposition is not the steady state
            }
            steps += 1;
            std::hint::black_box(ideal.step().expect("step"))
        })
    });
}

fn bench(c: &mut Criterion) {
    run(c, "ideal_loop_iteration_4_points_vision_robust_law", true);
    // The same loop with the exact (ground-truth) perception: the cost outside vision.
    run(
        c,
        "ideal_loop_iteration_4_points_exact_perception_robust_law",
        false,
    );
}

criterion_group!(benches, bench);
criterion_main!(benches);
