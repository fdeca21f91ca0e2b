//! The gain check refuses what the proof does not cover and returns the
//! certified rate of what it accepts.

#[path = "../examples/common/mod.rs"]
mod common;

use rand::Rng;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use servo_control::ideal_loop::{IdealLoop, Perception, Timing};
use servo_control::{
    check_gains, delayed_loop_limit, largest_certified_gains, minimum_k_n1, ramped_loop_limit,
    Claim, ControlError, Controller, Coverage, ReferenceFeature, Robust25D, RobustBounds,
    RobustConfig, RobustGains, SampledLoop, ServoClaim, TwistHold, NOT_MODELLED,
};

const T_30HZ: f64 = 1.0 / 30.0;

fn bounds(theta_deg: f64) -> RobustBounds {
    common::scene_bounds(theta_deg.to_radians())
}

#[test]
fn refuses_k_n1_at_or_below_the_derived_minimum() {
    let b = bounds(60.0);
    let minimum = minimum_k_n1(0.5, 0.5); // 1 / (4 * 0.25 * 0.5) = 2
    assert!((minimum - 2.0).abs() < 1e-12);
    let gains = RobustGains {
        k_v: 0.5,
        k_w: 0.5,
        k_n1: 1.99,
    };
    let err = check_gains(&gains, &b, None).unwrap_err();
    assert!(matches!(err, ControlError::DampingGainTooSmall { .. }));
    let message = err.to_string();
    assert_eq!(
        message,
        "k_n1 = 1.99 is not above the derived minimum 1/(4 cos^2(theta_0_max) k_w) = 2.000000 \
         (theta_0_max = 60.000 deg, k_w = 0.5); choose k_n1 > 2.000000"
    );
    // The printed (49), k_n1 > 1/(lambda_1 k_w) = 4, would accept 3.9 at 60 deg (correctly here,
    // since 1/(lambda_1 k_w) > 1/(4 lambda_1^2 k_w) for lambda_1 > 1/4), but past 75.5 deg it
    // accepts gains below the sharp minimum: at 80 deg, 1/(lambda_1 k_w) < 1/(4 lambda_1^2 k_w).
    let l80 = 80f64.to_radians().cos();
    let printed_49 = 1.01 / (l80 * 0.5);
    let err = check_gains(
        &RobustGains {
            k_v: 0.5,
            k_w: 0.5,
            k_n1: printed_49,
        },
        &bounds(80.0),
        None,
    )
    .unwrap_err();
    assert!(
        matches!(err, ControlError::DampingGainTooSmall { .. }),
        "{err}"
    );
    // Just above the minimum is accepted, with a warning about the small c_w.
    let ok = check_gains(
        &RobustGains {
            k_v: 0.5,
            k_w: 0.5,
            k_n1: 2.05,
        },
        &b,
        None,
    )
    .unwrap();
    assert_eq!(ok.warnings.len(), 1, "{:?}", ok.warnings);
    assert!(ok.warnings[0].contains("within 10% of its minimum"));
    assert!(ok.c_w > 0.0 && ok.lambda_0 > 0.0);
}

#[test]
fn refuses_a_mount_bound_of_90_degrees_or_more() {
    let gains = RobustGains {
        k_v: 0.5,
        k_w: 0.5,
        k_n1: 1e6,
    };
    for deg in [90.0, 95.0, f64::NAN] {
        let err = check_gains(&gains, &bounds(deg), None).unwrap_err();
        assert!(matches!(err, ControlError::MountBoundTooLarge { .. }));
        assert!(
            err.to_string()
                .contains("the mount-rotation bound must be below 90 deg"),
            "{err}"
        );
    }
    assert!(check_gains(&gains, &bounds(89.0), None).is_ok());
}

#[test]
fn refuses_non_positive_gains_and_bounds() {
    let b = bounds(30.0);
    for (gains, name) in [
        (
            RobustGains {
                k_v: 0.0,
                k_w: 0.5,
                k_n1: 10.0,
            },
            "k_v",
        ),
        (
            RobustGains {
                k_v: 0.5,
                k_w: -1.0,
                k_n1: 10.0,
            },
            "k_w",
        ),
        (
            RobustGains {
                k_v: 0.5,
                k_w: 0.5,
                k_n1: f64::INFINITY,
            },
            "k_n1",
        ),
    ] {
        let err = check_gains(&gains, &b, None).unwrap_err();
        assert!(err.to_string().starts_with(&format!("{name} = ")), "{err}");
        assert!(
            err.to_string().ends_with("must be finite and positive"),
            "{err}"
        );
    }
    let gains = RobustGains {
        k_v: 0.5,
        k_w: 0.5,
        k_n1: 10.0,
    };
    let bad = RobustBounds { z_max_m: -1.0, ..b };
    assert!(check_gains(&gains, &bad, None)
        .unwrap_err()
        .to_string()
        .starts_with("z_max_m = -1"));
    let mut s = common::scene_sampled_loop(T_30HZ);
    s.z_min_m = 1.0; // above z_max
    assert!(check_gains(&gains, &b, Some(&s))
        .unwrap_err()
        .to_string()
        .contains("must not exceed z_max_m"));
}

/// The sampled-loop condition `max(g, k_w) T <= cos(theta_0_max)` with
/// `g = (k_v/f + k_n1 k_w^2 rho'^2) / (3 f z_min)` (derivation in
/// `servo_control::robust::translational_loop_gain`).
#[test]
fn refuses_gains_that_break_the_sampled_loop_condition_at_30_hz() {
    let b = bounds(86.0);
    let k = 0.5;
    let gains = RobustGains {
        k_v: k,
        k_w: k,
        k_n1: 1.1 * minimum_k_n1(k, b.theta0_max_rad.cos()),
    };
    // Continuous time accepts them ...
    assert!(check_gains(&gains, &b, None).is_ok());
    // ... a 30 Hz camera does not.
    let err = check_gains(&gains, &b, Some(&common::scene_sampled_loop(T_30HZ))).unwrap_err();
    let ControlError::SampledLoopTooFast {
        which,
        loop_gain,
        product,
        limit,
        max_period_s,
        ..
    } = err.clone()
    else {
        panic!("{err}");
    };
    assert_eq!(which, "translational");
    let lambda_1 = 86f64.to_radians().cos();
    // g at m* = 0: (3 k_v + k_n1 k_w^2 z_max^2) / z_min.
    let expected_g = (3.0 * k + gains.k_n1 * k * k * 0.36) / (0.5 / 1.2);
    assert!((loop_gain - expected_g).abs() < 1e-9 * expected_g);
    assert!((product - expected_g * T_30HZ).abs() < 1e-12 && (limit - lambda_1).abs() < 1e-15);
    assert!((max_period_s - lambda_1 / expected_g).abs() < 1e-15);
    let message = err.to_string();
    assert!(
        message.starts_with("sampled loop: the translational loop gain"),
        "{message}"
    );
    assert!(
        message.ends_with(
            "is g T = 0.9338, above the heuristic bound cos((theta_0_max + d pi)/(2d + 1)) = 0.069756 \
             (theta_0_max = 86.000 deg, latency d = 0 frames; half the exact stability limit of the frozen \
             delayed loop); lower the gains or the latency, or use a camera period of at most 0.002490 s"
        ),
        "{message}"
    );
}

/// The rotational loop alone limits: with a small mount bound (30 deg) the translational
/// gain `g = (3 k_v + k_n1 k_w^2 z_max^2) / z_min ~ 0.22 k_w` stays below `k_w`, so
/// `k_w T <= cos(30 deg)` binds first: `k_w <= 25.98 1/s` at 30 Hz.
#[test]
fn the_rotational_loop_alone_limits_when_the_mount_bound_is_small() {
    let b = bounds(30.0);
    let lambda_1 = 30f64.to_radians().cos();
    let s = common::scene_sampled_loop(T_30HZ);
    let gains = |k_w: f64| RobustGains {
        k_v: 1e-3,
        k_w,
        k_n1: 1.1 * minimum_k_n1(k_w, lambda_1),
    };
    let accepted = check_gains(&gains(25.0), &b, Some(&s)).unwrap();
    let margins = accepted.sampled.unwrap();
    assert!(margins.translational_loop_gain < margins.rotational_loop_gain);
    assert!((margins.utilization - 25.0 * T_30HZ / lambda_1).abs() < 1e-12);
    let err = check_gains(&gains(30.0), &b, Some(&s)).unwrap_err();
    let ControlError::SampledLoopTooFast {
        which,
        loop_gain,
        max_period_s,
        ..
    } = err
    else {
        panic!("{err}");
    };
    assert_eq!(which, "rotational");
    assert_eq!(loop_gain, 30.0);
    assert!((max_period_s - lambda_1 / 30.0).abs() < 1e-15);
}

/// `ln(|e_N| / |e_(N/2)|)` (each the largest of the last values) of the scalar
/// delayed recursion `e_(k+1) = e_k - h mu e_(k-d)`, `mu = e^(i theta)`, or with
/// `ramp` its ramped form `e_(k+1) = e_k - h mu (e_(k-d) + e_(k-d-1)) / 2`:
/// negative iff it decays. The state is rescaled as it goes (the logarithm
/// accumulates) so that neither underflow nor overflow hides the trend.
fn recursion_growth(h: f64, theta: f64, d: usize, steps: usize, ramp: bool) -> f64 {
    let (c, s) = (theta.cos(), theta.sin());
    // Complex numbers as (re, im); history e_(k-d-1) .. e_k, oldest first.
    let mut history = vec![(1.0f64, 0.0f64); d + 2];
    let size = |h: &[(f64, f64)]| h.iter().map(|(a, b)| a.hypot(*b)).fold(0.0, f64::max);
    let mut log_size = 0.0;
    let mut half = 0.0;
    for k in 0..steps {
        if k % 64 == 0 {
            let scale = size(&history);
            log_size += scale.ln();
            history
                .iter_mut()
                .for_each(|e| *e = (e.0 / scale, e.1 / scale));
        }
        if k == steps / 2 {
            half = log_size;
        }
        let (er, ei) = history[d + 1];
        let (dr, di) = if ramp {
            (
                0.5 * (history[1].0 + history[0].0),
                0.5 * (history[1].1 + history[0].1),
            )
        } else {
            history[1]
        };
        let next = (er - h * (c * dr - s * di), ei - h * (c * di + s * dr));
        history.remove(0);
        history.push(next);
    }
    log_size + size(&history).ln() - half
}

/// Brute force about `limit`: 2% below it the recursion decays for every mount
/// angle up to `theta` (both signs), 2% above it grows at `theta`.
fn assert_exact_limit(limit: f64, theta: f64, d: usize, ramp: bool) {
    // Slow modes near the limit: enough steps for the dominant root to show.
    let steps = 400_000;
    for j in 0..=4 {
        let theta_0 = theta * f64::from(j) / 4.0;
        for sign in [1.0, -1.0] {
            let growth = recursion_growth(0.98 * limit, sign * theta_0, d, steps, ramp);
            assert!(
                growth < 0.0,
                "d = {d}, ramp {ramp}, theta_0 = {:.1} deg: h = 0.98 h* grows by {growth}",
                sign * theta_0.to_degrees()
            );
        }
    }
    let growth = recursion_growth(1.02 * limit, theta, d, steps, ramp);
    assert!(
        growth > 0.0,
        "d = {d}, ramp {ramp}, {:.1} deg: h = 1.02 h* decays ({growth})",
        theta.to_degrees()
    );
}

/// The exact limit of [`servo_control::delayed_loop_limit`] against brute-force simulation:
/// 2% below it the recursion decays for every mount angle up to the bound (and both
/// signs of the angle), 2% above it grows at the bound.
#[test]
fn the_delayed_loop_limit_matches_brute_force_simulation() {
    for d in 0..=3 {
        for theta_deg in [0.0, 20.0, 45.0, 70.0, 86.0] {
            let theta = f64::to_radians(theta_deg);
            let limit = delayed_loop_limit(theta, d);
            // The closed form's other expression, 2 sin((pi/2 - theta) / (2d + 1)).
            let sine = 2.0 * ((std::f64::consts::FRAC_PI_2 - theta) / (2 * d + 1) as f64).sin();
            assert!((limit - sine).abs() < 1e-14, "d = {d}, {theta_deg} deg");
            assert_exact_limit(limit, theta, d, false);
        }
    }
}

/// The ramped hold's exact limit, [`servo_control::ramped_loop_limit`], the same way;
/// and it lies between the zero-order hold's limits with `d` and `d + 1` frames.
#[test]
fn the_ramped_loop_limit_matches_brute_force_simulation() {
    for d in 0..=3 {
        for theta_deg in [0.0, 20.0, 45.0, 70.0, 86.0] {
            let theta = f64::to_radians(theta_deg);
            let limit = ramped_loop_limit(theta, d);
            assert_exact_limit(limit, theta, d, true);
            assert!(
                limit <= delayed_loop_limit(theta, d) + 1e-15,
                "d = {d}, {theta_deg} deg"
            );
            assert!(
                limit > delayed_loop_limit(theta, d + 1),
                "d = {d}, {theta_deg} deg"
            );
        }
    }
    // The check uses it for a ramped hold, and the certificate says so.
    let bounds = common::scene_bounds(45f64.to_radians());
    let sampled = SampledLoop {
        hold: TwistHold::Ramp,
        latency_frames: 1,
        ..common::scene_sampled_loop(T_30HZ)
    };
    let gains = largest_certified_gains(100.0, 1.1, 1.0, &bounds, Some(&sampled)).unwrap();
    let certificate = check_gains(&gains, &bounds, Some(&sampled)).unwrap();
    let limit = 0.5 * ramped_loop_limit(bounds.theta0_max_rad, 1);
    assert_eq!(certificate.sampled.unwrap().limit, limit);
    let coverage = certificate.coverage.to_string();
    assert!(
        coverage.contains("1 frames latency, the twist ramped in over a period"),
        "{coverage}"
    );
    let faster = RobustGains {
        k_v: gains.k_v * 1.01,
        ..gains
    };
    let refusal = check_gains(&faster, &bounds, Some(&sampled))
        .unwrap_err()
        .to_string();
    assert!(
        refusal.contains("tan((pi/2 - theta_0_max)/(2d + 2))"),
        "{refusal}"
    );
}

/// Without latency the delayed check is today's `max(g, k_w) T <= cos(theta_0_max)`, bit for
/// bit: the same bound, the same decisions on random gains, the same utilization.
#[test]
fn without_latency_the_check_is_the_old_condition() {
    let mut rng = ChaCha8Rng::seed_from_u64(21);
    let s = common::scene_sampled_loop(T_30HZ);
    let (mut accepted, mut refused) = (0, 0);
    for _ in 0..2000 {
        let theta = rng.random_range(0.0..89.0f64).to_radians();
        let lambda_1 = theta.cos();
        assert_eq!(delayed_loop_limit(theta, 0), 2.0 * lambda_1);
        let k_w = 10f64.powf(rng.random_range(-3.0..1.5));
        let gains = RobustGains {
            k_v: 10f64.powf(rng.random_range(-3.0..1.5)),
            k_w,
            k_n1: rng.random_range(1.01..5.0) * minimum_k_n1(k_w, lambda_1),
        };
        let b = common::scene_bounds(theta);
        let old = servo_control::robust::translational_loop_gain(&gains, &b, &s).max(k_w)
            * s.camera_period_s
            <= lambda_1;
        match check_gains(&gains, &b, Some(&s)) {
            Ok(c) => {
                assert!(old);
                let m = c.sampled.unwrap();
                assert_eq!(m.limit, lambda_1);
                accepted += 1;
            }
            Err(ControlError::SampledLoopTooFast { limit, .. }) => {
                assert!(!old);
                assert_eq!(limit, lambda_1);
                refused += 1;
            }
            Err(e) => panic!("{e}"),
        }
    }
    assert!(accepted > 100 && refused > 100, "{accepted} / {refused}");
}

/// Latency tightens the check by the ratio of the delayed limits, and the certificate
/// says what it covers: a proof in continuous time, a heuristic with this latency for
/// the sampled loop, nothing for dropped frames.
#[test]
fn latency_tightens_the_check_and_the_certificate_states_its_coverage() {
    let b = bounds(30.0);
    let mut s = common::scene_sampled_loop(T_30HZ);
    let continuous = check_gains(
        &RobustGains {
            k_v: 0.5,
            k_w: 0.5,
            k_n1: 10.0,
        },
        &b,
        None,
    )
    .unwrap();
    assert_eq!(
        continuous.coverage,
        Coverage {
            continuous_time: Claim::Proof,
            sampled: Claim::NotCovered,
            drops: Claim::NotCovered,
            servos: ServoClaim::NotModelled,
            not_modelled: &NOT_MODELLED,
        }
    );
    // The label names every effect of the real loop the check leaves out.
    for effect in [
        "servo lag",
        "joint speed and acceleration limits",
        "the field of view",
        "pixel noise",
    ] {
        assert!(
            continuous.coverage.to_string().contains(effect),
            "{}",
            continuous.coverage
        );
    }
    let mut previous = f64::INFINITY;
    for d in 0..=3 {
        s.latency_frames = d;
        let gains = largest_certified_gains(100.0, 1.1, 1.0, &b, Some(&s)).unwrap();
        let c = check_gains(&gains, &b, Some(&s)).unwrap();
        let limit = 0.5 * delayed_loop_limit(b.theta0_max_rad, d);
        assert_eq!(c.sampled.unwrap().limit, limit);
        assert!(gains.k_w < previous, "d = {d}");
        previous = gains.k_w;
        assert_eq!(
            c.coverage,
            Coverage {
                continuous_time: Claim::Proof,
                sampled: Claim::Heuristic {
                    latency_frames: d,
                    hold: TwistHold::ZeroOrder,
                },
                drops: Claim::NotCovered,
                servos: ServoClaim::NotModelled,
                not_modelled: &NOT_MODELLED,
            }
        );
        // 1% faster is refused, and the refusal names the latency.
        let faster = RobustGains {
            k_v: gains.k_v * 1.01,
            k_w: gains.k_w * 1.01,
            k_n1: gains.k_n1 / 1.01,
        };
        let err = check_gains(&faster, &b, Some(&s)).unwrap_err();
        assert!(
            matches!(err, ControlError::SampledLoopTooFast { latency_frames, .. } if latency_frames == d)
        );
        assert!(
            err.to_string().contains(&format!("latency d = {d} frames")),
            "{err}"
        );
    }
    assert_eq!(
        check_gains(&largest_certified_gains(100.0, 1.1, 1.0, &b, Some(&s)).unwrap(), &b, Some(&s))
            .unwrap()
            .coverage
            .to_string(),
        "continuous time: proof; sampled loop: heuristic (3 frames latency, half the exact limit of \
         the frozen linear loop); dropped frames: not covered; servos: not modelled; not modelled: servo lag, joint speed and \
         acceleration limits, the field of view, pixel noise"
    );
}

/// Issue 4: "the case of a 30 Hz camera, R_off = 80 deg, bound 86 deg: show which gains
/// are accepted and what convergence time they imply". With k_v = k_w = k and
/// k_n1 = 1.1 x minimum, the largest accepted k follows in closed form; 1% more is refused.
/// Then the ideal loop at 30 Hz with R_off = 80 deg: the certified gains converge, while
/// k_w = 0.2 (accepted in continuous time) diverges, as DESIGN.md measured.
#[test]
fn the_30_hz_80_deg_bound_86_case() {
    let b = bounds(86.0);
    let s = common::scene_sampled_loop(T_30HZ);
    let gains = largest_certified_gains(0.5, 1.1, 1.0, &b, Some(&s)).unwrap();
    let lambda_1 = 86f64.to_radians().cos();
    // Closed form: k (3 + 1.1 z_max^2 / (4 lambda_1^2)) T / z_min = lambda_1.
    let k_expected =
        lambda_1 * s.z_min_m / (T_30HZ * (3.0 + 1.1 * 0.36 / (4.0 * lambda_1 * lambda_1)));
    assert!(
        (gains.k_w - k_expected).abs() < 1e-12,
        "{} vs {k_expected}",
        gains.k_w
    );
    assert!((gains.k_w - 0.03735).abs() < 1e-5, "k = {}", gains.k_w);
    let certificate = check_gains(&gains, &b, Some(&s)).unwrap();
    assert!(certificate
        .warnings
        .iter()
        .any(|w| w.contains("within 10% of its heuristic bound")));
    // lambda_0 = lambda_1 k_w (1 - 1/1.1) / lambda_4 with lambda_4 = 1/2 (z_max < 1).
    let lambda_0 = lambda_1 * gains.k_w * (1.0 - 1.0 / 1.1) / 0.5;
    assert!((certificate.lambda_0 - lambda_0).abs() < 1e-12);
    assert!((certificate.convergence_time_s - 1e6f64.ln() / lambda_0).abs() < 1e-6);
    // About 3e4 s: the certified gains are far too slow for a 30 Hz camera at this bound.
    assert!(certificate.convergence_time_s > 2.5e4 && certificate.convergence_time_s < 3.5e4);
    let bigger = RobustGains {
        k_v: gains.k_v * 1.01,
        k_w: gains.k_w * 1.01,
        k_n1: 1.1 * minimum_k_n1(gains.k_w * 1.01, lambda_1),
    };
    assert!(matches!(
        check_gains(&bigger, &b, Some(&s)),
        Err(ControlError::SampledLoopTooFast { .. })
    ));

    // The loop: R_off 80 deg about the optical x axis, one start pose from the sampler.
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let start = common::StartSampler::default().sample(&mut rng, &common::plate(false));
    let mount = common::mount(
        80f64.to_radians(),
        &nalgebra::Vector3::x(),
        nalgebra::Vector3::zeros(),
    );
    let run =
        |gains: RobustGains, sampled: Option<SampledLoop>, seconds: f64| -> (f64, f64, bool) {
            let law = Robust25D::new(RobustConfig {
                gains,
                bounds: b,
                sampled,
                reference: ReferenceFeature::default(),
            })
            .unwrap();
            let mut ideal = IdealLoop::new(
                common::scene(&start, mount, false, false),
                Timing::ZeroOrderHold {
                    camera_period_s: T_30HZ,
                },
                Perception::Exact,
                law,
            )
            .unwrap();
            let v0 = ideal.truth().lyapunov();
            let mut failed = false;
            while ideal.time_s() < seconds {
                if ideal.step().is_err() || ideal.truth().lyapunov() > 1e3 * v0 {
                    failed = true;
                    break;
                }
            }
            (v0, ideal.truth().lyapunov(), failed)
        };
    let (v0, v_end, failed) = run(gains, Some(s), 120.0);
    assert!(!failed && v_end < v0, "certified gains: V {v0} -> {v_end}");
    // Without the check: the frozen zero-order-hold loop at m_1* = 0 (derivation in
    // `translational_loop_gain`) is stable iff h = T (3 k + k_n1 k^2 z_max^2) / z1* < 2 cos(80 deg),
    // with k_n1 = 1.1 / (4 cos^2(86 deg) k): h = 1.553 k, so k < 0.2236. Both sides of that
    // boundary behave as predicted in the full nonlinear loop.
    let predicted = 2.0 * 80f64.to_radians().cos()
        / (T_30HZ * (3.0 + 1.1 * 0.36 / (4.0 * lambda_1 * lambda_1)) / common::Z1_STAR);
    assert!((predicted - 0.2236).abs() < 1e-3, "{predicted}");
    for (k, diverges) in [(0.2, false), (0.25, true)] {
        let uncertified = RobustGains {
            k_v: k,
            k_w: k,
            k_n1: 1.1 * minimum_k_n1(k, lambda_1),
        };
        assert!(check_gains(&uncertified, &b, Some(&s)).is_err());
        let (v0, v_end, failed) = run(uncertified, None, 60.0);
        assert_eq!(failed || v_end > v0, diverges, "k = {k}: V {v0} -> {v_end}");
    }
}

#[test]
fn the_law_refuses_measurements_outside_its_validated_configuration() {
    let b = bounds(30.0);
    let s = common::scene_sampled_loop(T_30HZ);
    let gains = largest_certified_gains(0.5, 1.1, 0.9, &b, Some(&s)).unwrap();
    let law = Robust25D::new(RobustConfig {
        gains,
        bounds: b,
        sampled: Some(s),
        reference: ReferenceFeature::default(),
    })
    .unwrap();
    assert_eq!(
        law.certificate(),
        &check_gains(&gains, &b, Some(&s)).unwrap(),
        "the law keeps the certificate of its one gain check"
    );
    assert_eq!(law.validate().unwrap().warnings, law.certificate().warnings);
    let mut rng = ChaCha8Rng::seed_from_u64(6);
    let start = common::StartSampler::default().sample(&mut rng, &common::plate(false));
    // A 20 Hz camera is slower than the 30 Hz the gains were checked for.
    let mut ideal = IdealLoop::new(
        common::scene(&start, nalgebra::Isometry3::identity(), false, false),
        Timing::ZeroOrderHold {
            camera_period_s: 0.05,
        },
        Perception::Exact,
        law,
    )
    .unwrap();
    let err = ideal.step().unwrap_err().to_string();
    assert!(
        err.contains(
            "camera period 0.05 s exceeds the 0.03333333333333333 s the gains were checked for"
        ),
        "{err}"
    );
}

/// Issue 14, item 6: the fastest certified gains pass the check, and no nearby gains
/// with a higher certified rate do; a brute-force grid over the gains finds nothing
/// faster; latency slows the optimum down.
#[test]
fn the_fastest_certified_gains_pass_the_check_and_nothing_nearby_is_faster() {
    let mut rng = ChaCha8Rng::seed_from_u64(31);
    let mut previous_lambda_0 = f64::INFINITY;
    for (theta_deg, offset, latency) in [
        (86.0, 0.0, 0),
        (30.0, 0.0, 0),
        (60.0, 0.3, 0),
        (60.0, 0.3, 1),
        (60.0, 0.3, 3),
    ] {
        let b = bounds(theta_deg);
        let mut s = common::scene_sampled_loop(T_30HZ);
        s.reference_offset_max = offset;
        s.latency_frames = latency;
        let best = servo_control::fastest_certified_gains(&b, &s).unwrap();
        assert_eq!(
            check_gains(&best.gains, &b, Some(&s)).unwrap(),
            best.certificate
        );
        let lambda_0 = best.certificate.lambda_0;
        let case = format!("{theta_deg} deg, |m*| <= {offset}, d = {latency}: {best:?}");
        // Balanced rates at the optimum, on the sampled-loop bound.
        assert!(
            (best.certificate.c_v - best.certificate.c_w).abs() < 1e-9 * lambda_0,
            "{case}"
        );
        assert!(
            best.certificate.sampled.unwrap().utilization > 1.0 - 1e-8,
            "{case}"
        );
        let mut faster = 0;
        for _ in 0..2000 {
            let mut nudge = || (1e-4 * rng.random_range(-1.0..1.0f64)).exp();
            let near = RobustGains {
                k_v: best.gains.k_v * nudge(),
                k_w: best.gains.k_w * nudge(),
                k_n1: best.gains.k_n1 * nudge(),
            };
            let (c_w, c_v) =
                servo_control::robust::decay_coefficients(&near, b.theta0_max_rad.cos());
            if c_w.min(c_v) / best.certificate.lambda_4 > lambda_0 * (1.0 + 1e-9) {
                faster += 1;
                assert!(
                    check_gains(&near, &b, Some(&s)).is_err(),
                    "{case}: {near:?} passes"
                );
            }
        }
        assert!(
            faster > 100,
            "{case}: only {faster} faster neighbours tried"
        );
        // Brute force: k_w over a grid, k_n1 as a multiple of its minimum, k_v balanced
        // or not; the best accepted rate does not beat the optimum and comes close to it.
        let lambda_1 = b.theta0_max_rad.cos();
        let mut grid_best: f64 = 0.0;
        for i in 1..=60 {
            let k_w = best.gains.k_w * 3.0 * f64::from(i) / 60.0;
            for j in 1..=60 {
                let k_n1 = minimum_k_n1(k_w, lambda_1) * (1.0 + 0.2 * f64::from(j));
                for r in [0.6, 0.8, 0.9, 1.0, 1.1, 1.25] {
                    let k_v = r * best.gains.k_v * k_w / best.gains.k_w;
                    if let Ok(c) = check_gains(&RobustGains { k_v, k_w, k_n1 }, &b, Some(&s)) {
                        grid_best = grid_best.max(c.lambda_0);
                    }
                }
            }
        }
        assert!(
            grid_best <= lambda_0 * (1.0 + 1e-9),
            "{case}: grid {grid_best}"
        );
        assert!(
            grid_best > 0.9 * lambda_0,
            "{case}: grid {grid_best} vs {lambda_0}"
        );
        if theta_deg == 60.0 {
            assert!(lambda_0 < previous_lambda_0, "{case}");
            previous_lambda_0 = lambda_0;
        }
    }
}
