//! The open-loop dynamics (28)-(29) and the twist mapping (34) against central
//! finite differences of the errors computed from ground truth, and the same
//! check through the vision pipeline.

#[path = "../examples/common/mod.rs"]
mod common;

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use servo_control::error_system::open_loop_rates;
use servo_control::ideal_loop::{IdealLoop, Perception, Timing};
use servo_control::{ControlError, Controller, EndEffectorTwist, Measurement, Truth, Validation};
use servo_geometry::integrate_world_twist;

fn random_pose(rng: &mut ChaCha8Rng, max_angle: f64) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(
            rng.random_range(-0.5..0.5),
            rng.random_range(-0.5..0.5),
            rng.random_range(-0.5..0.5),
        ),
        UnitQuaternion::from_scaled_axis(
            common::random_unit(rng) * rng.random_range(0.0..max_angle),
        ),
    )
}

fn random_vector(rng: &mut ChaCha8Rng, scale: f64) -> Vector3<f64> {
    common::random_unit(rng) * rng.random_range(0.1..1.0) * scale
}

/// A camera pose moved along `R(t) = R exp([w_c] t)`, `p(t) = p + R v_c t` (twist in F).
fn moved(
    camera: &Isometry3<f64>,
    v_c: &Vector3<f64>,
    w_c: &Vector3<f64>,
    t: f64,
) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::from(camera.translation.vector + camera.rotation * v_c * t),
        camera.rotation * UnitQuaternion::from_scaled_axis(w_c * t),
    )
}

fn relative(a: &Vector3<f64>, b: &Vector3<f64>) -> f64 {
    (a - b).norm() / b.norm()
}

/// A random scene: desired camera, current camera with a rotation error up to
/// 2.8 rad (e_w stays away from the pi branch cut), and a point 0.3-3 m in front
/// of both.
fn random_state(rng: &mut ChaCha8Rng) -> (Isometry3<f64>, Isometry3<f64>, Point3<f64>) {
    loop {
        let desired = random_pose(rng, 3.1);
        let current = desired * random_pose(rng, 2.8);
        let point = desired
            * Point3::new(
                rng.random_range(-0.5..0.5),
                rng.random_range(-0.5..0.5),
                rng.random_range(0.3..3.0),
            );
        let z = current.inverse_transform_point(&point).z;
        if z > 0.3 && z < 3.0 {
            return (desired, current, point);
        }
    }
}

#[test]
fn open_loop_28_29_match_central_differences_from_ground_truth() {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let identity = Isometry3::identity();
    let mut worst: f64 = 0.0;
    for _ in 0..2000 {
        let (desired, camera, point) = random_state(&mut rng);
        let v_c = random_vector(&mut rng, 0.3);
        let w_c = random_vector(&mut rng, 1.0);
        let truth = Truth::from_poses(&camera, &desired, &point, &identity);
        let (e_w, _) = truth.errors();
        let p = truth.reference_point;
        let m = nalgebra::Vector2::new(p.x / p.z, p.y / p.z);
        let alpha = truth.z1_star() / p.z;
        let (dw, dv) = open_loop_rates(&e_w, &m, alpha, truth.z1_star(), &v_c, &w_c);
        // h = 1e-5: central-difference truncation h^2 |e'''| / 6 ~ 1e-11 against rates of
        // order 0.1-1, round-off 1e-16 / h ~ 1e-11: both far below the 1e-7 criterion.
        let h = 1e-5;
        let ahead =
            Truth::from_poses(&moved(&camera, &v_c, &w_c, h), &desired, &point, &identity).errors();
        let behind =
            Truth::from_poses(&moved(&camera, &v_c, &w_c, -h), &desired, &point, &identity)
                .errors();
        let fd_w = (ahead.0 - behind.0) / (2.0 * h);
        let fd_v = (ahead.1 - behind.1) / (2.0 * h);
        worst = worst.max(relative(&fd_w, &dw)).max(relative(&fd_v, &dv));
    }
    println!("worst relative error {worst:e}");
    assert!(worst < 1e-7, "worst relative error {worst:e}");
}

/// (34) in the base frame (DESIGN.md, the (34) note): a flange twist (v_e, w_e) in F_o
/// gives the camera w_c = R_off^T R_0^T w_e and, with t_off = 0, v_c = R_off^T R_0^T v_e;
/// with t_off != 0 the camera centre gains w_c x (R_off^T t_off).
#[test]
fn eq_34_holds_for_base_frame_twists_and_the_offset_term() {
    let mut rng = ChaCha8Rng::seed_from_u64(12);
    let mut worst: f64 = 0.0;
    let mut worst_flange_frame: f64 = f64::INFINITY;
    for k in 0..500 {
        let (desired, _, point) = random_state(&mut rng);
        let flange = random_pose(&mut rng, 3.0);
        let t_off = if k % 2 == 0 {
            Vector3::zeros()
        } else {
            random_vector(&mut rng, 0.1)
        };
        let mount = common::mount(
            rng.random_range(0.0..1.5),
            &common::random_unit(&mut rng),
            t_off,
        );
        let camera = flange * mount;
        if camera.inverse_transform_point(&point).z < 0.2 {
            continue;
        }
        let v_e = random_vector(&mut rng, 0.3);
        let w_e = random_vector(&mut rng, 1.0);
        let to_camera = (flange.rotation * mount.rotation).inverse();
        let w_c = to_camera * w_e;
        let v_c = to_camera * v_e + w_c.cross(&(mount.rotation.inverse() * t_off));
        let truth = Truth::from_poses(&camera, &desired, &point, &mount);
        let (e_w, _) = truth.errors();
        let p = truth.reference_point;
        let m = nalgebra::Vector2::new(p.x / p.z, p.y / p.z);
        let (dw, dv) =
            open_loop_rates(&e_w, &m, truth.z1_star() / p.z, truth.z1_star(), &v_c, &w_c);
        let h = 1e-5;
        let at = |t: f64| {
            let f = integrate_world_twist(&flange, &v_e, &w_e, t);
            Truth::from_poses(&(f * mount), &desired, &point, &mount).errors()
        };
        let (a, b) = (at(h), at(-h));
        worst = worst
            .max(relative(&((a.0 - b.0) / (2.0 * h)), &dw))
            .max(relative(&((a.1 - b.1) / (2.0 * h)), &dv));
        // The paper's reading "(v_e, w_e) in F_e" would map with R_off^T only.
        let w_c_flange_frame = mount.rotation.inverse() * w_e;
        let (dw_wrong, _) = open_loop_rates(&e_w, &m, 1.0, 1.0, &v_c, &w_c_flange_frame);
        worst_flange_frame =
            worst_flange_frame.min(relative(&((a.0 - b.0) / (2.0 * h)), &dw_wrong));
    }
    assert!(worst < 1e-7, "worst relative error {worst:e}");
    // The flange-frame reading is wrong by O(1) whenever R_0 is not the identity.
    assert!(worst_flange_frame > 1e-3, "{worst_flange_frame}");
}

/// A law that commands a fixed camera twist (for driving the loop open-loop).
struct FixedCameraTwist {
    v_c: Vector3<f64>,
    w_c: Vector3<f64>,
}

impl Controller for FixedCameraTwist {
    fn name(&self) -> &str {
        "fixed"
    }
    fn validate(&self) -> Result<Validation, ControlError> {
        Ok(Validation::default())
    }
    fn compute(&mut self, m: &Measurement) -> Result<EndEffectorTwist, ControlError> {
        Ok(EndEffectorTwist::from_camera_twist_assuming_identity_mount(
            &m.flange_rotation,
            &self.v_c,
            &self.w_c,
        ))
    }
}

/// Establishes a tracker's n* on a frame far enough from the goal that the free
/// decomposition is unambiguous (near H = I the two valid normals nearly coincide and
/// fall in any useful prior cone), as a run does on its first frame.
fn established_tracker(prior: nalgebra::Unit<Vector3<f64>>) -> Perception {
    let identity = Isometry3::identity();
    for k in 0..20 {
        let angle = 0.2 + 0.02 * f64::from(k);
        let teach = common::desired_camera()
            * Isometry3::new(
                Vector3::new(0.12, -0.05, 0.08),
                Vector3::new(0.1, angle, -0.1),
            );
        let tracker = common::noise_free_tracker(prior);
        let Ok(mut ideal) = IdealLoop::new(
            common::scene(&teach, identity, true, false),
            Timing::ZeroOrderHold {
                camera_period_s: 0.01,
            },
            Perception::Vision(Box::new(tracker)),
            FixedCameraTwist {
                v_c: Vector3::zeros(),
                w_c: Vector3::zeros(),
            },
        ) else {
            continue;
        };
        if ideal.measure().is_ok() {
            return ideal.perception();
        }
    }
    panic!("no unambiguous teach frame");
}

/// Through the vision pipeline: 16 markers, noise-free pixels; the tracker (n* held
/// fixed, (R, x_h) fitted to the reprojection error) at +-h gives e_w and e_v whose
/// central differences must match (28)-(29) evaluated with the tracker's own estimates
/// (and the true z_1*, which no vision measures). Conditioning filter: start poses keep
/// every marker inside the image with a 20 px margin (the sampler), and scenes whose
/// vision errors on e_w or e_v at the start exceed 1e-9 of the truth are skipped (counted).
#[test]
fn open_loop_through_the_vision_pipeline_with_16_points() {
    let mut rng = ChaCha8Rng::seed_from_u64(13);
    let sampler = common::StartSampler::default();
    let points = common::plate(true);
    let mut worst: f64 = 0.0;
    let mut checked = 0;
    let mut skipped = 0;
    let identity = Isometry3::identity();
    // The plate normal seen from F*, towards the plate (n*^T m* > 0).
    let prior =
        nalgebra::Unit::new_normalize(common::desired_camera().rotation.inverse() * -Vector3::z());
    let established = established_tracker(prior);
    for _ in 0..220 {
        let start = sampler.sample(&mut rng, &points);
        let v_c = random_vector(&mut rng, 0.1);
        let w_c = random_vector(&mut rng, 0.5);
        let h = 1e-4;
        // Warm the tracker at the start pose, then evaluate each pose from that state.
        let warm = {
            let mut ideal = IdealLoop::new(
                common::scene(&start, identity, true, false),
                Timing::ZeroOrderHold {
                    camera_period_s: 0.01,
                },
                established.clone(),
                FixedCameraTwist { v_c, w_c },
            )
            .expect("valid scene");
            if ideal.measure().is_err() {
                skipped += 1;
                continue;
            }
            ideal.perception()
        };
        let errors_at = |t: f64| -> Option<(Vector3<f64>, Vector3<f64>, Measurement)> {
            let camera = moved(&start, &v_c, &w_c, t);
            let mut ideal = IdealLoop::new(
                common::scene(&camera, identity, true, false),
                Timing::ZeroOrderHold {
                    camera_period_s: 0.01,
                },
                warm.clone(),
                FixedCameraTwist { v_c, w_c },
            )
            .ok()?;
            let m = ideal.measure().ok()?;
            let r = servo_control::ReferenceFeature::NearestDesiredPrincipalPoint
                .select(&m)
                .ok()?
                .clone();
            let e_w = servo_control::error_system::rotation_error(&m.motion.rotation);
            let e_v = servo_control::error_system::translation_error(
                &r.normalized,
                &r.desired_normalized,
                r.alpha,
            );
            Some((e_w, e_v, m))
        };
        let (Some(now), Some(ahead), Some(behind)) = (errors_at(0.0), errors_at(h), errors_at(-h))
        else {
            skipped += 1;
            continue;
        };
        let reference = servo_control::ReferenceFeature::NearestDesiredPrincipalPoint
            .select(&now.2)
            .unwrap()
            .clone();
        let reference_world = points
            .iter()
            .find(|p| p.id == reference.id)
            .unwrap()
            .position;
        let truth = Truth::from_poses(
            &start,
            &common::desired_camera(),
            &reference_world,
            &identity,
        );
        let (true_w, true_v) = truth.errors();
        if (now.0 - true_w).norm() > 1e-9 || (now.1 - true_v).norm() > 1e-9 {
            skipped += 1;
            continue;
        }
        let (dw, dv) = open_loop_rates(
            &now.0,
            &reference.normalized,
            reference.alpha,
            truth.z1_star(),
            &v_c,
            &w_c,
        );
        let fd_w = (ahead.0 - behind.0) / (2.0 * h);
        let fd_v = (ahead.1 - behind.1) / (2.0 * h);
        worst = worst.max(relative(&fd_w, &dw)).max(relative(&fd_v, &dv));
        checked += 1;
    }
    // Vision round-off ~1e-12 divided by 2h = 2e-4 gives ~1e-8; truncation h^2 ~ 1e-8.
    println!("worst relative error {worst:e} over {checked} scenes ({skipped} filtered)");
    assert!(worst < 1e-5, "worst relative error {worst:e}");
    assert!(
        checked >= 200 && skipped <= 20,
        "{checked} checked, {skipped} filtered out"
    );
}
