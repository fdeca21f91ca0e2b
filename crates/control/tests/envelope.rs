//! The central claim, checked on a CI subset of the envelope matrix (the full
//! matrix: `cargo run --release -p servo-control --example envelope_matrix`,
//! results in `docs/control-envelope.md`): for the robust law in the continuous-time
//! ideal loop, V(t) <= V(0) exp(-lambda_0 t) (1 + 1e-6) at every step, the error
//! envelope with the corrected exponent lambda_0 t / 2 holds, and the true error
//! reaches 1e-6 m and 1e-6 rad within 600 s; also with t_off = 5 cm and rho'.

#[path = "../examples/common/mod.rs"]
mod common;

use common::{run_envelope, EnvelopeCase, StartSampler};
use nalgebra::Vector3;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

fn cases(angles: &[f64], axes: u64, poses: u64, t_off: Vector3<f64>) -> Vec<EnvelopeCase> {
    let mut out = Vec::new();
    for &angle in angles {
        for a in 0..axes {
            let axis = common::random_unit(&mut ChaCha8Rng::seed_from_u64(1000 + a));
            for p in 0..poses {
                let start = StartSampler::default().sample(
                    &mut ChaCha8Rng::seed_from_u64(7000 + p),
                    &common::plate(false),
                );
                out.push(EnvelopeCase {
                    angle_deg: angle,
                    axis,
                    start_camera: start,
                    t_off,
                });
            }
        }
    }
    out
}

fn check(cases: &[EnvelopeCase]) {
    for (k, case) in cases.iter().enumerate() {
        // The halving check on the first pose of every axis (the step rule is the same
        // for all poses); it costs two more runs.
        let halving = k % 3 == 0;
        let o = run_envelope(case, halving).unwrap_or_else(|e| panic!("{case:?}: {e}"));
        // 1e-6: the allowance for the integration of a continuous-time claim.
        assert!(
            o.worst_v_ratio <= 1.0 + 1e-6,
            "V above its envelope: {o:?} {case:?}"
        );
        assert!(
            o.worst_z_ratio <= 1.0 + 1e-6,
            "||z|| above its envelope: {o:?} {case:?}"
        );
        assert!(
            o.converged_at_s.is_some(),
            "1e-6 not reached in 600 s: {o:?} {case:?}"
        );
        assert!(
            o.worst_step_use <= 1.0,
            "step too coarse for the state: {o:?}"
        );
        if let Some(rel) = o.halving_rel {
            assert!(
                rel < 1e-6,
                "halving the step changes V by {rel:e}: {case:?}"
            );
        }
    }
}

#[test]
fn envelope_holds_on_the_ci_subset() {
    check(&cases(
        &[0.0, 30.0, 60.0, 80.0, 85.0],
        3,
        3,
        Vector3::zeros(),
    ));
}

#[test]
fn envelope_holds_with_a_5_cm_camera_offset_and_rho_prime() {
    check(&cases(
        &[0.0, 60.0, 85.0],
        1,
        3,
        Vector3::new(0.6, -0.8, 0.0) * 0.05,
    ));
}
