//! Pose IK: reaches reachable poses to 1e-9 from a nearby seed, reports
//! unreachable ones with how close it got.

mod common;

use common::*;
use nalgebra::{Isometry3, Matrix6xX, Translation3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use servo_geometry::rotation_angle_between;
use servo_kinematics::{
    singularity_measures, Damping, JointLimits, KinematicsError, PoseIk, PoseIkConfig, PoseIkError,
    SerialChain,
};
use std::f64::consts::PI;

fn sigma_min_at(chain: &SerialChain, q: &[f64]) -> f64 {
    let mut jacobian = Matrix6xX::zeros(6);
    chain.jacobian(q, &Vector3::zeros(), &mut jacobian).unwrap();
    singularity_measures(&jacobian).unwrap().sigma_min
}

/// Distance of the independent DH model's flange from a target pose.
fn dh_errors(q: &[f64], target: &Isometry3<f64>) -> (f64, f64) {
    let flange = ur5_dh_frames(q)[5];
    (
        (translation_of(&flange) - target.translation.vector).norm(),
        rotation_angle_between(&rotation_of(&flange), &target.rotation.to_rotation_matrix()),
    )
}

#[test]
fn reaches_random_reachable_poses_from_a_nearby_seed() {
    let chain = ur5();
    let config = PoseIkConfig::default();
    let mut solver = PoseIk::new(chain.clone(), config).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(30);
    let (mut near_singular, mut iterations) = (0, Vec::new());
    for _ in 0..1000 {
        let q_true: Vec<f64> = chain
            .joints()
            .iter()
            .map(|j| rng.random_range(j.limits.lower + 0.2..j.limits.upper - 0.2))
            .collect();
        let seed: Vec<f64> = q_true
            .iter()
            .map(|q| q + rng.random_range(-0.2..0.2))
            .collect();
        let target = chain.tip_pose(&q_true).unwrap();
        if sigma_min_at(&chain, &q_true) < config.damping.sigma_threshold() {
            near_singular += 1;
        }
        match solver.solve(&target, &seed) {
            Ok(solution) => {
                assert!(solution.position_error_m <= 1e-9 && solution.angle_error_rad <= 1e-9);
                for (value, joint) in solution.q.iter().zip(chain.joints()) {
                    assert!(joint.limits.contains(*value));
                }
                // The independent DH model agrees to its 1e-12 FK accuracy.
                let (p, r) = dh_errors(&solution.q, &target);
                assert!(p <= 1e-9 + 1e-12 && r <= 1e-9 + 1e-12, "{p:e} {r:e}");
                iterations.push(solution.iterations);
            }
            Err(err) => panic!("reachable target not reached from {seed:?}: {err}"),
        }
    }
    iterations.sort_unstable();
    // Near-singular targets (sigma_min below the damping threshold) converge too,
    // thanks to the damping fade; they take the most iterations.
    println!(
        "pose IK: 1000/1000 reached, {near_singular} of them near-singular; iterations median {}, \
         worst {}",
        iterations[iterations.len() / 2],
        iterations[iterations.len() - 1]
    );
    assert!(
        near_singular > 20,
        "the sample must include near-singular targets"
    );
}

#[test]
fn reports_unreachable_targets_with_the_closest_pose() {
    let chain = ur5();
    let mut solver = PoseIk::new(chain.clone(), PoseIkConfig::default()).unwrap();
    // The UR5's reach: |a2| + |a3| plus the wrist offsets, under 1.1 m from the shoulder.
    let target = Isometry3::from_parts(
        Translation3::new(1.5, 0.8, 0.6),
        nalgebra::UnitQuaternion::identity(),
    );
    let err = solver
        .solve(&target, &[0.0, -1.0, 1.0, -1.0, 1.0, 0.0])
        .unwrap_err();
    let PoseIkError::Unreachable {
        closest_q,
        position_error_m,
        angle_error_rad,
        iterations,
        restarts,
        ..
    } = &err
    else {
        panic!("{err}");
    };
    assert_eq!((*iterations, *restarts), (200, 32));
    let shoulder = Vector3::new(0.0, 0.0, UR5_D[0]);
    let reach = -UR5_A[1] - UR5_A[2] + UR5_D[3] + UR5_D[4] + UR5_D[5];
    assert!(*position_error_m >= (target.translation.vector - shoulder).norm() - reach);
    let closest = chain.tip_pose(closest_q).unwrap();
    assert_eq!(
        *position_error_m,
        (closest.translation.vector - target.translation.vector).norm()
    );
    assert_eq!(
        *angle_error_rad,
        rotation_angle_between(
            &closest.rotation.to_rotation_matrix(),
            &target.rotation.to_rotation_matrix()
        )
    );
    println!("unreachable: {err}");
    assert!(err.to_string().contains("not reached"));
}

#[test]
fn limits_can_make_a_pose_unreachable() {
    // The pose of q1 = 2 rad cannot be reached with every joint in +-0.5 rad:
    // the others cannot swing the arm's plane that far round the base axis.
    let limited = ur5_with_limits([JointLimits::new(-0.5, 0.5, PI); 6]);
    let target = ur5_unlimited()
        .tip_pose(&[2.0, -0.3, 0.4, -0.2, 0.3, 0.1])
        .unwrap();
    let mut solver = PoseIk::new(limited.clone(), PoseIkConfig::default()).unwrap();
    match solver.solve(&target, &[0.0, -0.3, 0.4, -0.2, 0.3, 0.1]) {
        Err(PoseIkError::Unreachable {
            closest_q,
            position_error_m,
            ..
        }) => {
            for (value, joint) in closest_q.iter().zip(limited.joints()) {
                assert!(joint.limits.contains(*value));
            }
            assert!(position_error_m > 0.1, "{position_error_m}");
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn bad_inputs_are_typed_errors() {
    let chain = ur5_with_limits([JointLimits::new(-0.5, 0.5, PI); 6]);
    let mut solver = PoseIk::new(chain, PoseIkConfig::default()).unwrap();
    let err = solver
        .solve(&Isometry3::identity(), &[0.0, 0.0, 0.0, 0.7, 0.0, 0.0])
        .unwrap_err();
    assert!(
        matches!(&err, PoseIkError::SeedOutsideLimits { joint, .. } if joint == "joint_4"),
        "{err}"
    );
    let mut target = Isometry3::identity();
    target.translation.vector.y = f64::NAN;
    assert!(matches!(
        solver.solve(&target, &[0.0; 6]),
        Err(PoseIkError::Input(KinematicsError::NonFinite { .. }))
    ));
    assert!(matches!(
        solver.solve(&Isometry3::identity(), &[0.0; 3]),
        Err(PoseIkError::Input(KinematicsError::WrongJointCount { .. }))
    ));
    for config in [
        PoseIkConfig {
            position_tolerance_m: 0.0,
            ..PoseIkConfig::default()
        },
        PoseIkConfig {
            angle_tolerance_rad: f64::NAN,
            ..PoseIkConfig::default()
        },
        PoseIkConfig {
            max_step: -1.0,
            ..PoseIkConfig::default()
        },
        PoseIkConfig {
            max_iterations: 0,
            ..PoseIkConfig::default()
        },
    ] {
        assert!(matches!(
            PoseIk::new(ur5(), config),
            Err(KinematicsError::BadParameter { .. })
        ));
    }
    let _ = Damping::default();
}

#[test]
fn reaches_targets_at_the_singularities() {
    let chain = ur5();
    let mut solver = PoseIk::new(chain.clone(), PoseIkConfig::default()).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(31);
    let mut iterations = Vec::new();
    let targets: Vec<_> = (0..20)
        .flat_map(|_| ur5_singular_configurations(&mut rng))
        .collect();
    for (family, q_true) in targets {
        assert!(sigma_min_at(&chain, &q_true) < 1e-7);
        let seed: Vec<f64> = q_true
            .iter()
            .zip(chain.joints())
            .map(|(q, j)| (q + rng.random_range(-0.05..0.05)).clamp(j.limits.lower, j.limits.upper))
            .collect();
        let target = chain.tip_pose(&q_true).unwrap();
        match solver.solve(&target, &seed) {
            Ok(solution) => iterations.push(solution.iterations),
            Err(err) => panic!("{family} target from {seed:?}: {err}"),
        }
    }
    iterations.sort_unstable();
    println!(
        "singular targets: median {} iterations, worst {}",
        iterations[iterations.len() / 2],
        iterations[iterations.len() - 1]
    );
}

/// Fraction of 2000 random reachable poses reached from `seed`; every
/// solution the solver returns must be a real one.
fn far_seed_success(chain: &SerialChain, seed: &[f64], config: PoseIkConfig) -> f64 {
    let rate = PoseIk::new(chain.clone(), config)
        .unwrap()
        .reach_rate(seed, 2000, 40)
        .unwrap();
    assert_eq!(rate.false_solutions, 0, "{rate:?}");
    rate.fraction()
}

#[test]
fn reaches_random_reachable_poses_from_one_far_seed() {
    // The seed is far from most targets: a single descent from it fails often
    // (see the count printed for restarts = 0); the restarts reach them.
    let chain = ur5();
    // The default scenario's ik_seed_rad, as its file writes it.
    #[allow(clippy::approx_constant)]
    let seed = [0.0, -1.5708, 1.5708, -1.5708, -1.5708, 0.0];
    let rate = far_seed_success(&chain, &seed, PoseIkConfig::default());
    let alone = far_seed_success(
        &chain,
        &seed,
        PoseIkConfig {
            restarts: 0,
            ..PoseIkConfig::default()
        },
    );
    println!(
        "UR5: {:.2}% of 2000 poses reached from one far seed ({:.2}% without restarts)",
        rate * 100.0,
        alone * 100.0
    );
    assert!(rate >= 0.995, "{rate}");
}

#[test]
fn a_converging_seed_keeps_its_own_solution_and_otherwise_the_nearest_wins() {
    let chain = ur5();
    let q_true = [0.3, -1.2, 1.4, -0.9, 0.8, 0.2];
    let target = chain.tip_pose(&q_true).unwrap();
    let no_restarts = PoseIkConfig {
        restarts: 0,
        ..PoseIkConfig::default()
    };
    let near = [0.35, -1.15, 1.35, -0.95, 0.85, 0.25];
    let alone = PoseIk::new(chain.clone(), no_restarts)
        .unwrap()
        .solve(&target, &near)
        .unwrap();
    let with = PoseIk::new(chain.clone(), PoseIkConfig::default())
        .unwrap()
        .solve(&target, &near)
        .unwrap();
    assert_eq!(with, alone);
    assert_eq!(with.attempt, 0);
    // A target the far seed alone does not reach (the first of a seeded
    // draw): more restarts (the same starts, and more) never give a solution
    // farther from the seed.
    let far = [-2.5, -0.2, -2.0, 2.0, -2.5, 2.5];
    let mut rng = ChaCha8Rng::seed_from_u64(41);
    let target = std::iter::repeat_with(|| {
        let q: Vec<f64> = (0..6).map(|_| rng.random_range(-3.0..3.0)).collect();
        chain.tip_pose(&q).unwrap()
    })
    .find(|target| {
        PoseIk::new(chain.clone(), no_restarts)
            .unwrap()
            .solve(target, &far)
            .is_err()
    })
    .unwrap();
    let distance = |q: &[f64]| {
        q.iter()
            .zip(&far)
            .map(|(a, b)| (a - b).powi(2))
            .sum::<f64>()
            .sqrt()
    };
    let mut previous = f64::INFINITY;
    let mut improved = 0;
    for restarts in [1, 2, 4, 8, 16, 32, 64] {
        let config = PoseIkConfig {
            restarts,
            ..PoseIkConfig::default()
        };
        if let Ok(solution) = PoseIk::new(chain.clone(), config)
            .unwrap()
            .solve(&target, &far)
        {
            assert!(solution.attempt >= 1 && solution.attempt <= restarts);
            let d = distance(&solution.q);
            assert!(d <= previous, "{restarts} restarts: {d} > {previous}");
            improved += usize::from(d < previous);
            previous = d;
        }
    }
    assert!(
        improved >= 2,
        "the nearest solution never changed: the test proves nothing"
    );
}
