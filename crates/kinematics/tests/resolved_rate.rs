//! Resolved-rate IK: exactness away from singularities, the damping bound near
//! them, and limit enforcement by one uniform scale.

mod common;

use common::*;
use nalgebra::{DVector, Matrix6xX, Vector3, Vector6};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use servo_kinematics::{
    damped_least_squares, singularity_measures, Damping, JointKind, JointLimits, KinematicsError,
    LimitedBy, ResolvedRate, SerialChain,
};
use std::f64::consts::{FRAC_PI_2, PI};

fn random_twist(rng: &mut ChaCha8Rng, v_max: f64, w_max: f64) -> Vector6<f64> {
    let v = random_unit(rng) * rng.random_range(0.0..v_max);
    let w = random_unit(rng) * rng.random_range(0.0..w_max);
    Vector6::new(v.x, v.y, v.z, w.x, w.y, w.z)
}

fn jacobian_at(chain: &SerialChain, q: &[f64]) -> Matrix6xX<f64> {
    let mut jacobian = Matrix6xX::zeros(chain.dof());
    chain.jacobian(q, &Vector3::zeros(), &mut jacobian).unwrap();
    jacobian
}

fn relative_residual(jacobian: &Matrix6xX<f64>, qdot: &[f64], twist: &Vector6<f64>) -> f64 {
    (jacobian * DVector::from_column_slice(qdot) - twist).norm() / twist.norm()
}

#[test]
fn reproduces_the_twist_where_no_damping_or_limit_acts() {
    let damping = Damping::default();
    let mut solver = ResolvedRate::new(ur5(), damping, 0.01).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(20);
    let (mut tested, mut worst) = (0, 0.0f64);
    for _ in 0..3000 {
        // Inside the shipped limits (pi/2 of room, against pi * 0.01 of motion
        // per period), with |v| < 0.04 sqrt(2) so that even the largest
        // undamped gain, 1 / eps = 50, stays below the pi rad/s speed limit.
        let q = random_q(&mut rng, 6, FRAC_PI_2);
        let twist = random_twist(&mut rng, 0.04, 0.04);
        let solution = solver.solve(&q, &twist).unwrap();
        if solution.measures.sigma_min < damping.sigma_threshold() {
            assert!(solution.lambda > 0.0);
            continue;
        }
        assert_eq!(solution.lambda, 0.0);
        assert_eq!(solution.limited_by, LimitedBy::Nothing);
        assert_eq!(solution.scale, 1.0);
        let qdot = solution.qdot.to_vec();
        let residual = relative_residual(&jacobian_at(solver.chain(), &q), &qdot, &twist);
        worst = worst.max(residual);
        tested += 1;
    }
    // Normal equations with cond(J J^T) <= (sigma_1 / eps)^2 ~ 1e3: ~1e-13.
    println!("undamped, unlimited: {tested} samples, worst relative residual {worst:e}");
    assert!(tested > 1500, "{tested}");
    assert!(worst <= 1e-9, "{worst:e}");
}

#[test]
fn fewer_than_six_joints_give_the_least_squares_solution() {
    let damping = Damping::default();
    let mut rng = ChaCha8Rng::seed_from_u64(21);
    let mut tested = 0;
    for _ in 0..500 {
        let n = rng.random_range(1..6);
        let chain = random_chain(&mut rng, n);
        let q = random_q(&mut rng, n, PI);
        let jacobian = jacobian_at(&chain, &q);
        let twist = random_twist(&mut rng, 1.0, 1.0);
        let mut qdot = vec![0.0; n];
        let report = damped_least_squares(&jacobian, &twist, &damping, &mut qdot).unwrap();
        // sigma_min is the n-th singular value of J (the padded Gram matrix must
        // not leak its padding into the measures).
        let svd = jacobian.clone().svd(false, false);
        let sigma_min = svd.singular_values.min();
        let product: f64 = svd.singular_values.iter().product();
        assert!((report.measures.sigma_min - sigma_min).abs() < 1e-7 * svd.singular_values.max());
        // Each Gram eigenvalue carries ~1e-16 sigma_1^2 of round-off.
        let scale = svd.singular_values.max().powi(n as i32);
        assert!((report.measures.manipulability - product).abs() < 1e-9 * scale);
        if report.lambda == 0.0 {
            // Least squares: the residual is orthogonal to the range of J.
            let residual = &jacobian * DVector::from_column_slice(&qdot) - twist;
            let normal = jacobian.transpose() * residual;
            assert!(normal.norm() < 1e-12 * twist.norm() * (1.0 + jacobian.norm().powi(2)));
            tested += 1;
        }
    }
    assert!(tested > 300, "{tested}");
}

#[test]
fn singularity_measures_match_the_svd() {
    let mut rng = ChaCha8Rng::seed_from_u64(25);
    let ur5 = ur5_unlimited();
    for k in 0..600 {
        let chain = if k % 2 == 0 {
            ur5.clone()
        } else {
            let n = rng.random_range(6..9);
            random_chain(&mut rng, n)
        };
        let q = random_q(&mut rng, chain.dof(), PI);
        let jacobian = jacobian_at(&chain, &q);
        let measures = singularity_measures(&jacobian).unwrap();
        let svd = jacobian.clone().svd(false, false);
        let sigma_1 = svd.singular_values.max();
        // The Gram matrix resolves sigma^2 to ~1e-16 sigma_1^2.
        let sigma_tolerance = 1e-7 * sigma_1;
        assert!(
            (measures.sigma_min - svd.singular_values.min()).abs() < sigma_tolerance,
            "{} vs {}",
            measures.sigma_min,
            svd.singular_values.min()
        );
        let det = (&jacobian * jacobian.transpose())
            .determinant()
            .max(0.0)
            .sqrt();
        assert!((measures.manipulability - det).abs() < 1e-9 * sigma_1.powi(6));
    }
}

#[test]
fn redundant_chains_get_the_minimum_norm_exact_solution() {
    let damping = Damping::default();
    let mut rng = ChaCha8Rng::seed_from_u64(26);
    let mut tested = 0;
    for _ in 0..500 {
        let n = rng.random_range(7..10);
        let chain = random_chain(&mut rng, n);
        let q = random_q(&mut rng, n, PI);
        let jacobian = jacobian_at(&chain, &q);
        let twist = random_twist(&mut rng, 1.0, 1.0);
        let mut qdot = vec![0.0; n];
        let report = damped_least_squares(&jacobian, &twist, &damping, &mut qdot).unwrap();
        if report.lambda > 0.0 {
            continue;
        }
        assert!(relative_residual(&jacobian, &qdot, &twist) <= 1e-9);
        // Minimum norm: qdot lies in the row space of J, i.e. equals its
        // projection J^+ J qdot (pseudo-inverse by SVD, independent of the solver).
        let qdot = DVector::from_column_slice(&qdot);
        let pinv = jacobian.clone().pseudo_inverse(1e-12).unwrap();
        let projected = &pinv * (&jacobian * &qdot);
        assert!((&projected - &qdot).norm() <= 1e-9 * qdot.norm());
        tested += 1;
    }
    assert!(tested > 300, "{tested}");
}

#[test]
fn near_singularities_the_dls_solution_obeys_the_damping_bound() {
    let chain = ur5_unlimited();
    let damping = Damping::default();
    let mut rng = ChaCha8Rng::seed_from_u64(22);
    let mut tightest = 0.0f64;
    for (name, singular) in ur5_singular_configurations(&mut rng) {
        let at = singularity_measures(&jacobian_at(&chain, &singular)).unwrap();
        // Exactly singular up to the Gram matrix's ~1e-8 resolution.
        assert!(at.sigma_min < 1e-7, "{name} {singular:?}: {}", at.sigma_min);
        let mut residuals = Vec::new();
        let mut ratio_to_bound = 0.0f64;
        for offset in [0.0, 1e-6, 1e-4, 1e-3, 1e-2, 3e-2, 0.1] {
            let mut q = singular.clone();
            for value in &mut q {
                *value += offset * rng.random_range(-1.0..1.0);
            }
            let jacobian = jacobian_at(&chain, &q);
            for _ in 0..50 {
                let twist = random_twist(&mut rng, 0.5, 0.5);
                let mut qdot = vec![0.0; 6];
                let report = damped_least_squares(&jacobian, &twist, &damping, &mut qdot).unwrap();
                let sigma = report.measures.sigma_min;
                assert_eq!(report.lambda, damping.lambda(sigma));
                let norm = DVector::from_column_slice(&qdot).norm();
                let bound = damping.gain_bound(sigma) * twist.norm();
                // The bound is exact in exact arithmetic; 1e-9 covers the solve's round-off.
                assert!(
                    norm <= bound * (1.0 + 1e-9),
                    "{name} offset {offset}: {norm} > {bound}"
                );
                assert!(norm <= damping.worst_case_gain() * twist.norm() * (1.0 + 1e-9));
                ratio_to_bound = ratio_to_bound.max(norm / bound);
                if sigma < damping.sigma_threshold() {
                    residuals.push(relative_residual(&jacobian, &qdot, &twist));
                }
            }
        }
        tightest = tightest.max(ratio_to_bound);
        residuals.sort_by(f64::total_cmp);
        println!(
            "{name}: |qdot| reaches {ratio_to_bound:.3} of the bound; relative residual of the \
             {} damped solves: median {:.3e}, worst {:.3e}",
            residuals.len(),
            residuals[residuals.len() / 2],
            residuals[residuals.len() - 1]
        );
    }
    // The bound is sharp: some twist comes close to it (measured 0.99).
    assert!(tightest > 0.9, "{tightest}");
}

#[test]
fn damping_schedule_and_its_bounds() {
    for (eps, lambda_max) in [(0.05, 0.05), (0.05, 0.02), (0.1, 0.3), (0.02, 0.014)] {
        let damping = Damping::new(eps, lambda_max).unwrap();
        assert_eq!(damping.lambda(0.0), lambda_max);
        assert_eq!(damping.lambda(eps), 0.0);
        assert!(damping.lambda(eps * (1.0 - 1e-12)) < 1e-5 * lambda_max); // continuous at eps
                                                                          // worst_case_gain is the supremum of gain_bound over sigma_min.
        let mut sup = 0.0f64;
        let mut previous = damping.lambda(0.0);
        for k in 0..=200_000 {
            let sigma = 2.0 * eps * k as f64 / 200_000.0;
            let lambda = damping.lambda(sigma);
            assert!(lambda <= previous); // non-increasing
            previous = lambda;
            sup = sup.max(damping.gain_bound(sigma));
        }
        let worst = damping.worst_case_gain();
        assert!(
            sup <= worst * (1.0 + 1e-12),
            "{eps} {lambda_max}: {sup} > {worst}"
        );
        assert!(
            sup >= worst * (1.0 - 1e-6),
            "{eps} {lambda_max}: {sup} < {worst}"
        );
    }
    for (eps, lambda_max) in [
        (0.0, 0.1),
        (1e-7, 0.1),
        (f64::NAN, 0.1),
        (0.1, 0.0),
        (0.1, f64::INFINITY),
    ] {
        assert!(matches!(
            Damping::new(eps, lambda_max),
            Err(KinematicsError::BadParameter { .. })
        ));
    }
}

/// What a limit walk saw.
struct WalkCounts {
    position_hits: usize,
    velocity_hits: usize,
    stopped: usize,
    joints_hit: Vec<bool>,
}

/// Walks `chain` (every joint limited to `+-limit`, speed `speed`) for
/// `steps` control periods of random twists held 25 periods each, integrating
/// `q += qdot T` exactly as the solver's horizon assumes, and asserts at every
/// step: direction kept (`qdot = scale * qdot_dls`), speeds within limits, the
/// binding joint landing on its limit (the scale is the largest allowed), and
/// no joint past a limit.
fn limit_walk(chain: &SerialChain, limit: f64, speed: f64, steps: usize, seed: u64) -> WalkCounts {
    const PERIOD: f64 = 0.01;
    let n = chain.dof();
    let damping = Damping::default();
    let mut solver = ResolvedRate::new(chain.clone(), damping, PERIOD).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut q = random_q(&mut rng, n, 0.6 * limit);
    let mut twist = Vector6::zeros();
    let mut counts = WalkCounts {
        position_hits: 0,
        velocity_hits: 0,
        stopped: 0,
        joints_hit: vec![false; n],
    };
    let mut unscaled = vec![0.0; n];
    for step in 0..steps {
        if step % 25 == 0 {
            twist = random_twist(&mut rng, 0.6, 1.5);
        }
        damped_least_squares(&jacobian_at(chain, &q), &twist, &damping, &mut unscaled).unwrap();
        let solution = solver.solve(&q, &twist).unwrap();
        assert!((0.0..=1.0).contains(&solution.scale));
        for (k, (&rate, &free)) in solution.qdot.iter().zip(&unscaled).enumerate() {
            assert_eq!(rate, free * solution.scale);
            assert!(rate.abs() <= speed, "step {step} joint {k}");
        }
        match solution.limited_by {
            LimitedBy::Nothing => assert_eq!(solution.scale, 1.0),
            LimitedBy::Velocity { joint } => {
                counts.velocity_hits += 1;
                // The binding joint is at its speed limit, less the margin.
                assert!(solution.qdot[joint].abs() >= speed * (1.0 - 1e-11));
            }
            LimitedBy::Position { joint } => {
                counts.position_hits += 1;
                counts.joints_hit[joint] = true;
                if solution.scale == 0.0 {
                    counts.stopped += 1;
                }
                // The binding joint lands on its limit, short of it by the
                // 1e-12 relative margin only.
                let landing = q[joint] + solution.qdot[joint] * PERIOD;
                assert!(limit - landing.abs() <= 1e-12 * (limit + q[joint].abs()) + 1e-16);
            }
        }
        for (k, (value, rate)) in q.iter_mut().zip(solution.qdot).enumerate() {
            *value += rate * PERIOD;
            assert!(
                (-limit..=limit).contains(value),
                "step {step}: joint {k} at {value} crossed its limit"
            );
        }
    }
    println!(
        "{steps} steps: {} limited by position ({} at scale 0), {} by velocity, joints hit {:?}",
        counts.position_hits, counts.stopped, counts.velocity_hits, counts.joints_hit
    );
    counts
}

#[test]
fn a_random_walk_hits_the_limits_and_never_crosses_them() {
    let chain = ur5_with_limits([JointLimits::new(-0.5, 0.5, PI); 6]);
    let counts = limit_walk(&chain, 0.5, PI, 10_000, 23);
    // Measured with this seed: 7483 steps limited by position, 648 by velocity.
    // Half of each still proves the limits bind often, on most joints.
    assert!(counts.position_hits >= 3500, "{}", counts.position_hits);
    assert!(counts.velocity_hits >= 250, "{}", counts.velocity_hits);
    assert!(counts.joints_hit.iter().filter(|&&hit| hit).count() >= 4);
}

#[test]
fn mixed_revolute_prismatic_chains_respect_their_limits() {
    let mut rng = ChaCha8Rng::seed_from_u64(27);
    let (mut position_hits, mut velocity_hits, mut prismatic_hits) = (0, 0, 0);
    for seed in 0..6 {
        // +-0.3 rad or m, 1 rad/s or m/s, on random 6- and 7-joint chains.
        let n = 6 + seed as usize % 2;
        let chain = with_limits(&random_chain(&mut rng, n), JointLimits::new(-0.3, 0.3, 1.0));
        let counts = limit_walk(&chain, 0.3, 1.0, 2000, 100 + seed);
        position_hits += counts.position_hits;
        velocity_hits += counts.velocity_hits;
        prismatic_hits += chain
            .joints()
            .iter()
            .zip(&counts.joints_hit)
            .filter(|(joint, &hit)| hit && joint.kind == JointKind::Prismatic)
            .count();
    }
    // Measured: 6604 position-limited and 3857 velocity-limited steps, and
    // prismatic joints among those that hit; about half of each is asserted.
    println!("prismatic joints that hit a limit: {prismatic_hits}");
    assert!(position_hits >= 3300, "{position_hits}");
    assert!(velocity_hits >= 1900, "{velocity_hits}");
    assert!(prismatic_hits >= 1, "no prismatic joint reached a limit");
}

#[test]
fn a_joint_past_its_limit_may_only_move_back() {
    let limits = JointLimits::new(-0.5, 0.5, PI);
    let mut solver =
        ResolvedRate::new(ur5_with_limits([limits; 6]), Damping::default(), 0.01).unwrap();
    let q = [0.1, -0.3, 0.35, -0.2, 0.6, 0.1]; // joint 5 is 0.1 rad past its upper limit
    let mut rng = ChaCha8Rng::seed_from_u64(24);
    let (mut blocked, mut free) = (0, 0);
    for _ in 0..200 {
        let twist = random_twist(&mut rng, 0.1, 0.1);
        let solution = solver.solve(&q, &twist).unwrap();
        // Unscaled, joint 5's rate has the sign of the scaled one (or scale is 0).
        if solution.scale == 0.0 {
            assert_eq!(solution.limited_by, LimitedBy::Position { joint: 4 });
            blocked += 1;
        } else {
            assert!(solution.qdot[4] <= 0.0);
            free += 1;
        }
    }
    assert!(blocked > 20 && free > 20, "{blocked} {free}");
}

#[test]
fn bad_inputs_are_typed_errors() {
    let mut solver = ResolvedRate::new(ur5(), Damping::default(), 0.01).unwrap();
    let err = solver
        .solve(&[0.0; 6], &Vector6::new(0.0, 0.0, 0.0, 0.0, f64::NAN, 0.0))
        .unwrap_err();
    assert!(
        matches!(err, KinematicsError::NonFiniteTwist { component: "wy", value } if value.is_nan()),
        "{err}"
    );
    assert!(err.to_string().contains("wy"));
    assert!(matches!(
        solver.solve(&[0.0; 7], &Vector6::zeros()),
        Err(KinematicsError::WrongJointCount {
            expected: 6,
            got: 7
        })
    ));
    for period in [0.0, -0.01, f64::NAN, f64::INFINITY] {
        assert!(matches!(
            ResolvedRate::new(ur5(), Damping::default(), period),
            Err(KinematicsError::BadParameter { .. })
        ));
    }
}
