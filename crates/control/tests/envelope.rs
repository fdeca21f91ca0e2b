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

/// DESIGN.md, the (48)/(62) note: the printed exponent lambda_0 t is violated outright
/// with R_off = I, while the corrected lambda_0 t / 2 holds. With a large k_n1 and
/// k_v = k_w, lambda_0 = min(k_w - 1/(4 k_n1), k_v) / lambda_4 ~ 2 k_w (lambda_4 = 1/2),
/// but e_w decays exactly as exp(-k_w t) ((28) with (56)), so ||z|| >= ||e_w|| outlives
/// the printed envelope.
#[test]
fn printed_envelope_exponent_fails_and_the_corrected_one_holds() {
    use servo_control::ideal_loop::{IdealLoop, Perception, Timing};
    use servo_control::{Evaluator, ReferenceFeature, Robust25D, RobustConfig, RobustGains};
    let gains = RobustGains {
        k_v: 0.5,
        k_w: 0.5,
        k_n1: 1000.0,
    };
    let bounds = common::scene_bounds(0.1);
    let law = Robust25D::new(RobustConfig {
        gains,
        bounds,
        sampled: None,
        reference: ReferenceFeature::default(),
    })
    .unwrap();
    let start =
        StartSampler::default().sample(&mut ChaCha8Rng::seed_from_u64(7000), &common::plate(false));
    let scene = common::scene(&start, nalgebra::Isometry3::identity(), false, false);
    // Translational loop gain ~ (1.5 + 1000 * 0.25 * 0.36) / 0.5 = 183 1/s: h g = 0.018.
    let mut ideal = IdealLoop::new(
        scene,
        Timing::Continuous { step_s: 1e-4 },
        Perception::Exact,
        law,
    )
    .unwrap();
    let mut evaluator = Evaluator::for_robust_law(&gains, &bounds, &ideal.truth());
    let envelope = *evaluator.envelope().unwrap();
    let first = evaluator.observe(0.0, &ideal.truth());
    let mut printed_violated = false;
    while ideal.time_s() < 10.0 {
        ideal.step().unwrap();
        let e = evaluator.observe(ideal.time_s(), &ideal.truth());
        assert!(
            e.z_norm <= e.z_envelope.unwrap() * (1.0 + 1e-6),
            "corrected envelope violated at {}",
            e.time_s
        );
        let printed = (envelope.lambda_4 / envelope.lambda_3).sqrt()
            * first.z_norm
            * (-envelope.lambda_0 * e.time_s).exp();
        printed_violated |= e.z_norm > printed;
    }
    assert!(
        printed_violated,
        "the printed exponent of (48)/(62) was expected to fail"
    );
}

/// The evaluator never decides whether a run may start: with a premise of the law
/// violated by the true scene it names that premise, gives no envelope, and is built
/// all the same (before, `for_robust_law` failed and quoted the true mount angle).
#[test]
fn the_evaluator_names_the_violated_premise_and_gives_no_envelope() {
    use servo_control::{Assumptions, Envelope, Evaluator, RobustGains, Truth};
    let gains = RobustGains {
        k_v: 0.5,
        k_w: 0.5,
        k_n1: 10.0,
    };
    let start =
        StartSampler::default().sample(&mut ChaCha8Rng::seed_from_u64(7001), &common::plate(false));
    let truth = |angle_deg: f64, t_off: Vector3<f64>| {
        let mount = common::mount(angle_deg.to_radians(), &Vector3::x(), t_off);
        Truth::from_poses(
            &start,
            &common::desired_camera(),
            &common::plate(false)[0].position,
            &mount,
        )
    };
    let bounds = common::scene_bounds(30f64.to_radians());
    let all = Assumptions {
        mount_angle_within_bound: true,
        z_max_covers_z1_star: true,
        offset_within_bound: true,
    };
    let cases = [
        (truth(20.0, Vector3::zeros()), bounds, all),
        (
            truth(60.0, Vector3::zeros()),
            bounds,
            Assumptions {
                mount_angle_within_bound: false,
                ..all
            },
        ),
        // Beyond 90 deg the true constants do not even exist.
        (
            truth(95.0, Vector3::zeros()),
            bounds,
            Assumptions {
                mount_angle_within_bound: false,
                ..all
            },
        ),
        (
            truth(20.0, Vector3::zeros()),
            servo_control::RobustBounds {
                z_max_m: 0.9 * common::Z1_STAR,
                ..bounds
            },
            Assumptions {
                z_max_covers_z1_star: false,
                ..all
            },
        ),
        (
            truth(20.0, Vector3::new(0.0, 0.0, 0.01)),
            bounds,
            Assumptions {
                offset_within_bound: false,
                ..all
            },
        ),
    ];
    for (truth, bounds, expected) in cases {
        let mut evaluator = Evaluator::for_robust_law(&gains, &bounds, &truth);
        assert_eq!(evaluator.assumptions(), Some(&expected));
        let eval = evaluator.observe(0.0, &truth);
        assert_eq!(eval.assumptions, Some(expected));
        if expected.all() {
            let envelope = Envelope::new(&gains, truth.mount_angle_rad(), truth.z1_star());
            assert!(envelope.is_some());
            assert_eq!(evaluator.envelope(), envelope.as_ref());
            assert!(eval.lyapunov_envelope.is_some() && eval.z_envelope.is_some());
        } else {
            assert_eq!(evaluator.envelope(), None, "{expected:?}");
            assert!(eval.lyapunov_envelope.is_none() && eval.z_envelope.is_none());
        }
    }
    // Other laws: no premises at all.
    let mut other = Evaluator::without_envelope();
    assert_eq!(other.assumptions(), None);
    assert_eq!(
        other
            .observe(0.0, &truth(20.0, Vector3::zeros()))
            .assumptions,
        None
    );
}
