//! Shared test fixtures: the UR5-class arm from its public DH table, an
//! independent closed-form DH product, random chains and configurations.
#![allow(dead_code)] // each test binary uses a different subset

use nalgebra::{Isometry3, Matrix4, Rotation3, Translation3, UnitQuaternion, Vector3};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
pub use servo_geometry::sampling::random_unit;
use servo_kinematics::dh::{chain_from_dh, DhRow};
use servo_kinematics::{Joint, JointKind, JointLimits, SerialChain};
use std::f64::consts::{FRAC_PI_2, PI, TAU};

/// UR5 DH parameters (Universal Robots' published table), standard convention.
pub const UR5_A: [f64; 6] = [0.0, -0.425, -0.39225, 0.0, 0.0, 0.0];
pub const UR5_D: [f64; 6] = [0.089159, 0.0, 0.0, 0.10915, 0.09465, 0.0823];
pub const UR5_ALPHA: [f64; 6] = [FRAC_PI_2, 0.0, 0.0, FRAC_PI_2, -FRAC_PI_2, 0.0];

/// The shipped arm's limits (issue 3): +-2 pi, the elbow +-pi, 3.14 rad/s,
/// 150 N m for the first three joints and 28 N m for the wrist.
pub fn ur5_limits() -> [JointLimits; 6] {
    std::array::from_fn(|i| {
        let range = if i == 2 { PI } else { TAU };
        JointLimits {
            lower: -range,
            upper: range,
            velocity: PI, // "about 3.14 rad/s"
            effort: Some(if i < 3 { 150.0 } else { 28.0 }),
        }
    })
}

pub fn ur5_with_limits(limits: [JointLimits; 6]) -> SerialChain {
    let rows: Vec<DhRow> = (0..6)
        .map(|i| DhRow {
            name: format!("joint_{}", i + 1),
            kind: JointKind::Revolute,
            a: UR5_A[i],
            alpha: UR5_ALPHA[i],
            d: UR5_D[i],
            theta: 0.0,
            limits: limits[i],
        })
        .collect();
    chain_from_dh(&rows).expect("the UR5 table is valid")
}

/// The UR5-class arm with the shipped arm's limits.
pub fn ur5() -> SerialChain {
    ur5_with_limits(ur5_limits())
}

/// The UR5-class arm with no limits at all (the pure kinematics).
pub fn ur5_unlimited() -> SerialChain {
    ur5_with_limits([JointLimits::UNLIMITED; 6])
}

/// One standard DH transform, written out element by element.
pub fn dh_matrix(a: f64, alpha: f64, d: f64, theta: f64) -> Matrix4<f64> {
    let (st, ct) = theta.sin_cos();
    let (sa, ca) = alpha.sin_cos();
    Matrix4::new(
        ct,
        -st * ca,
        st * sa,
        a * ct, //
        st,
        ct * ca,
        -ct * sa,
        a * st, //
        0.0,
        sa,
        ca,
        d, //
        0.0,
        0.0,
        0.0,
        1.0,
    )
}

/// The DH frames 1..=6 of the UR5 at `q`: the independent reference.
pub fn ur5_dh_frames(q: &[f64]) -> [Matrix4<f64>; 6] {
    let mut t = Matrix4::identity();
    std::array::from_fn(|i| {
        t *= dh_matrix(UR5_A[i], UR5_ALPHA[i], UR5_D[i], q[i]);
        t
    })
}

pub fn rotation_of(m: &Matrix4<f64>) -> Rotation3<f64> {
    Rotation3::from_matrix_unchecked(m.fixed_view::<3, 3>(0, 0).into_owned())
}

pub fn translation_of(m: &Matrix4<f64>) -> Vector3<f64> {
    m.fixed_view::<3, 1>(0, 3).into_owned()
}

pub fn random_q(rng: &mut ChaCha8Rng, n: usize, range: f64) -> Vec<f64> {
    (0..n).map(|_| rng.random_range(-range..range)).collect()
}

pub fn random_isometry(rng: &mut ChaCha8Rng, reach: f64) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::from(random_unit(rng) * rng.random_range(0.0..reach)),
        UnitQuaternion::from_scaled_axis(random_unit(rng) * rng.random_range(0.0..PI)),
    )
}

/// A random chain of `n` joints, revolute or prismatic, with random origins
/// and axes and no limits: exercises what the DH form cannot (off-z axes,
/// prismatic joints, general origins).
pub fn random_chain(rng: &mut ChaCha8Rng, n: usize) -> SerialChain {
    let joints = (0..n)
        .map(|i| {
            let kind = if rng.random_range(0..4) == 0 {
                JointKind::Prismatic
            } else {
                JointKind::Revolute
            };
            Joint::new(
                format!("j{i}"),
                kind,
                random_isometry(rng, 0.4),
                random_unit(rng) * rng.random_range(0.5..2.0),
                JointLimits::UNLIMITED,
            )
            .unwrap()
        })
        .collect();
    SerialChain::new(joints, random_isometry(rng, 0.2)).unwrap()
}

/// `chain` with every joint's limits replaced by `limits`.
pub fn with_limits(chain: &SerialChain, limits: JointLimits) -> SerialChain {
    let joints = chain
        .joints()
        .iter()
        .map(|joint| Joint {
            limits,
            ..joint.clone()
        })
        .collect();
    SerialChain::new(joints, *chain.tip()).unwrap()
}

/// Five random configurations in each of the UR5's three singularity families.
pub fn ur5_singular_configurations(rng: &mut ChaCha8Rng) -> Vec<(&'static str, Vec<f64>)> {
    let mut configurations = Vec::new();
    for _ in 0..5 {
        let mut q = random_q(rng, 6, PI);
        q[4] = 0.0; // axes 4 and 6 aligned
        configurations.push(("wrist", q));
        let mut q = random_q(rng, 6, PI);
        q[2] = 0.0; // upper arm and forearm aligned
        configurations.push(("elbow", q));
        // The wrist centre on the shoulder axis: a2 c2 + a3 c23 + d5 s234 = 0,
        // solved for q2 by bisection with q3, q4 fixed.
        let mut q = random_q(rng, 6, PI);
        q[2] = rng.random_range(0.5..2.0);
        let f = |q2: f64, q: &[f64]| {
            UR5_A[1] * q2.cos() + UR5_A[2] * (q2 + q[2]).cos() + UR5_D[4] * (q2 + q[2] + q[3]).sin()
        };
        let (mut lo, mut hi) = (-PI, PI);
        let mut samples = (0..64).map(|k| -PI + 2.0 * PI * k as f64 / 63.0);
        let mut previous = samples.next().unwrap();
        for next in samples {
            if f(previous, &q).signum() != f(next, &q).signum() {
                (lo, hi) = (previous, next);
                break;
            }
            previous = next;
        }
        for _ in 0..200 {
            let mid = 0.5 * (lo + hi);
            if f(lo, &q).signum() == f(mid, &q).signum() {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        q[1] = 0.5 * (lo + hi);
        configurations.push(("shoulder", q));
    }
    configurations
}
