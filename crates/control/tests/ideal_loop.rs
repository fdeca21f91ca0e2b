//! The ideal kinematic loop and the baseline laws.

#[path = "../examples/common/mod.rs"]
mod common;

use nalgebra::{Isometry3, Point3, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use servo_control::ideal_loop::{IdealLoop, LoopError, Perception, TargetPoint, Timing};
use servo_control::{
    Classic25D, ControlError, Controller, EndEffectorTwist, Ibvs, InteractionAt, Measurement, Pbvs,
    ReferenceFeature, Validation,
};
use servo_geometry::{integrate_world_twist, rotation_angle_between};

#[derive(Debug)]
struct ConstantTwist(EndEffectorTwist);

impl Controller for ConstantTwist {
    fn name(&self) -> &str {
        "constant"
    }
    fn validate(&self) -> Result<Validation, ControlError> {
        Ok(Validation::default())
    }
    fn compute(&mut self, _: &Measurement) -> Result<EndEffectorTwist, ControlError> {
        Ok(self.0)
    }
}

fn start(seed: u64) -> Isometry3<f64> {
    common::StartSampler::default()
        .sample(&mut ChaCha8Rng::seed_from_u64(seed), &common::plate(false))
}

#[test]
fn zero_order_hold_integrates_a_held_twist_exactly_and_fov_ends_the_run() {
    let twist = EndEffectorTwist {
        linear: Vector3::new(0.01, -0.02, 0.005),
        angular: Vector3::new(0.02, 0.01, -0.03),
    };
    let mount = common::mount(
        0.7,
        &Vector3::new(1.0, 2.0, 0.5),
        Vector3::new(0.02, 0.0, 0.05),
    );
    let s = start(1);
    let mut ideal = IdealLoop::new(
        common::scene(&s, mount, false, false),
        Timing::ZeroOrderHold {
            camera_period_s: 0.01,
        },
        Perception::Exact,
        ConstantTwist(twist),
    )
    .unwrap();
    for _ in 0..100 {
        ideal.step().unwrap();
    }
    let once = integrate_world_twist(&(s * mount.inverse()), &twist.linear, &twist.angular, 1.0);
    // 100 exact steps of a constant twist compose to one step of 1 s (round-off only).
    assert!((ideal.flange().translation.vector - once.translation.vector).norm() < 1e-14);
    assert!(
        rotation_angle_between(
            &ideal.flange().rotation.to_rotation_matrix(),
            &once.rotation.to_rotation_matrix()
        ) < 1e-14
    );
    assert!((ideal.time_s() - 1.0).abs() < 1e-12);
    // Sideways at 0.5 m/s: the markers leave the 640 x 480 image.
    let fast = EndEffectorTwist {
        linear: Vector3::new(0.5, 0.0, 0.0),
        angular: Vector3::zeros(),
    };
    let mut ideal = IdealLoop::new(
        common::scene(&s, Isometry3::identity(), false, true),
        Timing::ZeroOrderHold {
            camera_period_s: 0.01,
        },
        Perception::Exact,
        ConstantTwist(fast),
    )
    .unwrap();
    let err = loop {
        if let Err(e) = ideal.step() {
            break e;
        }
    };
    assert!(matches!(err, LoopError::FeatureLeftImage { .. }), "{err}");
    assert!(err.to_string().contains("left the image at t = "), "{err}");
}

#[test]
fn scenes_are_validated() {
    let s = start(2);
    let law = || ConstantTwist(EndEffectorTwist::default());
    let timing = Timing::ZeroOrderHold {
        camera_period_s: 0.01,
    };
    let mut scene = common::scene(&s, Isometry3::identity(), false, false);
    scene.points.truncate(3);
    let err = IdealLoop::new(scene, timing, Perception::Exact, law()).unwrap_err();
    assert!(
        err.to_string()
            .contains("the target has 3 points; the homography needs at least 4"),
        "{err}"
    );
    let mut scene = common::scene(&s, Isometry3::identity(), false, false);
    scene.points.push(TargetPoint {
        id: 9,
        position: Point3::new(0.05, 0.05, 0.01),
    });
    let err = IdealLoop::new(scene, timing, Perception::Exact, law()).unwrap_err();
    assert!(err.to_string().contains("not coplanar"), "{err}");
    let mut scene = common::scene(&s, Isometry3::identity(), false, false);
    scene.points[1].id = 0;
    let err = IdealLoop::new(scene, timing, Perception::Exact, law()).unwrap_err();
    assert!(err.to_string().contains("appears twice"), "{err}");
    let scene = common::scene(&s, Isometry3::identity(), false, false);
    let err = IdealLoop::new(
        scene,
        Timing::Continuous { step_s: 0.0 },
        Perception::Exact,
        law(),
    )
    .unwrap_err();
    assert!(
        err.to_string().contains("must be finite and positive"),
        "{err}"
    );
}

#[test]
fn vision_perception_agrees_with_the_exact_one() {
    let prior =
        nalgebra::Unit::new_normalize(common::desired_camera().rotation.inverse() * -Vector3::z());
    for seed in 0..20 {
        let s = start(100 + seed);
        let mount = common::mount(0.4, &Vector3::y(), Vector3::zeros());
        let law = || {
            ConstantTwist(EndEffectorTwist {
                linear: Vector3::new(0.01, 0.0, 0.0),
                angular: Vector3::new(0.0, 0.02, 0.0),
            })
        };
        let timing = Timing::ZeroOrderHold {
            camera_period_s: 0.01,
        };
        let mut exact = IdealLoop::new(
            common::scene(&s, mount, false, false),
            timing,
            Perception::Exact,
            law(),
        )
        .unwrap();
        let tracker = common::noise_free_tracker(prior);
        let mut vision = IdealLoop::new(
            common::scene(&s, mount, false, false),
            timing,
            Perception::Vision(Box::new(tracker)),
            law(),
        )
        .unwrap();
        for _ in 0..5 {
            let a = exact.step().unwrap().measurement;
            let b = vision.step().unwrap().measurement;
            // Noise-free vision: its LM fit converges to round-off (~1e-12 here).
            assert!(rotation_angle_between(&a.motion.rotation, &b.motion.rotation) < 1e-9);
            assert!((a.motion.x_h - b.motion.x_h).norm() < 1e-9);
            assert!((a.motion.normal.into_inner() - b.motion.normal.into_inner()).norm() < 1e-9);
            for (fa, fb) in a.features.iter().zip(&b.features) {
                assert!(
                    (fa.alpha - fb.alpha).abs() < 1e-9 && fa.id == fb.id && fa.pixel == fb.pixel
                );
            }
        }
    }
}

/// With a correct depth guess and R_off = I, classic 2.5D decouples exactly:
/// e_v(t) = e_v(0) exp(-k_v t), e_w(t) = e_w(0) exp(-k_w t) (by (28)-(29) and (56)).
#[test]
fn classic_law_with_exact_depth_decays_exponentially_and_decoupled() {
    let s = start(3);
    let (k_v, k_w) = (0.8, 0.5);
    let law = Classic25D {
        k_v,
        k_w,
        z1_guess_m: common::Z1_STAR,
        reference: ReferenceFeature::default(),
    };
    let mut ideal = IdealLoop::new(
        common::scene(&s, Isometry3::identity(), false, false),
        Timing::Continuous { step_s: 1e-3 },
        Perception::Exact,
        law,
    )
    .unwrap();
    let (w0, v0) = ideal.truth().errors();
    for _ in 0..3000 {
        ideal.step().unwrap();
    }
    let t = ideal.time_s();
    let (w, v) = ideal.truth().errors();
    // RK4 at h = 1e-3 with rates <= 0.8: truncation ~1e-15 per step.
    assert!(
        (w - w0 * (-k_w * t).exp()).norm() < 1e-10 * w0.norm(),
        "{w} vs {}",
        w0 * (-k_w * t).exp()
    );
    assert!((v - v0 * (-k_v * t).exp()).norm() < 1e-10 * v0.norm());
}

/// Every baseline converges at R_off = 0 with a 30% high depth guess, and PBVS moves
/// the camera centre on a straight line in F*.
#[test]
fn baselines_converge_without_mount_rotation() {
    let guess = 1.3 * common::Z1_STAR;
    let r = ReferenceFeature::default();
    let laws: Vec<Box<dyn Controller>> = vec![
        Box::new(Classic25D {
            k_v: 1.0,
            k_w: 0.5,
            z1_guess_m: guess,
            reference: r,
        }),
        Box::new(Pbvs {
            k_v: 1.0,
            k_w: 0.5,
            z1_guess_m: guess,
            reference: r,
        }),
        Box::new(Ibvs {
            k_v: 1.0,
            k_w: 0.5,
            z1_guess_m: guess,
            reference: r,
            interaction: InteractionAt::Current,
        }),
        Box::new(Ibvs {
            k_v: 1.0,
            k_w: 0.5,
            z1_guess_m: guess,
            reference: r,
            interaction: InteractionAt::Desired,
        }),
        Box::new(Ibvs {
            k_v: 1.0,
            k_w: 0.5,
            z1_guess_m: guess,
            reference: r,
            interaction: InteractionAt::Mean,
        }),
    ];
    let s = start(4);
    for law in laws {
        let name = law.name().to_string();
        let pbvs = name == "pbvs";
        let mut ideal = IdealLoop::new(
            common::scene(&s, Isometry3::identity(), false, true),
            Timing::ZeroOrderHold {
                camera_period_s: 1.0 / 120.0,
            },
            Perception::Exact,
            law,
        )
        .unwrap();
        let desired = common::desired_camera();
        let p0 = desired
            .inverse_transform_point(&Point3::from(s.translation.vector))
            .coords;
        let mut off_line: f64 = 0.0;
        while ideal.time_s() < 60.0 {
            ideal.step().unwrap_or_else(|e| panic!("{name}: {e}"));
            let p = desired
                .inverse_transform_point(&Point3::from(ideal.camera().translation.vector))
                .coords;
            off_line = off_line.max(p.cross(&p0).norm() / p0.norm());
        }
        let truth = ideal.truth();
        assert!(
            truth.translation_error_m() < 1e-6 && truth.rotation_error_rad() < 1e-6,
            "{name}"
        );
        if pbvs {
            // Straight line through the goal: distance from the line through p0 and 0.
            assert!(off_line < 1e-12, "pbvs off its line by {off_line}");
        }
    }
}
