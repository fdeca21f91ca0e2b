//! The servos in the sampled-loop heuristic (`servo_control::actuator`): the
//! exact limit of the mixed loop against its closed forms and brute force,
//! the servo's displacement weights against a direct integration, the soft
//! start's promise, and the certificate that models the servos.

#[path = "../examples/common/mod.rs"]
mod common;

use nalgebra::{DMatrix, Matrix2};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use servo_control::{
    check_gains, delayed_loop_limit, displacement_weights, fastest_certified_gains,
    mixed_loop_limit, ramped_loop_limit, servo_loop_limit, soft_start_frames, Certificate,
    RobustGains, SampledLoop, ServoActuator, ServoClaim, ServoResponse, SoftStart, TwistHold,
    NOT_MODELLED_WITH_SERVOS, RATE_FRACTION,
};

/// The shipped arm's servos (`[servo]` of `default`: K = 2e5, D = 2e3) on a
/// 1.2 kg m^2 link (the shipped arm's slowest joint reads 2.9 kg m^2, a lag of
/// 1.46 ms: this fixture is a lighter one of the same order); the shoulder's
/// acceleration limit over its speed limit (5 / pi: the rate bound 1.59 /s).
fn shipped_servos(soft_start: bool) -> ServoActuator {
    ServoActuator {
        response: ServoResponse {
            inertia: 1.2,
            stiffness: 2e5,
            damping: 2e3,
        },
        rate_bound_per_s: 5.0 / std::f64::consts::PI,
        soft_start,
    }
}

#[test]
fn the_mixed_limit_is_both_closed_forms() {
    for d in 0..6 {
        for theta_deg in [0.0, 10.0, 30.0, 45.0, 60.0, 80.0, 89.0, 89.5] {
            let theta = f64::to_radians(theta_deg);
            let zoh = mixed_loop_limit(theta, d, &[1.0]);
            let ramp = mixed_loop_limit(theta, d, &[0.5, 0.5]);
            let zoh_exact = delayed_loop_limit(theta, d);
            let ramp_exact = ramped_loop_limit(theta, d);
            assert!(
                (zoh / zoh_exact - 1.0).abs() < 1e-9,
                "d {d} theta {theta_deg}: {zoh} vs {zoh_exact}"
            );
            assert!(
                (ramp / ramp_exact - 1.0).abs() < 1e-9,
                "d {d} theta {theta_deg}: {ramp} vs {ramp_exact}"
            );
        }
    }
}

/// The spectral radius of `e_(k+1) = e_k - h R(phi) sum_j w_j e_(k-d-j)` on
/// the plane (`R(phi)` a rotation: the eigenvalues `e^(+-i phi)` of `R_off^T`).
fn spectral_radius(h: f64, phi: f64, d: usize, weights: &[f64]) -> f64 {
    let lags = d + weights.len();
    let n = 2 * lags;
    let rotation = Matrix2::new(phi.cos(), -phi.sin(), phi.sin(), phi.cos());
    let mut a = DMatrix::zeros(n, n);
    // State [e_k, e_(k-1), ..., e_(k-lags+1)].
    a.view_mut((0, 0), (2, 2)).copy_from(&Matrix2::identity());
    for (j, w) in weights.iter().enumerate() {
        let lag = d + j;
        let block = -h * w * rotation;
        let mut view = a.view_mut((0, 2 * lag), (2, 2));
        view += block;
    }
    for k in 1..lags {
        a.view_mut((2 * k, 2 * (k - 1)), (2, 2))
            .copy_from(&Matrix2::identity());
    }
    a.complex_eigenvalues()
        .iter()
        .map(|z| z.norm())
        .fold(0.0, f64::max)
}

#[test]
fn the_mixed_limit_is_where_brute_force_loses_stability() {
    let mut rng = ChaCha8Rng::seed_from_u64(21);
    // An underdamped servo's weights, with their negative tail.
    let underdamped = ServoResponse {
        inertia: 8.0,
        stiffness: 2e5,
        damping: 1e3,
    };
    for case in 0..80 {
        let weights: Vec<f64> = if case < 60 {
            let n = rng.random_range(1..=4);
            let raw: Vec<f64> = (0..n).map(|_| rng.random_range(0.05..1.0)).collect();
            let total: f64 = raw.iter().sum();
            raw.iter().map(|w| w / total).collect()
        } else {
            let hold = if case % 2 == 0 {
                TwistHold::ZeroOrder
            } else {
                TwistHold::Ramp
            };
            let share = rng.random_range(0.0..1.0);
            displacement_weights(hold, share, Some(&underdamped), 1.0 / 125.0)
        };
        let d = rng.random_range(0..=3);
        let theta = rng.random_range(0.0..89.5f64).to_radians();
        let limit = mixed_loop_limit(theta, d, &weights);
        assert!(limit.is_finite() && limit > 0.0, "case {case}: {limit}");
        // Below the limit every admissible mount is stable (a grid of angles);
        // above it one is not.
        let angles: Vec<f64> = (0..=40).map(|i| theta * i as f64 / 40.0).collect();
        for &phi in &angles {
            let rho = spectral_radius(limit * (1.0 - 1e-4), phi, d, &weights);
            assert!(
                rho < 1.0,
                "case {case}: w {weights:?} d {d} theta {theta}: unstable below the limit at phi {phi} ({rho})"
            );
        }
        let worst = angles
            .iter()
            .map(|&phi| spectral_radius(limit * (1.0 + 1e-4), phi, d, &weights))
            .fold(0.0, f64::max);
        assert!(
            worst > 1.0,
            "case {case}: w {weights:?} d {d} theta {theta}: still stable above the limit ({worst})"
        );
    }
}

/// The joint's displacement per frame after a unit command, by RK4 of the
/// servo's ODE over `steps` substeps a frame (the reference velocity from its
/// profile: a step held one frame, or ramps over `beta` of a frame).
fn integrated_weights(hold: TwistHold, beta: f64, servo: &ServoResponse, period: f64) -> Vec<f64> {
    let steps = 4000;
    let h = period / steps as f64;
    let reference_velocity = |t: f64| -> f64 {
        let up = |t: f64, ramp: f64| {
            if ramp == 0.0 {
                if t >= 0.0 {
                    1.0
                } else {
                    0.0
                }
            } else {
                (t / ramp).clamp(0.0, 1.0)
            }
        };
        match hold {
            TwistHold::ZeroOrder => up(t, beta * period) - up(t - period, beta * period),
            TwistHold::Ramp => up(t, period) - up(t - period, period),
        }
    };
    let (i, k, d) = (servo.inertia, servo.stiffness, servo.damping);
    // y = [r, q, q']; r' from the profile. A zero-order step enters through r' at once.
    let field = |t: f64, y: [f64; 3]| {
        let rv = reference_velocity(t);
        [rv, y[2], (k * (y[0] - y[1]) + d * (rv - y[2])) / i]
    };
    let mut y = [0.0; 3];
    let mut weights = Vec::new();
    let mut previous = 0.0;
    for frame in 0..40 {
        for s in 0..steps {
            // Mid-substep evaluation keeps the profile's jumps off the RK4 nodes.
            let t = (frame * steps + s) as f64 * h;
            let add = |a: [f64; 3], b: [f64; 3], c: f64| {
                [a[0] + c * b[0], a[1] + c * b[1], a[2] + c * b[2]]
            };
            let k1 = field(t + 1e-3 * h, y);
            let k2 = field(t + 0.5 * h, add(y, k1, 0.5 * h));
            let k3 = field(t + 0.5 * h, add(y, k2, 0.5 * h));
            let k4 = field(t + h - 1e-3 * h, add(y, k3, h));
            for c in 0..3 {
                y[c] += h / 6.0 * (k1[c] + 2.0 * k2[c] + 2.0 * k3[c] + k4[c]);
            }
        }
        weights.push((y[1] - previous) / period);
        previous = y[1];
    }
    weights
}

#[test]
fn the_servo_weights_are_its_response_integrated() {
    let servos = [
        ServoResponse {
            inertia: 1.2,
            stiffness: 2e5,
            damping: 2e3,
        },
        // Underdamped: D^2 < 4 I K.
        ServoResponse {
            inertia: 8.0,
            stiffness: 2e5,
            damping: 1e3,
        },
        ServoResponse {
            inertia: 0.05,
            stiffness: 5e4,
            damping: 5e2,
        },
    ];
    for servo in &servos {
        for period in [1.0 / 31.25, 1.0 / 125.0] {
            for (hold, beta) in [
                (TwistHold::ZeroOrder, 0.0),
                (TwistHold::ZeroOrder, 0.5),
                (TwistHold::ZeroOrder, 1.0),
                (TwistHold::Ramp, 0.0),
            ] {
                let exact = displacement_weights(hold, beta, Some(servo), period);
                let sum: f64 = exact.iter().sum();
                assert!(
                    (sum - 1.0).abs() < 1e-9,
                    "{servo:?} {hold:?} {beta}: sum {sum}"
                );
                let integrated = integrated_weights(hold, beta, servo, period);
                for (j, reference) in integrated.iter().enumerate() {
                    let w = exact.get(j).copied().unwrap_or(0.0);
                    assert!(
                        (w - reference).abs() < 1e-6,
                        "{servo:?} T {period} {hold:?} beta {beta}: w_{j} = {w}, RK4 {reference}"
                    );
                }
            }
        }
    }
    // Without a servo, and with a vanishing inertia, they are the hold's own.
    let hold_only = displacement_weights(TwistHold::ZeroOrder, 0.5, None, 0.032);
    assert_eq!(hold_only, vec![0.75, 0.25]);
    let stiff = ServoResponse {
        inertia: 1e-6,
        stiffness: 2e5,
        damping: 2e3,
    };
    let near = displacement_weights(TwistHold::ZeroOrder, 0.5, Some(&stiff), 0.032);
    for (j, hold) in hold_only.iter().enumerate() {
        assert!((near[j] - hold).abs() < 1e-6, "w_{j} = {}", near[j]);
    }
}

#[test]
fn the_servos_limit_holds_for_every_ramp_share_up_to_its_own() {
    // The certified search sets its budget at beta = RATE_FRACTION and the
    // check then runs at the gains' own beta <= RATE_FRACTION: the limit over
    // shares up to beta must not fall as beta does, and must be the least of
    // the limits at every share in the range (here on a grid twice as fine as its 16 shares,
    // to 0.5%: the limit is smooth in the share).
    let servo = shipped_servos(true).response;
    for period in [1.0 / 31.25, 1.0 / 125.0] {
        for d in [0, 2] {
            for theta_deg in [0.0f64, 30.0, 45.0, 70.0] {
                let theta = theta_deg.to_radians();
                let at = |share: f64| {
                    let w = displacement_weights(TwistHold::ZeroOrder, share, Some(&servo), period);
                    mixed_loop_limit(theta, d, &w)
                };
                let mut previous = f64::INFINITY;
                for beta in [0.25, 0.5, 1.0] {
                    let limit =
                        servo_loop_limit(theta, d, TwistHold::ZeroOrder, beta, &servo, period);
                    assert!(
                        limit <= previous,
                        "T {period} d {d} theta {theta_deg} beta {beta}"
                    );
                    previous = limit;
                    let finest = (0..=32)
                        .map(|k| at(beta * k as f64 / 32.0))
                        .fold(f64::INFINITY, f64::min);
                    assert!(
                        limit <= finest * 1.005,
                        "T {period} d {d} theta {theta_deg} beta {beta}: {limit} vs {finest}"
                    );
                }
            }
        }
    }
}

#[test]
fn a_soft_start_keeps_every_step_within_the_acceleration_limit() {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let mut tightest = 0.0f64;
    for _ in 0..2000 {
        let period = rng.random_range(0.001..0.05);
        let (a, v): (f64, f64) = (rng.random_range(1.0..50.0), rng.random_range(0.5..6.0));
        let rate_bound = a / v;
        let g = rng.random_range(0.0..0.99) * rate_bound.min(1.0 / period);
        let frames = soft_start_frames(rate_bound, g, period).expect("g below the bound");
        let start = SoftStart { frames };
        // The worst command the linearized loop gives: rising by g T v each
        // frame to reach the speed limit as the ramp ends, so that both terms
        // of the bound act at once (either sign).
        let sign = if rng.random_bool(0.5) { 1.0 } else { -1.0 };
        let rise = g * period * v;
        let mut previous = 0.0;
        let mut worst = 0.0f64;
        for k in 0..frames + 20 {
            let command = sign * (v - rise * (frames - 1 - k.min(frames - 1)) as f64).max(0.0);
            let sent = start.factor(k) * command;
            worst = worst.max((sent - previous).abs() / (a * period));
            previous = sent;
        }
        assert!(worst <= 1.0 + 1e-12, "a step {worst} times a T");
        tightest = tightest.max(worst);
    }
    // The bound is tight: some draw comes within 5% of a T (a soft start of
    // ceil(1 / (T r)) frames, which leaves out g, steps past it).
    assert!(tightest > 0.95, "{tightest}");
    assert_eq!(soft_start_frames(1.0, 1.0, 0.01), None);
    assert_eq!(SoftStart { frames: 4 }.factor(0), 0.25);
    assert_eq!(SoftStart { frames: 4 }.factor(3), 1.0);
    assert_eq!(SoftStart { frames: 1 }.factor(0), 1.0);
}

#[test]
fn certified_gains_with_servos_are_covered_and_given_ones_are_judged() {
    let bounds = common::scene_bounds(45f64.to_radians());
    for period in [1.0 / 31.25, 1.0 / 125.0] {
        let camera_only = common::scene_sampled_loop(period);
        let with_servos = SampledLoop {
            servos: Some(shipped_servos(true)),
            ..camera_only
        };
        let fast = fastest_certified_gains(&bounds, &camera_only).unwrap();
        let slow = fastest_certified_gains(&bounds, &with_servos).unwrap();
        let margins = slow.certificate.sampled.unwrap();
        let servo = margins.servos.unwrap();
        let worst = margins
            .translational_loop_gain
            .max(margins.rotational_loop_gain);
        assert!(
            worst <= RATE_FRACTION * servo.rate_bound_per_s * (1.0 + 1e-9),
            "T {period}: {worst}"
        );
        assert!(servo.utilization.is_some_and(|u| u <= 1.0) && margins.utilization <= 1.0);
        assert!(slow.certificate.lambda_0 < fast.certificate.lambda_0);
        let frames = soft_start_frames(servo.rate_bound_per_s, worst, period).unwrap();
        assert_eq!(servo.soft_start_frames, Some(frames));
        assert!(
            matches!(
                slow.certificate.coverage.servos,
                ServoClaim::Heuristic { soft_start_frames, limiter_fraction, .. }
                    if soft_start_frames == frames && limiter_fraction <= RATE_FRACTION * (1.0 + 1e-9)
            ),
            "{}",
            slow.certificate.coverage
        );
        assert_eq!(
            slow.certificate.coverage.not_modelled,
            &NOT_MODELLED_WITH_SERVOS
        );
        // The camera-only optimum leaves the servos' model: above their rate bound.
        let judged = check_gains(&fast.gains, &bounds, Some(&with_servos)).unwrap();
        assert_not_covered(&judged, "rate bound");
        // The certified gains without the plant's soft start are not covered.
        let unshaped = SampledLoop {
            servos: Some(shipped_servos(false)),
            ..camera_only
        };
        let judged = check_gains(&slow.gains, &bounds, Some(&unshaped)).unwrap();
        assert_not_covered(&judged, "soft start");
    }
    // Where the servos' limit binds (a bound near 90 deg, latency), the
    // certified gains pass their own check too.
    // `soft-servos`' PD (100 times softer) with fast acceleration limits: the
    // servos' half-limit binds there, not the rate bound.
    let soft = ServoActuator {
        response: ServoResponse {
            inertia: 1.2,
            stiffness: 2e3,
            damping: 20.0,
        },
        rate_bound_per_s: 1000.0 / std::f64::consts::PI,
        soft_start: true,
    };
    for theta_deg in [0.0f64, 30.0, 70.0, 85.0, 89.0, 89.5] {
        for (d, servos) in [
            (0, shipped_servos(true)),
            (2, shipped_servos(true)),
            (0, soft),
            (1, soft),
        ] {
            for period in [1.0 / 31.25, 1.0 / 125.0] {
                let bounds = common::scene_bounds(theta_deg.to_radians());
                let sampled = SampledLoop {
                    latency_frames: d,
                    servos: Some(servos),
                    ..common::scene_sampled_loop(period)
                };
                let certified = fastest_certified_gains(&bounds, &sampled).unwrap();
                assert!(
                    matches!(
                        certified.certificate.coverage.servos,
                        ServoClaim::Heuristic { .. }
                    ),
                    "{theta_deg} deg, d {d}, T {period}: {}",
                    certified.certificate.coverage
                );
            }
        }
    }
    // `default`'s own gains (k_v = k_w = 0.3, k_n1 = 5) are judged, not refused.
    let gains = RobustGains {
        k_v: 0.3,
        k_w: 0.3,
        k_n1: 5.0,
    };
    let judged = check_gains(
        &gains,
        &bounds,
        Some(&SampledLoop {
            servos: Some(shipped_servos(true)),
            ..common::scene_sampled_loop(1.0 / 31.25)
        }),
    )
    .unwrap();
    assert_not_covered(&judged, "rate bound");
}

#[test]
fn the_servos_limit_holds_for_every_link_lighter_than_the_slowest() {
    // `ServoActuator::of_joints` keeps the slowest joint's PD; the other
    // joints' links are lighter (the shipped table gives every joint one PD),
    // and the limit is not monotone in the inertia (it rises with it at 0 deg,
    // falls at 45 and 80), so the servos' limit takes the least of the
    // slowest PD and none: every lighter link's limit is at least that.
    for period in [1.0 / 31.25, 1.0 / 125.0] {
        for theta_deg in [0.0f64, 45.0, 80.0] {
            let theta = theta_deg.to_radians();
            let pd = |inertia: f64| ServoResponse {
                inertia,
                stiffness: 2e5,
                damping: 2e3,
            };
            let held = servo_loop_limit(
                theta,
                0,
                TwistHold::ZeroOrder,
                RATE_FRACTION,
                &pd(4.0),
                period,
            );
            for inertia in [0.01, 0.1, 0.3, 0.5, 1.0, 2.0, 3.0, 4.0] {
                let lighter = servo_loop_limit(
                    theta,
                    0,
                    TwistHold::ZeroOrder,
                    RATE_FRACTION,
                    &pd(inertia),
                    period,
                );
                assert!(
                    lighter >= held * (1.0 - 1e-9),
                    "T {period} theta {theta_deg} I {inertia}: {lighter} below {held}"
                );
            }
        }
    }
}

/// The certificate says the servos are not covered, for a reason naming `why`.
fn assert_not_covered(certificate: &Certificate, why: &str) {
    assert!(
        matches!(certificate.coverage.servos, ServoClaim::NotCovered { reason } if reason.contains(why)),
        "{}",
        certificate.coverage
    );
}
