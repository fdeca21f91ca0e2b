//! The backstepping law's Lyapunov rate on random states of the whole loop
//! (docs/control-backstepping.md): a UR5 with random link inertias carrying a
//! camera with an unknown mount, the robust law's twist from a measurement of
//! the reference feature, and a tracking error `s`. With the exact model and
//! the twist's true rate, `V_total = V + s^T M s / 2` must obey
//! `V_total' <= -c_w^b |e_w|^2 - c_v^b |e_v|^2 - 2 k V_s`.
//!
//! Nothing here reuses the law's own arithmetic: the arm's acceleration is the
//! model's forward dynamics, the reference's rate is a central difference of
//! `J(q(t))^-1 u(t)`, `Mdot` a central difference of `M(q(t))`, and `V'` comes
//! from the open-loop error rates (28)-(29) of the arm's actual twist.

use std::f64::consts::FRAC_PI_2;

use nalgebra::{
    DMatrix, DVector, Isometry3, Matrix3, Matrix6xX, Translation3, Unit, UnitQuaternion, Vector2,
    Vector3, Vector6,
};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use servo_control::error_system::{open_loop_rates, rotation_error, translation_error};
use servo_control::{
    Controller, FeatureObservation, Measurement, ReferenceFeature, Robust25D, RobustBounds,
    RobustConfig, RobustGains,
};
use servo_dynamics::{
    Backstepping, BacksteppingGains, BacksteppingRates, ChainDynamics, CouplingWeights, Inertia,
};
use servo_kinematics::dh::{chain_from_dh, DhRow};
use servo_kinematics::{Damping, JointKind, JointLimits, SerialChain};
use servo_vision::PlanarMotion;

fn unit(rng: &mut ChaCha8Rng) -> Vector3<f64> {
    loop {
        let v = Vector3::from_fn(|_, _| rng.random_range(-1.0..1.0));
        let n = v.norm();
        if n > 0.1 && n <= 1.0 {
            return v / n;
        }
    }
}

fn ur5() -> SerialChain {
    let table = [
        (0.0, FRAC_PI_2, 0.089159),
        (-0.425, 0.0, 0.0),
        (-0.39225, 0.0, 0.0),
        (0.0, FRAC_PI_2, 0.10915),
        (0.0, -FRAC_PI_2, 0.09465),
        (0.0, 0.0, 0.0823),
    ];
    let rows: Vec<DhRow> = table
        .iter()
        .enumerate()
        .map(|(i, &(a, alpha, d))| DhRow {
            name: format!("joint_{}", i + 1),
            kind: JointKind::Revolute,
            a,
            alpha,
            d,
            theta: 0.0,
            limits: JointLimits::UNLIMITED,
        })
        .collect();
    chain_from_dh(&rows).unwrap()
}

fn random_arm(rng: &mut ChaCha8Rng) -> ChainDynamics {
    let bodies = (0..6)
        .map(|i| {
            let moments = Vector3::from_fn(|_, _| rng.random_range(0.01..0.02));
            Inertia::new(
                &format!("link {i}"),
                rng.random_range(0.5..8.0),
                unit(rng) * rng.random_range(0.0..0.2),
                Matrix3::from_diagonal(&moments),
            )
            .unwrap()
        })
        .collect();
    ChainDynamics::new(ur5(), bodies, Vector3::new(0.0, 0.0, -9.81)).unwrap()
}

fn jacobian(chain: &SerialChain, q: &[f64]) -> Matrix6xX<f64> {
    let mut j = Matrix6xX::zeros(6);
    chain.jacobian(q, &Vector3::zeros(), &mut j).unwrap();
    j
}

/// `J(q)^-1 u`, by LU: independent of the law's DLS.
fn reference(chain: &SerialChain, q: &[f64], u: &Vector6<f64>) -> DVector<f64> {
    let j = jacobian(chain, q);
    DMatrix::from_iterator(6, 6, j.iter().copied())
        .lu()
        .solve(&DVector::from_column_slice(u.as_slice()))
        .unwrap()
}

fn along(q: &[f64], qdot: &DVector<f64>, t: f64) -> Vec<f64> {
    q.iter().zip(qdot.iter()).map(|(p, v)| p + t * v).collect()
}

struct Scene {
    measurement: Measurement,
    /// `e_w`, `e_v`, `m`, `alpha_1`, `z_1*` from the true poses.
    e_w: Vector3<f64>,
    e_v: Vector3<f64>,
    m: Vector2<f64>,
    alpha: f64,
    z1_star: f64,
    flange: Isometry3<f64>,
    mount: Isometry3<f64>,
}

/// A camera on the flange at `q` with a mount within the bounds, a desired
/// view and the reference point; `None` when the point is behind the camera.
fn scene(
    rng: &mut ChaCha8Rng,
    chain: &SerialChain,
    q: &[f64],
    bounds: &RobustBounds,
) -> Option<Scene> {
    let mount = Isometry3::from_parts(
        Translation3::from(unit(rng) * rng.random_range(0.0..bounds.t_max_m)),
        UnitQuaternion::from_scaled_axis(unit(rng) * rng.random_range(0.0..bounds.theta0_max_rad)),
    );
    let flange = chain.tip_pose(q).unwrap();
    let camera = flange * mount;
    let relative = Isometry3::from_parts(
        Translation3::from(unit(rng) * rng.random_range(0.0..0.15)),
        UnitQuaternion::from_scaled_axis(unit(rng) * rng.random_range(0.0..1.2)),
    );
    let desired = camera * relative;
    let z1_star = rng.random_range(0.3..bounds.z_max_m);
    let m_star = Vector2::new(rng.random_range(-0.2..0.2), rng.random_range(-0.2..0.2));
    let world = desired * nalgebra::Point3::from(m_star.push(1.0) * z1_star);
    let local = camera.inverse_transform_point(&world);
    if local.z < 0.1 {
        return None;
    }
    let m = Vector2::new(local.x / local.z, local.y / local.z);
    let alpha = z1_star / local.z;
    let rotation = relative.rotation.to_rotation_matrix();
    let pixel = |n: &Vector2<f64>| n * 800.0 + Vector2::new(319.5, 239.5);
    let measurement = Measurement {
        features: vec![FeatureObservation {
            id: 0,
            pixel: pixel(&m),
            desired_pixel: pixel(&m_star),
            normalized: m,
            desired_normalized: m_star,
            alpha,
        }],
        motion: PlanarMotion {
            rotation,
            x_h: relative.translation.vector / z1_star,
            normal: Unit::new_normalize(Vector3::z()),
        },
        flange_rotation: flange.rotation.to_rotation_matrix(),
        time_s: 0.0,
        camera_period_s: 0.032,
    };
    Some(Scene {
        measurement,
        e_w: rotation_error(&rotation),
        e_v: translation_error(&m, &m_star, alpha),
        m,
        alpha,
        z1_star,
        flange,
        mount,
    })
}

/// The robust law with random gains that pass its continuous-time check.
fn robust_law(rng: &mut ChaCha8Rng) -> (Robust25D, RobustBounds) {
    let theta_max = rng.random_range(0.05..1.4);
    let bounds = RobustBounds {
        z_max_m: rng.random_range(0.4..1.0),
        theta0_max_rad: theta_max,
        t_max_m: rng.random_range(0.01..0.3),
    };
    let k_w = rng.random_range(0.05..2.0);
    let lambda_1 = theta_max.cos();
    let gains = RobustGains {
        k_v: rng.random_range(0.05..2.0),
        k_w,
        k_n1: servo_control::minimum_k_n1(k_w, lambda_1) * rng.random_range(1.05..4.0),
    };
    let law = Robust25D::new(RobustConfig {
        gains,
        bounds,
        sampled: None,
        reference: ReferenceFeature::NearestDesiredPrincipalPoint,
    })
    .unwrap();
    (law, bounds)
}

/// V' = e_w . e_w' + z1* e_v . e_v' of (28)-(29) for the arm twist `[v; w]`:
/// the camera's twist with the offset term, from the true mount. Linear in
/// the twist.
fn lyapunov_rate(scene: &Scene, twist: &[f64]) -> f64 {
    let camera = scene.flange * scene.mount;
    let to_camera = camera.rotation.inverse();
    let lever = scene.flange.rotation * scene.mount.translation.vector;
    let v = Vector3::new(twist[0], twist[1], twist[2]);
    let w = Vector3::new(twist[3], twist[4], twist[5]);
    let (e_w_rate, e_v_rate) = open_loop_rates(
        &scene.e_w,
        &scene.m,
        scene.alpha,
        scene.z1_star,
        &(to_camera * (v + w.cross(&lever))),
        &(to_camera * w),
    );
    scene.e_w.dot(&e_w_rate) + scene.z1_star * scene.e_v.dot(&e_v_rate)
}

/// One random state of the whole loop: an arm at `q`, the robust law, the
/// scene it measures, its twist `u` and coupling weights `alpha_1`, `rho'`.
struct Case {
    model: ChainDynamics,
    chain: SerialChain,
    q: Vec<f64>,
    law: Robust25D,
    scene: Scene,
    u: Vector6<f64>,
    alpha: f64,
    rho: f64,
}

/// A random [`Case`], or `None` when the reference point is behind the camera.
fn case(rng: &mut ChaCha8Rng) -> Option<Case> {
    let model = random_arm(rng);
    let chain = model.chain().clone();
    let q: Vec<f64> = (0..6).map(|_| rng.random_range(-3.0..3.0)).collect();
    let (mut law, bounds) = robust_law(rng);
    let scene = scene(rng, &chain, &q, &bounds)?;
    let twist = law.compute(&scene.measurement).unwrap();
    let u = Vector6::from_iterator(twist.linear.iter().chain(twist.angular.iter()).copied());
    let (alpha, rho) = law.coupling(&scene.measurement).unwrap();
    Some(Case {
        model,
        chain,
        q,
        law,
        scene,
        u,
        alpha,
        rho,
    })
}

/// `(V_total' - bound) / scale` at one random state, or `None` for a state
/// outside the proof's case (the point behind the camera, a damped Jacobian).
fn margin(rng: &mut ChaCha8Rng, damping_factor: f64) -> Option<f64> {
    let Case {
        model,
        chain,
        q,
        law,
        scene,
        u,
        alpha,
        rho,
    } = case(rng)?;
    let certificate = law.certificate();
    let minimum = BacksteppingRates::new(
        certificate.c_w,
        certificate.c_v,
        certificate.lambda_4,
        &BacksteppingGains {
            tracking_gain_per_s: 1.0,
            coupling_damping_s: f64::MAX,
            energy_scale_j: 1.0,
        },
    )
    .unwrap()
    .coupling_damping_min_s;
    let backstepping_gains = BacksteppingGains {
        tracking_gain_per_s: rng.random_range(1.0..40.0),
        coupling_damping_s: minimum * damping_factor * rng.random_range(1.001..3.0),
        energy_scale_j: 10f64.powf(rng.random_range(-3.0..0.5)),
    };
    let rates = BacksteppingRates::new(
        certificate.c_w,
        certificate.c_v,
        certificate.lambda_4,
        &BacksteppingGains {
            coupling_damping_s: backstepping_gains.coupling_damping_s.max(minimum * 1.001),
            ..backstepping_gains
        },
    )
    .unwrap();
    let damping = Damping::new(1e-3, 0.02).unwrap();
    let mut torque_law = Backstepping::new(model.clone(), backstepping_gains, damping).unwrap();

    let u_rate = Vector6::from_fn(|_, _| rng.random_range(-0.3..0.3));
    let qdot_d = reference(&chain, &q, &u);

    let j = jacobian(&chain, &q);
    let k_d = backstepping_gains.coupling_damping_s;
    let e_0 = backstepping_gains.energy_scale_j;
    // Half the states take the tracking error that the coupling favours most
    // against the damping, s* = E_0 Phi^-1 g / (2 k_d) with g_i = V'(J e_i)
    // and Phi = J^T W J: where Young's inequalities of the proof are tight.
    let s = if k_d > 0.0 && rng.random_bool(0.5) {
        let j = DMatrix::from_iterator(6, 6, j.iter().copied());
        let g = DVector::from_iterator(
            6,
            j.column_iter().map(|c| lyapunov_rate(&scene, c.as_slice())),
        );
        let w = DVector::from_fn(6, |i, _| {
            if i < 3 {
                alpha * alpha
            } else {
                1.0 + rho * rho
            }
        });
        let phi = j.transpose() * DMatrix::from_diagonal(&w) * &j;
        phi.lu().solve(&g).unwrap() * (e_0 / (2.0 * k_d))
    } else {
        DVector::from_fn(6, |_, _| rng.random_range(-0.3..0.3))
    };
    let qdot = &qdot_d + &s;
    let out = torque_law
        .torques(
            &q,
            qdot.as_slice(),
            &u,
            &u_rate,
            &CouplingWeights::new(alpha, rho).unwrap(),
        )
        .unwrap();
    if out.ik_damping > 0.0 || qdot_d.amax() > 10.0 || s.amax() > 10.0 {
        return None;
    }
    assert!((&out.qdot_desired - &qdot_d).amax() < 1e-9 * (1.0 + qdot_d.amax()));

    // The arm under the torques, and the reference's true rate.
    let mass = model.mass_matrix(&q).unwrap();
    let bias = model
        .inverse_dynamics(&q, qdot.as_slice(), &[0.0; 6])
        .unwrap();
    let qddot = mass.clone().lu().solve(&(&out.torques - bias)).unwrap();
    let h = 1e-7;
    let reference_at = |t: f64| reference(&chain, &along(&q, &qdot, t), &(u + u_rate * t));
    let reference_rate = (reference_at(h) - reference_at(-h)) / (2.0 * h);
    let mass_rate = (model.mass_matrix(&along(&q, &qdot, h)).unwrap()
        - model.mass_matrix(&along(&q, &qdot, -h)).unwrap())
        / (2.0 * h);
    let v_s = 0.5 * s.dot(&(&mass * &s)) / e_0;
    let v_s_rate =
        (s.dot(&(&mass * (qddot - reference_rate))) + 0.5 * s.dot(&(mass_rate * &s))) / e_0;
    let v_rate = lyapunov_rate(&scene, (j * &qdot).as_slice());

    let k = backstepping_gains.tracking_gain_per_s;
    let bound = -rates.c_w * scene.e_w.norm_squared()
        - rates.c_v * scene.e_v.norm_squared()
        - 2.0 * k * v_s;
    let scale = bound.abs() + v_rate.abs() + v_s_rate.abs();
    Some((v_rate + v_s_rate - bound) / scale)
}

/// The largest of `count` draws of `sample` that fall in the proof's case.
fn largest(seed: u64, count: usize, mut sample: impl FnMut(&mut ChaCha8Rng) -> Option<f64>) -> f64 {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let (mut tried, mut largest) = (0, f64::NEG_INFINITY);
    while tried < count {
        if let Some(value) = sample(&mut rng) {
            tried += 1;
            largest = largest.max(value);
        }
    }
    largest
}

#[test]
fn the_total_lyapunov_rate_obeys_its_bound_on_random_states() {
    // The central differences of the reference and of M along the motion
    // carry h^2 |qdot|^3 (1e-11 at h = 1e-7, |qdot| <= 20) and 1e-16 / h of
    // round-off: ~1e-9 of the scale. Half the states sit where the proof's
    // Young inequalities are tight, so the largest margin comes near zero.
    let worst = largest(31, 2000, |rng| margin(rng, 1.0));
    println!("worst (V_total' - bound) / scale over 2000 states: {worst:e}");
    assert!(worst < 1e-6, "{worst:e}");
}

#[test]
fn without_enough_coupling_damping_the_bound_fails_somewhere() {
    // Without the coupling damping (k_d = 0) the coupling of s is not
    // dominated, and random states find where the rate exceeds the bound.
    let worst = largest(32, 2000, |rng| margin(rng, 0.0));
    println!("worst without damping: {worst:e}");
    assert!(worst > 1e-3, "{worst:e}");
}

/// The coupling lemma of docs/control-backstepping.md at one random state:
/// `max_s [V'(J s) + s^T tau_d(s) / E_0] / (|e_w|^2 / (4 k_d) + |L_v^T e_v|^2 / (2 k_d))`,
/// with `tau_d` the law's own damping torque (its torques less those of the
/// same law without damping). The maximum of the concave quadratic is
/// `g^T A^-1 g / 4` with `g_i = V'(J e_i)` and `tau_d(s) = -A s`.
fn coupling_ratio(rng: &mut ChaCha8Rng) -> Option<f64> {
    let Case {
        model,
        chain,
        q,
        law: _,
        scene,
        u,
        alpha,
        rho,
    } = case(rng)?;
    let weights = CouplingWeights::new(alpha, rho).unwrap();
    let k_d = rng.random_range(0.1..10.0);
    let e_0 = 10f64.powf(rng.random_range(-3.0..0.5));
    let damping = Damping::new(1e-3, 0.02).unwrap();
    let mut laws = [k_d, 0.0].map(|coupling_damping_s| {
        Backstepping::new(
            model.clone(),
            BacksteppingGains {
                tracking_gain_per_s: 10.0,
                coupling_damping_s,
                energy_scale_j: e_0,
            },
            damping,
        )
        .unwrap()
    });
    let qdot_d = reference(&chain, &q, &u);
    let mut a = DMatrix::zeros(6, 6);
    for i in 0..6 {
        let mut qdot = qdot_d.clone();
        qdot[i] += 1.0;
        let [damped, undamped] = laws.each_mut().map(|law| {
            law.torques(&q, qdot.as_slice(), &u, &Vector6::zeros(), &weights)
                .unwrap()
        });
        if damped.ik_damping > 0.0 {
            return None;
        }
        a.set_column(i, &(undamped.torques - damped.torques));
    }
    let j = DMatrix::from_iterator(6, 6, jacobian(&chain, &q).iter().copied());
    let g = DVector::from_iterator(
        6,
        j.column_iter().map(|c| lyapunov_rate(&scene, c.as_slice())),
    );
    // In V_total the damping's power counts at 1 / E_0.
    let worst = g.dot(&a.lu().solve(&g)?) * e_0 / 4.0;
    let y = servo_control::error_system::l_v(&scene.m).transpose() * scene.e_v;
    let allowed = scene.e_w.norm_squared() / (4.0 * k_d) + y.norm_squared() / (2.0 * k_d);
    Some(worst / allowed)
}

#[test]
fn the_coupling_damping_dominates_the_coupling_and_no_more_than_needed() {
    // Young's and Cauchy-Schwarz's inequalities of the lemma are tight when
    // the reference feature's coupling lines up with the mount and the
    // offset, so over random states the ratio must stay under 1 (up to
    // round-off in solving A) and come close to it.
    let largest = largest(33, 3000, coupling_ratio);
    println!("largest coupling ratio over 3000 states: {largest}");
    assert!(largest <= 1.0 + 1e-9, "{largest}");
    assert!(largest > 0.8, "the lemma's bound is loose: {largest}");
}
