//! Pose IK on the shipped arm from one fixed far seed: the restarts reach
//! random reachable poses that a single descent from the seed misses.

use std::f64::consts::PI;
use std::path::PathBuf;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use servo_geometry::rotation_angle_between;
use servo_kinematics::{PoseIk, PoseIkConfig};
use servo_robot::{LoadOptions, Robot};

/// Fraction of 2000 random reachable poses (joints uniform within the limits,
/// 0.05 rad inside them) reached to 1e-9 m and 1e-9 rad from `seed`.
fn success(config: PoseIkConfig, seed: &[f64]) -> f64 {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../urdf/servo_arm.urdf");
    let robot = Robot::from_urdf_file(path, &LoadOptions::default()).unwrap();
    let chain = robot.chain(None, None).unwrap().chain;
    let mut solver = PoseIk::new(chain.clone(), config).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(50);
    let poses = 2000;
    let mut reached = 0;
    for _ in 0..poses {
        let q: Vec<f64> = chain
            .joints()
            .iter()
            .map(|j| {
                rng.random_range(j.limits.lower.max(-PI) + 0.05..j.limits.upper.min(PI) - 0.05)
            })
            .collect();
        let target = chain.tip_pose(&q).unwrap();
        if let Ok(solution) = solver.solve(&target, seed) {
            let tip = chain.tip_pose(&solution.q).unwrap();
            assert!((tip.translation.vector - target.translation.vector).norm() <= 1e-9);
            assert!(
                rotation_angle_between(
                    &tip.rotation.to_rotation_matrix(),
                    &target.rotation.to_rotation_matrix()
                ) <= 1e-9
            );
            reached += 1;
        }
    }
    reached as f64 / poses as f64
}

#[test]
fn the_shipped_arm_reaches_random_reachable_poses_from_one_far_seed() {
    // The default scenario's ik_seed_rad.
    let seed = [0.0, -1.5708, 1.5708, -1.5708, -1.5708, 0.0];
    let rate = success(PoseIkConfig::default(), &seed);
    let alone = success(
        PoseIkConfig {
            restarts: 0,
            ..PoseIkConfig::default()
        },
        &seed,
    );
    println!(
        "servo_arm: {:.2}% of 2000 poses reached from one far seed ({:.2}% without restarts)",
        rate * 100.0,
        alone * 100.0
    );
    assert!(rate >= 0.995, "{rate}");
}
