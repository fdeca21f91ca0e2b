//! The robustness table (issue 4): every law x R_off angle (0, 15, 30, 45, 60, 75,
//! 85 deg) x mount axis (optical x, optical z, mixed (1,1,1)/sqrt 3), in the ideal
//! kinematic loop with a zero-order hold at 30 Hz and at 120 Hz, once requiring only
//! z > 0 and once with the 640 x 480 (f = 800 px) field of view enforced (a marker
//! leaving the image ends the run as a failure). Perception is exact (the laws are
//! compared, not the vision; the vision path is checked in `tests/open_loop.rs`).
//!
//! Regenerate `docs/control-robustness.md` with
//! `cargo run --release -p servo-control --example robustness_table > docs/control-robustness.md`
//! (optional argument: poses per cell, default 6).
//!
//! Fair comparison: every law uses k_w = 0.5 except `robust-cert`, whose gains are the
//! largest certified at the camera rate; the baselines' translational gain equals the
//! robust law's translational rate at R_off = 0 near the goal, (3 k_v + k_n1 k_w^2 z_max^2) / z1*
//! for the 2 deg bound of the 0 deg row; every baseline's depth guess is 30% high.

mod common;

use std::fmt::Write;

use common::StartSampler;
use nalgebra::{Isometry3, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use servo_control::ideal_loop::{IdealLoop, Perception, Timing};
use servo_control::{
    check_gains, largest_certified_gains, minimum_k_n1, Classic25D, Controller, Ibvs,
    InteractionAt, Pbvs, ReferenceFeature, Robust25D, RobustBounds, RobustConfig, RobustGains,
};

const ANGLES_DEG: [f64; 7] = [0.0, 15.0, 30.0, 45.0, 60.0, 75.0, 85.0];
const LAWS: [&str; 7] = [
    "robust",
    "robust-cert",
    "classic",
    "ibvs-current",
    "ibvs-desired",
    "ibvs-mean",
    "pbvs",
];
const HORIZON_S: f64 = 600.0;
const K_W: f64 = 0.5;

fn axes() -> [(&'static str, Vector3<f64>); 3] {
    [
        ("optical x", Vector3::x()),
        ("optical z", Vector3::z()),
        ("mixed", Vector3::new(1.0, 1.0, 1.0).normalize()),
    ]
}

fn bound_rad(angle_deg: f64) -> f64 {
    (angle_deg + 2.0).min(89.0).to_radians()
}

fn robust_bounds(angle_deg: f64) -> RobustBounds {
    common::scene_bounds(bound_rad(angle_deg))
}

/// The robust law with k_v = k_w = 0.5 and k_n1 = 1.1 x minimum for the row's bound.
fn robust_gains(angle_deg: f64) -> RobustGains {
    RobustGains {
        k_v: K_W,
        k_w: K_W,
        k_n1: 1.1 * minimum_k_n1(K_W, bound_rad(angle_deg).cos()),
    }
}

/// Translational rate of the robust law at R_off = 0 near the goal (m_1* = 0, L_v = I):
/// z1* e_v' = -(3 k_v + k_n1 k_w^2 z_max^2) e_v.
fn matched_translational_gain() -> f64 {
    let g = robust_gains(0.0);
    let z_max = 1.2 * common::Z1_STAR;
    (3.0 * g.k_v + g.k_n1 * g.k_w * g.k_w * z_max * z_max) / common::Z1_STAR
}

fn make_law(name: &str, angle_deg: f64, period: f64) -> Box<dyn Controller> {
    let z_guess = 1.3 * common::Z1_STAR;
    let k_v = matched_translational_gain();
    let reference = ReferenceFeature::NearestDesiredPrincipalPoint;
    match name {
        "robust" => Box::new(
            Robust25D::new(RobustConfig {
                gains: robust_gains(angle_deg),
                bounds: robust_bounds(angle_deg),
                sampled: None,
                reference,
            })
            .expect("continuous-time certified"),
        ),
        "robust-cert" => {
            let s = common::scene_sampled_loop(period);
            let gains = largest_certified_gains(K_W, 1.1, 1.0, &robust_bounds(angle_deg), Some(&s))
                .expect("certifiable");
            Box::new(
                Robust25D::new(RobustConfig {
                    gains,
                    bounds: robust_bounds(angle_deg),
                    sampled: Some(s),
                    reference,
                })
                .expect("certified"),
            )
        }
        "classic" => Box::new(Classic25D {
            k_v,
            k_w: K_W,
            z1_guess_m: z_guess,
            reference,
        }),
        "pbvs" => Box::new(Pbvs {
            k_v,
            k_w: K_W,
            z1_guess_m: z_guess,
            reference,
        }),
        ibvs => Box::new(Ibvs {
            k_v,
            k_w: K_W,
            z1_guess_m: z_guess,
            reference,
            interaction: match ibvs {
                "ibvs-current" => InteractionAt::Current,
                "ibvs-desired" => InteractionAt::Desired,
                _ => InteractionAt::Mean,
            },
        }),
    }
}

#[derive(Debug, Clone, Copy)]
struct Run {
    converged: bool,
    settle_s: Option<f64>,
    final_m: f64,
    final_rad: f64,
    failure: Option<&'static str>,
}

fn run(
    law: Box<dyn Controller>,
    start: &Isometry3<f64>,
    mount: Isometry3<f64>,
    fov: bool,
    period: f64,
) -> Run {
    let mut ideal = IdealLoop::new(
        common::scene(start, mount, false, fov),
        Timing::ZeroOrderHold {
            camera_period_s: period,
        },
        Perception::Exact,
        law,
    )
    .expect("valid scene");
    let mut last_outside = 0.0;
    let mut failure = None;
    loop {
        let truth = ideal.truth();
        let (e_m, e_rad) = (truth.translation_error_m(), truth.rotation_error_rad());
        let t = ideal.time_s();
        if e_m >= 1e-3 || e_rad >= 0.1f64.to_radians() {
            last_outside = t + period;
        }
        if e_m < 1e-6 && e_rad < 1e-6 {
            break;
        }
        if t >= HORIZON_S {
            break;
        }
        if e_m > 5.0 || !e_m.is_finite() {
            failure = Some("diverged");
            break;
        }
        if let Err(e) = ideal.step() {
            failure = Some(match e {
                servo_control::ideal_loop::LoopError::FeatureLeftImage { .. } => "left image",
                servo_control::ideal_loop::LoopError::BehindCamera { .. } => "behind camera",
                _ => "law error",
            });
            break;
        }
    }
    let truth = ideal.truth();
    let (final_m, final_rad) = (truth.translation_error_m(), truth.rotation_error_rad());
    let converged = failure.is_none() && final_m < 1e-3 && final_rad < 0.1f64.to_radians();
    Run {
        converged,
        settle_s: converged.then_some(last_outside),
        final_m,
        final_rad,
        failure,
    }
}

fn main() {
    let poses = std::env::args()
        .nth(1)
        .and_then(|a| a.parse().ok())
        .unwrap_or(6usize);
    let started = std::time::Instant::now();
    let points = common::plate(false);
    let starts: Vec<Isometry3<f64>> = (0..poses)
        .map(|p| {
            StartSampler::default().sample(&mut ChaCha8Rng::seed_from_u64(9000 + p as u64), &points)
        })
        .collect();
    let mut out = String::new();
    writeln!(
        out,
        "# Robustness table: laws x mount rotation, ideal kinematic loop\n"
    )
    .unwrap();
    writeln!(
        out,
        "Generated by `cargo run --release -p servo-control --example robustness_table` ({poses} start poses per cell, \
         ChaCha8 seeds 9000.., the sampler of `examples/common/mod.rs`: translation in a 0.1 m ball, rotation up to 30 deg, \
         all markers in view with a 20 px margin). Scene: 0.2 m plate, 5 markers, z1* = 0.5 m, desired view 10 deg off the \
         plate normal; exact perception; zero-order hold at the camera rate; R_off about the axis given, t_off = 0; run until \
         the true error is below 1e-6 m and 1e-6 rad, a failure, or {HORIZON_S} s.\n"
    )
    .unwrap();
    writeln!(
        out,
        "Cell: converged % (final error < 1 mm and < 0.1 deg, no failure) / median time to stay within 1 mm and 0.1 deg (s) / \
         worst final error over the poses (mm, deg); failures: L = a marker left the image, B = behind the camera, \
         D = diverged (> 5 m), E = the law refused the measurement.\n"
    )
    .unwrap();
    writeln!(out, "## Gains\n").unwrap();
    let kv = matched_translational_gain();
    writeln!(out, "- classic, pbvs, ibvs-*: k_w = {K_W}, k_v = {kv:.4} 1/s (the robust law's rate at R_off = 0), depth guess z1* x 1.3 = {:.3} m.", 1.3 * common::Z1_STAR).unwrap();
    writeln!(out, "- robust: k_v = k_w = {K_W}, k_n1 = 1.1 / (4 cos^2(theta_0_max) k_w), z_max = 1.2 z1* = 0.6 m, theta_0_max = min(angle + 2, 89) deg; certified in continuous time; the column `sampled check` says whether the gain check accepts it at the camera rate (z_min = z1*/1.2).").unwrap();
    writeln!(out, "- robust-cert: the largest k = k_v = k_w <= {K_W} accepted by the gain check at the camera rate (same k_n1 rule, same bounds).\n").unwrap();
    writeln!(out, "| rate Hz | angle deg | robust k_n1 | robust sampled check | robust lambda_0 bound 1/s | robust-cert k_v = k_w | robust-cert k_n1 | robust-cert lambda_0 1/s | robust-cert certified time s |").unwrap();
    writeln!(out, "|---|---|---|---|---|---|---|---|---|").unwrap();
    for &rate in &[30.0, 120.0] {
        for &angle in &ANGLES_DEG {
            let g = robust_gains(angle);
            let s = common::scene_sampled_loop(1.0 / rate);
            let b = robust_bounds(angle);
            let cont = check_gains(&g, &b, None).unwrap();
            let samp = match check_gains(&g, &b, Some(&s)) {
                Ok(_) => "accepted".to_string(),
                Err(e) => match e {
                    servo_control::ControlError::SampledLoopTooFast { product, limit, .. } => {
                        format!("refused (g T = {product:.3} > {limit:.3})")
                    }
                    other => format!("refused ({other})"),
                },
            };
            let cert_gains = largest_certified_gains(K_W, 1.1, 1.0, &b, Some(&s)).unwrap();
            let cert = check_gains(&cert_gains, &b, Some(&s)).unwrap();
            writeln!(
                out,
                "| {rate} | {angle} | {:.4} | {samp} | {:.4} | {:.4} | {:.4} | {:.5} | {:.0} |",
                g.k_n1,
                cont.lambda_0,
                cert_gains.k_w,
                cert_gains.k_n1,
                cert.lambda_0,
                cert.convergence_time_s
            )
            .unwrap();
        }
    }
    // All runs, in parallel.
    let mut jobs = Vec::new();
    for &rate in &[30.0, 120.0] {
        for &fov in &[false, true] {
            for &angle in &ANGLES_DEG {
                for (ai, _) in axes().iter().enumerate() {
                    for law in LAWS {
                        for p in 0..poses {
                            jobs.push((rate, fov, angle, ai, law, p));
                        }
                    }
                }
            }
        }
    }
    let results: Vec<Run> = jobs
        .par_iter()
        .map(|&(rate, fov, angle, ai, law, p)| {
            let mount = common::mount(angle.to_radians(), &axes()[ai].1, Vector3::zeros());
            run(
                make_law(law, angle, 1.0 / rate),
                &starts[p],
                mount,
                fov,
                1.0 / rate,
            )
        })
        .collect();
    let mut index = 0;
    for &rate in &[30.0, 120.0] {
        for &fov in &[false, true] {
            writeln!(
                out,
                "\n## {rate} Hz camera, {}\n",
                if fov {
                    "640 x 480 field of view enforced"
                } else {
                    "only z > 0 required"
                }
            )
            .unwrap();
            write!(out, "| angle deg | axis |").unwrap();
            for law in LAWS {
                write!(out, " {law} |").unwrap();
            }
            writeln!(out).unwrap();
            writeln!(out, "|---|---|{}", "---|".repeat(LAWS.len())).unwrap();
            for &angle in &ANGLES_DEG {
                for (axis_name, _) in axes().iter() {
                    write!(out, "| {angle} | {axis_name} |").unwrap();
                    for _ in LAWS {
                        let cell = &results[index..index + poses];
                        index += poses;
                        let ok = cell.iter().filter(|r| r.converged).count();
                        let mut times: Vec<f64> = cell.iter().filter_map(|r| r.settle_s).collect();
                        times.sort_by(f64::total_cmp);
                        let median = if times.is_empty() {
                            "-".to_string()
                        } else {
                            format!("{:.1}", times[times.len() / 2])
                        };
                        let worst_m = cell.iter().map(|r| r.final_m).fold(0.0, f64::max);
                        let worst_deg = cell
                            .iter()
                            .map(|r| r.final_rad)
                            .fold(0.0, f64::max)
                            .to_degrees();
                        let mut fails = String::new();
                        for (code, tag) in [
                            ("left image", 'L'),
                            ("behind camera", 'B'),
                            ("diverged", 'D'),
                            ("law error", 'E'),
                        ] {
                            let n = cell.iter().filter(|r| r.failure == Some(code)).count();
                            if n > 0 {
                                write!(fails, " {n}{tag}").unwrap();
                            }
                        }
                        write!(
                            out,
                            " {:.0}% / {median} / {:.2e}, {:.2e}{fails} |",
                            100.0 * ok as f64 / poses as f64,
                            worst_m * 1e3,
                            worst_deg
                        )
                        .unwrap();
                    }
                    writeln!(out).unwrap();
                }
            }
        }
    }
    print!("{out}");
    eprintln!("done in {:.0} s", started.elapsed().as_secs_f64());
}
