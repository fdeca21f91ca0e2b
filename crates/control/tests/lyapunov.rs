//! The Lyapunov derivative of the closed loop, law -> (34) -> (28)-(29), against
//! the corrected (59): V' <= -c_w ||e_w||^2 - c_v ||e_v||^2 with
//! c_w = lambda_1 k_w - 1/(4 lambda_1 k_n1), c_v = lambda_1 k_v; the sharpness of
//! k_n1 > 1/(4 lambda_1^2 k_w) for this V, and the failure of the printed (49)
//! past about 75 deg. Also lambda_1 = cos(theta_0) (the Remark 4 / Appendix claim).

#[path = "../examples/common/mod.rs"]
mod common;

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use servo_control::error_system::open_loop_rates;
use servo_control::ideal_loop::{IdealLoop, Perception, Scene, TargetPoint, Timing};
use servo_control::robust::decay_coefficients;
use servo_control::{
    minimum_k_n1, Controller, ReferenceFeature, Robust25D, RobustBounds, RobustConfig, RobustGains,
};
use servo_geometry::skew;

/// V' = e_w . e_w' + z1* e_v . e_v' for the law's twist at the loop's current state,
/// with the camera twist of (34) in the base frame plus the offset term.
fn lyapunov_rate(ideal: &mut IdealLoop<Robust25D>) -> (f64, Vector3<f64>, Vector3<f64>) {
    let measurement = ideal.measure().unwrap();
    let mut law = ideal.controller().clone();
    let twist = law.compute(&measurement).unwrap();
    let truth = ideal.truth();
    let flange = *ideal.flange();
    let camera = ideal.camera();
    let w_c = camera.rotation.inverse() * twist.angular;
    let centre_velocity = twist.linear + twist.angular.cross(&(flange.rotation * truth.t_off));
    let v_c = camera.rotation.inverse() * centre_velocity;
    let (e_w, e_v) = truth.errors();
    let p = truth.reference_point;
    let m = nalgebra::Vector2::new(p.x / p.z, p.y / p.z);
    let (dw, dv) = open_loop_rates(&e_w, &m, truth.z1_star() / p.z, truth.z1_star(), &v_c, &w_c);
    (e_w.dot(&dw) + truth.z1_star() * e_v.dot(&dv), e_w, e_v)
}

fn law(gains: RobustGains, z_max: f64, theta_max: f64, t_max: f64) -> Robust25D {
    Robust25D::new(RobustConfig {
        gains,
        bounds: RobustBounds {
            z_max_m: z_max,
            theta0_max_rad: theta_max,
            t_max_m: t_max,
        },
        sampled: None,
        reference: ReferenceFeature::NearestDesiredPrincipalPoint,
    })
    .unwrap()
}

#[test]
fn lambda_1_is_cos_theta_0() {
    let mut rng = ChaCha8Rng::seed_from_u64(21);
    for _ in 0..200 {
        let theta = rng.random_range(0.0..3.1);
        let r = UnitQuaternion::from_scaled_axis(common::random_unit(&mut rng) * theta)
            .to_rotation_matrix();
        let sym = (r.matrix() + r.matrix().transpose()) * 0.5;
        let mut eig: Vec<f64> = sym.symmetric_eigen().eigenvalues.iter().copied().collect();
        eig.sort_by(f64::total_cmp);
        assert!((eig[0] - theta.cos()).abs() < 1e-12 && (eig[1] - theta.cos()).abs() < 1e-12);
        assert!((eig[2] - 1.0).abs() < 1e-12);
    }
}

#[test]
fn closed_loop_v_dot_obeys_the_corrected_59_on_random_states() {
    let mut rng = ChaCha8Rng::seed_from_u64(22);
    let sampler = common::StartSampler {
        max_rotation_rad: 1.5,
        ..Default::default()
    };
    let points = common::plate(false);
    let mut tightest: f64 = f64::INFINITY;
    for k in 0..3000 {
        let angle = rng.random_range(0.0..88f64.to_radians());
        let theta_max = (angle + rng.random_range(0.0..0.02)).min(89.5f64.to_radians());
        let t_off = if k % 2 == 0 {
            Vector3::zeros()
        } else {
            common::random_unit(&mut rng) * rng.random_range(0.0..0.1)
        };
        let t_max = t_off.norm() * rng.random_range(1.0..1.5);
        let mount = common::mount(angle, &common::random_unit(&mut rng), t_off);
        let k_w = rng.random_range(0.05..2.0);
        let gains = RobustGains {
            k_v: rng.random_range(0.05..2.0),
            k_w,
            k_n1: minimum_k_n1(k_w, theta_max.cos()) * rng.random_range(1.001..3.0),
        };
        let z_max = common::Z1_STAR * rng.random_range(1.0..2.0);
        let start = sampler.sample(&mut rng, &points);
        let mut ideal = IdealLoop::new(
            common::scene(&start, mount, false, false),
            Timing::Continuous { step_s: 1e-3 },
            Perception::Exact,
            law(gains, z_max, theta_max, t_max),
        )
        .unwrap();
        let (v_dot, e_w, e_v) = lyapunov_rate(&mut ideal);
        // The true lambda_1 = cos(angle) gives the tightest valid bound.
        let (c_w, c_v) = decay_coefficients(&gains, angle.cos());
        let bound = -c_w * e_w.norm_squared() - c_v * e_v.norm_squared();
        // Round-off of V' is ~1e-15 of its terms' magnitude (~1); 1e-12 absolute covers it.
        assert!(
            v_dot <= bound + 1e-12,
            "V' = {v_dot} > {bound} (angle {angle}, gains {gains:?})"
        );
        tightest = tightest.min(bound - v_dot);
    }
    assert!(tightest >= -1e-12);
}

/// The worst state for the completed square: reference point on the optical axis at
/// depth z1* (m = 0, alpha = 1, so rho = z_max = z1* is tight and L_v = I), R_off about
/// the optical axis, e_w perpendicular to it, and e_v along [e_3]_x R_off^T e_w with the
/// length that maximises the cross term minus the damping.
fn worst_state_v_dot(angle: f64, k_n1_over_minimum: f64, printed_49: bool) -> f64 {
    let z1 = 0.5;
    let (k_v, k_w) = (1e-4, 0.5);
    let lambda_1 = angle.cos();
    let k_n1 = if printed_49 {
        k_n1_over_minimum / (lambda_1 * k_w)
    } else {
        k_n1_over_minimum * minimum_k_n1(k_w, lambda_1)
    };
    let gains = RobustGains { k_v, k_w, k_n1 };
    let r_off_t = UnitQuaternion::from_scaled_axis(Vector3::z() * angle).inverse();
    let e_w = Vector3::new(0.2, -0.1, 0.0);
    let direction = (skew(&Vector3::z()) * (r_off_t * e_w)).normalize();
    let damping = 3.0 * k_v + k_n1 * k_w * k_w * z1 * z1;
    let length = k_w * z1 * e_w.norm() / (2.0 * lambda_1 * damping);
    let e_v = direction * length;
    // Current camera = world frame; desired camera from R = exp(e_w) and m* = -e_v.
    let reference = Point3::new(0.0, 0.0, z1);
    let r_desired = UnitQuaternion::from_scaled_axis(e_w);
    let m_star = Vector3::new(-e_v.x, -e_v.y, 1.0);
    let desired = Isometry3::from_parts(
        Translation3::from(reference.coords - r_desired * (m_star * z1)),
        r_desired,
    );
    let mut points = vec![TargetPoint {
        id: 0,
        position: reference,
    }];
    for (k, (dx, dy)) in [(-0.1, -0.1), (0.1, -0.1), (0.1, 0.1), (-0.1, 0.1)]
        .iter()
        .enumerate()
    {
        points.push(TargetPoint {
            id: k as u32 + 1,
            position: reference + Vector3::new(*dx, *dy, 0.0),
        });
    }
    let mount = common::mount(angle, &Vector3::z(), Vector3::zeros());
    let scene = Scene {
        points,
        desired_camera: desired,
        mount,
        start_flange: mount.inverse(),
        intrinsics: common::intrinsics(),
        image_size_px: None,
        truth_reference: ReferenceFeature::Id(0),
    };
    let theta_max = angle.max(1e-9);
    let law = Robust25D::new(RobustConfig {
        gains,
        bounds: RobustBounds {
            z_max_m: z1,
            theta0_max_rad: theta_max,
            t_max_m: 0.0,
        },
        sampled: None,
        reference: ReferenceFeature::Id(0),
    });
    // Gains below the minimum are refused by the check, so build the law through a
    // bound the gains do satisfy, then evaluate the state with the true R_off.
    let law = match law {
        Ok(law) => law,
        Err(_) => Robust25D::new(RobustConfig {
            gains,
            bounds: RobustBounds {
                z_max_m: z1,
                theta0_max_rad: (0.25 / (k_n1 * k_w)).sqrt().acos() * 0.999,
                t_max_m: 0.0,
            },
            sampled: None,
            reference: ReferenceFeature::Id(0),
        })
        .unwrap(),
    };
    let mut ideal = IdealLoop::new(
        scene,
        Timing::Continuous { step_s: 1e-3 },
        Perception::Exact,
        law,
    )
    .unwrap();
    let truth = ideal.truth();
    let (t_w, t_v) = truth.errors();
    assert!(
        (t_w - e_w).norm() < 1e-12 && (t_v - e_v).norm() < 1e-12,
        "{t_w} {t_v}"
    );
    lyapunov_rate(&mut ideal).0
}

#[test]
fn k_n1_minimum_is_sharp_for_this_v() {
    for deg in [30.0f64, 60.0, 80.0, 85.0] {
        let angle = deg.to_radians();
        assert!(
            worst_state_v_dot(angle, 1.01, false) < 0.0,
            "{deg} deg, 1.01 x minimum"
        );
        assert!(
            worst_state_v_dot(angle, 0.99, false) > 0.0,
            "{deg} deg, 0.99 x minimum"
        );
    }
}

#[test]
fn printed_49_lets_v_grow_past_75_degrees() {
    // (49): k_n1 > 1/(lambda_1 k_w). Below 1/(4 lambda_1^2 k_w) iff lambda_1 < 1/4 (75.5 deg).
    assert!(worst_state_v_dot(70f64.to_radians(), 1.01, true) < 0.0);
    assert!(worst_state_v_dot(80f64.to_radians(), 1.01, true) > 0.0);
    assert!(worst_state_v_dot(85f64.to_radians(), 1.01, true) > 0.0);
}
