//! Forward kinematics against an independent DH product, and the Jacobian
//! against central finite differences of forward kinematics.

mod common;

use common::*;
use nalgebra::{Matrix6xX, Translation3, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use servo_geometry::{log_rotation, rotation_angle_between};
use servo_kinematics::{KinematicsError, SerialChain};
use std::f64::consts::PI;

#[test]
fn ur5_fk_matches_the_closed_form_dh_product() {
    let chain = ur5();
    let mut rng = ChaCha8Rng::seed_from_u64(10);
    let mut frames = Vec::new();
    let (mut worst_p, mut worst_r) = (0.0f64, 0.0f64);
    for _ in 0..2000 {
        let q = random_q(&mut rng, 6, 2.0 * PI);
        let reference = ur5_dh_frames(&q);
        let tip = chain.tip_pose(&q).unwrap();
        chain.link_frames(&q, &mut frames).unwrap();
        assert_eq!(frames.len(), 7);
        assert_eq!(frames[6], tip);
        // Each joint frame, carried by its row's (a, alpha), is DH frame i.
        for i in 0..6 {
            let dh_frame = frames[i]
                * Translation3::new(UR5_A[i], 0.0, 0.0)
                * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), UR5_ALPHA[i]);
            let frame = if i == 5 { tip } else { dh_frame };
            let p = (frame.translation.vector - translation_of(&reference[i])).norm();
            let r = rotation_angle_between(
                &frame.rotation.to_rotation_matrix(),
                &rotation_of(&reference[i]),
            );
            worst_p = worst_p.max(p);
            worst_r = worst_r.max(r);
        }
    }
    // Six products of ~1 m entries in f64: a few 1e-16 of round-off per step.
    println!("FK vs DH: worst position {worst_p:e} m, worst rotation {worst_r:e} rad");
    assert!(worst_p < 1e-12, "{worst_p:e}");
    assert!(worst_r < 1e-12, "{worst_r:e}");
}

/// `J` column by column against `(f(q + h e_i) - f(q - h e_i)) / 2h`, the
/// angular part through the log map of `R(q + h e_i) R(q - h e_i)^T`.
///
/// Step: the central difference errs by `h^2/6 |f'''|` (truncation; `|f'''|` is
/// at most the chain's reach, ~1 m, per unit q^3) plus `~eps |f| / h` (round-off).
/// h = 1e-5 gives ~2e-11 + ~1e-11; the bound 1e-9 leaves a factor 30 for the
/// odd worst case and is still 100 times tighter than the 1e-7.
fn worst_fd_error(chain: &SerialChain, q: &[f64], point: &Vector3<f64>) -> f64 {
    const H: f64 = 1e-5;
    let mut jacobian = Matrix6xX::zeros(0);
    let tip = chain.jacobian(q, point, &mut jacobian).unwrap();
    assert_eq!(tip, chain.tip_pose(q).unwrap());
    let mut worst = 0.0f64;
    for i in 0..chain.dof() {
        let (mut plus, mut minus) = (q.to_vec(), q.to_vec());
        plus[i] += H;
        minus[i] -= H;
        let (tp, tm) = (
            chain.tip_pose(&plus).unwrap(),
            chain.tip_pose(&minus).unwrap(),
        );
        let v = ((tp * nalgebra::Point3::from(*point)) - (tm * nalgebra::Point3::from(*point)))
            / (2.0 * H);
        let w =
            log_rotation(&(tp.rotation * tm.rotation.inverse()).to_rotation_matrix()) / (2.0 * H);
        let column = jacobian.column(i);
        worst = worst
            .max((column.fixed_rows::<3>(0) - v).amax())
            .max((column.fixed_rows::<3>(3) - w).amax());
    }
    worst
}

#[test]
fn ur5_jacobian_matches_finite_differences() {
    let chain = ur5();
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let mut worst = 0.0f64;
    for k in 0..1500 {
        let q = random_q(&mut rng, 6, 2.0 * PI);
        // The tip origin for half the samples, a tool point for the others.
        let point = if k % 2 == 0 {
            Vector3::zeros()
        } else {
            random_unit(&mut rng) * rng.random_range(0.0..0.3)
        };
        worst = worst.max(worst_fd_error(&chain, &q, &point));
    }
    println!("UR5 Jacobian vs central differences: worst {worst:e}");
    assert!(worst < 1e-9, "{worst:e}");
}

#[test]
fn random_mixed_chains_jacobian_matches_finite_differences() {
    let mut rng = ChaCha8Rng::seed_from_u64(12);
    let mut worst = 0.0f64;
    for _ in 0..1000 {
        let n = rng.random_range(1..9);
        let chain = random_chain(&mut rng, n);
        let q = random_q(&mut rng, n, PI);
        let point = random_unit(&mut rng) * rng.random_range(0.0..0.3);
        worst = worst.max(worst_fd_error(&chain, &q, &point));
    }
    // Reach up to ~3.6 m with prismatic travel of up to pi m: |f'''| is a few m,
    // so the same analysis gives ~1e-10.
    println!("random chains Jacobian vs central differences: worst {worst:e}");
    assert!(worst < 1e-9, "{worst:e}");
}

#[test]
fn runtime_inputs_are_checked() {
    let chain = ur5();
    assert_eq!(
        chain.tip_pose(&[0.0; 5]),
        Err(KinematicsError::WrongJointCount {
            expected: 6,
            got: 5
        })
    );
    let err = chain
        .tip_pose(&[0.0, 0.0, f64::NAN, 0.0, 0.0, 0.0])
        .unwrap_err();
    assert!(err.to_string().contains("joint_3"), "{err}");
    let mut jacobian = Matrix6xX::zeros(6);
    assert!(matches!(
        chain.jacobian(
            &[0.0; 6],
            &Vector3::new(0.0, f64::INFINITY, 0.0),
            &mut jacobian
        ),
        Err(KinematicsError::NonFinite { .. })
    ));
}

#[test]
fn random_dh_tables_match_the_closed_form_product() {
    use servo_kinematics::dh::{chain_from_dh, DhRow};
    use servo_kinematics::{JointKind, JointLimits};
    let mut rng = ChaCha8Rng::seed_from_u64(13);
    let mut worst = (0.0f64, 0.0f64);
    for _ in 0..300 {
        let n = rng.random_range(1..9);
        let rows: Vec<DhRow> = (0..n)
            .map(|i| DhRow {
                name: format!("j{i}"),
                kind: if rng.random_range(0..3) == 0 {
                    JointKind::Prismatic
                } else {
                    JointKind::Revolute
                },
                a: rng.random_range(-0.5..0.5),
                alpha: rng.random_range(-PI..PI),
                d: rng.random_range(-0.5..0.5),
                theta: rng.random_range(-PI..PI),
                limits: JointLimits::UNLIMITED,
            })
            .collect();
        let chain = chain_from_dh(&rows).unwrap();
        for _ in 0..10 {
            let q = random_q(&mut rng, n, PI);
            let mut reference = nalgebra::Matrix4::identity();
            for (row, &qi) in rows.iter().zip(&q) {
                reference *= match row.kind {
                    JointKind::Revolute => dh_matrix(row.a, row.alpha, row.d, row.theta + qi),
                    JointKind::Prismatic => dh_matrix(row.a, row.alpha, row.d + qi, row.theta),
                };
            }
            let tip = chain.tip_pose(&q).unwrap();
            worst.0 = worst
                .0
                .max((tip.translation.vector - translation_of(&reference)).norm());
            worst.1 = worst.1.max(rotation_angle_between(
                &tip.rotation.to_rotation_matrix(),
                &rotation_of(&reference),
            ));
        }
    }
    // Up to 8 products with prismatic travel of up to pi m: still round-off only.
    assert!(worst.0 < 1e-12 && worst.1 < 1e-12, "{worst:?}");
}

#[test]
fn the_jacobian_rate_matches_central_differences_along_the_motion() {
    // Jdot = (J(q + h qdot) - J(q - h qdot)) / 2h + O(h^2 |J'''| |qdot|^3):
    // with up to 8 joints, 3.6 m of reach and |qdot| up to 2 the truncation at
    // h = 1e-5 measures 3.9e-9 at worst (round-off is ~1e-16 / h = 1e-11); a
    // wrong term is off by O(|qdot|^2 reach), far above the bound.
    const H: f64 = 1e-5;
    let mut rng = ChaCha8Rng::seed_from_u64(13);
    let mut worst = 0.0f64;
    let (mut plus, mut minus, mut rate) = (
        Matrix6xX::zeros(0),
        Matrix6xX::zeros(0),
        Matrix6xX::zeros(0),
    );
    for _ in 0..500 {
        let n = rng.random_range(1..9);
        let chain = random_chain(&mut rng, n);
        let q = random_q(&mut rng, n, PI);
        let qdot = random_q(&mut rng, n, 2.0);
        chain.jacobian_rate(&q, &qdot, &mut rate).unwrap();
        let step = |sign: f64| -> Vec<f64> {
            q.iter().zip(&qdot).map(|(p, v)| p + sign * H * v).collect()
        };
        chain
            .jacobian(&step(1.0), &Vector3::zeros(), &mut plus)
            .unwrap();
        chain
            .jacobian(&step(-1.0), &Vector3::zeros(), &mut minus)
            .unwrap();
        let difference = (&plus - &minus) / (2.0 * H);
        worst = worst.max((difference - &rate).amax());
    }
    println!("random chains Jdot vs central differences: worst {worst:e}");
    assert!(worst < 2e-8, "{worst:e}");
}

#[test]
fn the_jacobian_rate_checks_its_velocities() {
    let chain = ur5();
    let mut rate = Matrix6xX::zeros(6);
    assert_eq!(
        chain.jacobian_rate(&[0.0; 6], &[0.0; 5], &mut rate),
        Err(KinematicsError::WrongJointCount {
            expected: 6,
            got: 5
        })
    );
    assert!(matches!(
        chain.jacobian_rate(&[0.0; 6], &[0.0, f64::NAN, 0.0, 0.0, 0.0, 0.0], &mut rate),
        Err(KinematicsError::NonFinite { .. })
    ));
}
