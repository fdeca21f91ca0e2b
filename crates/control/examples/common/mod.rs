//! Scenes, the initial-pose rejection sampler and the envelope run shared by the
//! tests (`#[path]`-included) and the table generators of this crate.
//!
//! The scene: a square plate of side 0.2 m in the world plane z = 0 (normal +z),
//! markers at its centre (ID 0) and corners (IDs 1-4); the desired camera looks
//! at the plate centre from 0.5 m, its optical axis tilted 10 deg from the plate
//! normal (about the world x axis), so the centre marker sits on the desired
//! principal point (`m_1* = 0`, the default reference feature) and `z_1* = 0.5 m`.
//! Camera: 640 x 480 px, f = 800 px, principal point at the image centre.
//!
//! The initial-pose rejection sampler ([`StartSampler`]): the camera starts at the
//! desired pose displaced by a translation uniform in a ball of radius 0.1 m and
//! rotated (about its own centre) by an angle uniform in [0, 30 deg] about a
//! uniformly random axis; a draw is rejected unless every marker is at least
//! 0.1 m in front of the camera and inside the 640 x 480 image with a 20 px margin.
#![allow(dead_code)] // each including test uses a part

use nalgebra::{Isometry3, Point3, Rotation3, Translation3, Unit, UnitQuaternion, Vector3};
use rand::Rng;
use servo_control::ideal_loop::{IdealLoop, Perception, Scene, TargetPoint, Timing};
use servo_control::robust::translational_loop_gain;
use servo_control::{
    Evaluator, ReferenceFeature, Robust25D, RobustBounds, RobustConfig, RobustGains, SampledLoop,
    TwistHold,
};
use servo_vision::{HomographyTracker, Intrinsics, TrackerConfig};

/// A tracker for noise-free images, told so (it then resolves to round-off),
/// with `prior` and a 0.1 rad cone.
pub fn noise_free_tracker(prior: Unit<Vector3<f64>>) -> HomographyTracker {
    HomographyTracker::from_config(TrackerConfig {
        normal_cone: 0.1,
        noise_px: 1e-9,
        ..TrackerConfig::new(prior, intrinsics())
    })
    .expect("a valid prior")
}

/// Desired depth of the plate centre, m.
pub const Z1_STAR: f64 = 0.5;
/// Image size, px.
pub const IMAGE: (f64, f64) = (640.0, 480.0);

/// The robust law's bounds on this scene without a camera offset:
/// `z_max = 1.2 z1*`, `t_max = 0`.
pub fn scene_bounds(theta0_max_rad: f64) -> RobustBounds {
    RobustBounds {
        z_max_m: 1.2 * Z1_STAR,
        theta0_max_rad,
        t_max_m: 0.0,
    }
}

/// A camera of period `period_s` on this scene for the sampled-loop check:
/// depths down to `z1* / 1.2`, the reference feature at the principal point.
pub fn scene_sampled_loop(period_s: f64) -> SampledLoop {
    SampledLoop {
        camera_period_s: period_s,
        z_min_m: Z1_STAR / 1.2,
        reference_offset_max: 0.0,
        latency_frames: 0,
        hold: TwistHold::ZeroOrder,
        servos: None,
    }
}

pub fn intrinsics() -> Intrinsics {
    Intrinsics::new(800.0, 800.0, 319.5, 239.5, 0.0).expect("valid intrinsics")
}

/// The plate: centre (ID 0) and corners (IDs 1-4) of a 0.2 m square; with
/// `grid = true`, a 4 x 4 grid of 16 markers over the same square instead.
pub fn plate(grid: bool) -> Vec<TargetPoint> {
    if grid {
        (0..16)
            .map(|k| TargetPoint {
                id: k,
                position: Point3::new(
                    -0.1 + 0.2 * f64::from(k % 4) / 3.0,
                    -0.1 + 0.2 * f64::from(k / 4) / 3.0,
                    0.0,
                ),
            })
            .collect()
    } else {
        let corners = [(-0.1, -0.1), (0.1, -0.1), (0.1, 0.1), (-0.1, 0.1)];
        std::iter::once(TargetPoint {
            id: 0,
            position: Point3::origin(),
        })
        .chain(corners.iter().enumerate().map(|(k, &(x, y))| TargetPoint {
            id: k as u32 + 1,
            position: Point3::new(x, y, 0.0),
        }))
        .collect()
    }
}

/// The desired camera pose in the world (optical axis through the plate centre).
pub fn desired_camera() -> Isometry3<f64> {
    // Looking straight down: camera x = world x, y = -world y, z = -world z.
    let down = Rotation3::from_matrix_unchecked(nalgebra::Matrix3::new(
        1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, -1.0,
    ));
    let straight = Isometry3::from_parts(
        Translation3::new(0.0, 0.0, Z1_STAR),
        UnitQuaternion::from_rotation_matrix(&down),
    );
    let tilt = Isometry3::rotation(Vector3::x() * 10f64.to_radians());
    tilt * straight
}

pub fn random_unit(rng: &mut impl Rng) -> Vector3<f64> {
    loop {
        let v = Vector3::new(
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
        );
        let n = v.norm();
        if n > 0.05 && n <= 1.0 {
            return v / n;
        }
    }
}

/// The mount: camera pose in the flange frame.
pub fn mount(angle_rad: f64, axis: &Vector3<f64>, t_off: Vector3<f64>) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::from(t_off),
        UnitQuaternion::from_scaled_axis(axis.normalize() * angle_rad),
    )
}

/// The documented initial-pose rejection sampler (module docs).
#[derive(Debug, Clone, Copy)]
pub struct StartSampler {
    pub max_translation_m: f64,
    pub max_rotation_rad: f64,
    pub margin_px: f64,
    pub min_depth_m: f64,
}

impl Default for StartSampler {
    fn default() -> Self {
        Self {
            max_translation_m: 0.1,
            max_rotation_rad: 30f64.to_radians(),
            margin_px: 20.0,
            min_depth_m: 0.1,
        }
    }
}

impl StartSampler {
    /// A start camera pose (world).
    pub fn sample(&self, rng: &mut impl Rng, points: &[TargetPoint]) -> Isometry3<f64> {
        let desired = desired_camera();
        let a = intrinsics();
        loop {
            let offset = loop {
                let v = Vector3::new(
                    rng.random_range(-1.0..1.0),
                    rng.random_range(-1.0..1.0),
                    rng.random_range(-1.0..1.0),
                );
                if v.norm() <= 1.0 {
                    break v * self.max_translation_m;
                }
            };
            let angle = rng.random_range(0.0..self.max_rotation_rad);
            let axis = random_unit(rng);
            let camera = Isometry3::from_parts(
                Translation3::from(desired.translation.vector + offset),
                desired.rotation * UnitQuaternion::from_scaled_axis(axis * angle),
            );
            let visible = points.iter().all(|p| {
                let local = camera.inverse_transform_point(&p.position);
                if local.z < self.min_depth_m {
                    return false;
                }
                let px = a.normalized_to_pixel(&local.coords);
                px.x >= self.margin_px - 0.5
                    && px.x <= IMAGE.0 - 0.5 - self.margin_px
                    && px.y >= self.margin_px - 0.5
                    && px.y <= IMAGE.1 - 0.5 - self.margin_px
            });
            if visible {
                return camera;
            }
        }
    }
}

/// A scene for the ideal loop whose camera starts at `start_camera`.
pub fn scene(
    start_camera: &Isometry3<f64>,
    mount: Isometry3<f64>,
    grid: bool,
    field_of_view: bool,
) -> Scene {
    Scene {
        points: plate(grid),
        desired_camera: desired_camera(),
        mount,
        start_flange: start_camera * mount.inverse(),
        intrinsics: intrinsics(),
        image_size_px: field_of_view.then_some(IMAGE),
        truth_reference: ReferenceFeature::NearestDesiredPrincipalPoint,
    }
}

/// One case of the envelope check.
#[derive(Debug, Clone, Copy)]
pub struct EnvelopeCase {
    pub angle_deg: f64,
    pub axis: Vector3<f64>,
    pub start_camera: Isometry3<f64>,
    pub t_off: Vector3<f64>,
}

/// What one envelope run measured.
#[derive(Debug, Clone, Copy)]
pub struct EnvelopeOutcome {
    /// max over steps of V / (V(0) exp(-lambda_0 t)).
    pub worst_v_ratio: f64,
    /// max over steps of ||z|| / (sqrt(l4/l3) ||z(0)|| exp(-lambda_0 t / 2)).
    pub worst_z_ratio: f64,
    /// Time at which both true errors fell below 1e-6 (m, rad), if they did by 600 s.
    pub converged_at_s: Option<f64>,
    pub steps: usize,
    pub step_s: f64,
    pub lambda_0: f64,
    /// max over steps of h g(t) / (2 STEP_FRACTION): must stay <= 1.
    pub worst_step_use: f64,
    /// max relative |V_h - V_(h/2)| / V_(h/2) over the common instants, when checked.
    pub halving_rel: Option<f64>,
}

pub const TOLERANCE: f64 = 1e-6;
pub const HORIZON_S: f64 = 600.0;
/// Step rule: h = STEP_FRACTION / g(0), with g = max((k_v/f + k_n1 k_w^2 rho'^2) / (3 f z1*), k_w)
/// the modulus of the fastest eigenvalue of the linearized continuous-time loop at the
/// start; every step checks h g(t) <= 2 STEP_FRACTION on the current state.
///
/// Why the modulus and not its real part (the example h <= 0.1 cos(theta_0_max)/g):
/// the fast eigenvalues are g e^(+-i theta_0), and RK4's local error on a linear mode is
/// |h lambda|^5 / 120 relative, which depends on |h lambda| = h g only; at h g = 0.05
/// that is 3e-9 per step. The halving check confirms it: at 85 deg the relative change of
/// V when halving h is 1.6e-8 at h g = 0.052 and grows when h shrinks (2e-8 at
/// h g = 0.01, 5e-8 at h g = 0.002), i.e. round-off, not truncation, dominates.
pub const STEP_FRACTION: f64 = 0.05;

/// The robust law of the envelope check for a case: k_v = k_w = 0.5,
/// k_n1 = 1.1 x minimum, z_max = 1.2 z1*, theta_0_max = min(angle + 2, 89) deg,
/// t_max = ||t_off||.
pub fn envelope_law(case: &EnvelopeCase) -> Robust25D {
    let theta_max = (case.angle_deg + 2.0).min(89.0).to_radians();
    let k = 0.5;
    let gains = RobustGains {
        k_v: k,
        k_w: k,
        k_n1: 1.1 * servo_control::minimum_k_n1(k, theta_max.cos()),
    };
    let bounds = RobustBounds {
        z_max_m: 1.2 * Z1_STAR,
        theta0_max_rad: theta_max,
        t_max_m: case.t_off.norm(),
    };
    Robust25D::new(RobustConfig {
        gains,
        bounds,
        sampled: None,
        reference: ReferenceFeature::NearestDesiredPrincipalPoint,
    })
    .expect("the envelope gains satisfy the continuous-time conditions")
}

/// The continuous-time loop gain `(k_v/f + k_n1 k_w^2 rho'^2) / (3 f z_1*)` at a state,
/// from the law's configuration and the true `z_1*` (via the sampled-loop formula with
/// the current `|m_1|` and `z_min = z_1*`).
fn loop_gain_now(law: &Robust25D, m_norm: f64, alpha: f64) -> f64 {
    let c = law.config();
    let bounds = RobustBounds {
        t_max_m: alpha * c.bounds.t_max_m,
        ..c.bounds
    };
    let sampled = SampledLoop {
        camera_period_s: 1.0,
        z_min_m: Z1_STAR,
        reference_offset_max: m_norm,
        latency_frames: 0,
        hold: TwistHold::ZeroOrder,
        servos: None,
    };
    translational_loop_gain(&c.gains, &bounds, &sampled).max(c.gains.k_w)
}

fn run_once(
    case: &EnvelopeCase,
    step_s: f64,
    record_every: usize,
) -> Result<(EnvelopeOutcome, Vec<f64>), String> {
    let law = envelope_law(case);
    let gains = law.config().gains;
    let bounds = law.config().bounds;
    let limit = 2.0 * STEP_FRACTION;
    let mount = mount(case.angle_deg.to_radians(), &case.axis, case.t_off);
    let scene = scene(&case.start_camera, mount, false, false);
    let mut ideal = IdealLoop::new(scene, Timing::Continuous { step_s }, Perception::Exact, law)
        .map_err(|e| e.to_string())?;
    let mut evaluator = Evaluator::for_robust_law(&gains, &bounds, &ideal.truth());
    let lambda_0 = evaluator
        .envelope()
        .ok_or_else(|| format!("assumptions violated: {:?}", evaluator.assumptions()))?
        .lambda_0;
    let mut out = EnvelopeOutcome {
        worst_v_ratio: 0.0,
        worst_z_ratio: 0.0,
        converged_at_s: None,
        steps: 0,
        step_s,
        lambda_0,
        worst_step_use: 0.0,
        halving_rel: None,
    };
    let mut recorded = Vec::new();
    loop {
        let truth = ideal.truth();
        let eval = evaluator.observe(ideal.time_s(), &truth);
        if !eval.assumptions.expect("bounds given").all() {
            return Err(format!("assumptions violated: {:?}", eval.assumptions));
        }
        let v_env = eval.lyapunov_envelope.expect("robust");
        let z_env = eval.z_envelope.expect("robust");
        out.worst_v_ratio = out.worst_v_ratio.max(eval.lyapunov / v_env);
        out.worst_z_ratio = out.worst_z_ratio.max(eval.z_norm / z_env);
        if out.steps.is_multiple_of(record_every) {
            recorded.push(eval.lyapunov);
        }
        if eval.translation_error_m < TOLERANCE && eval.rotation_error_rad < TOLERANCE {
            out.converged_at_s = Some(eval.time_s);
            break;
        }
        if eval.time_s >= HORIZON_S {
            break;
        }
        let p = truth.reference_point;
        let q = truth.reference_point_desired;
        let m_norm = (p.x / p.z).hypot(p.y / p.z);
        let g = loop_gain_now(ideal.controller(), m_norm, q.z / p.z);
        out.worst_step_use = out.worst_step_use.max(step_s * g / limit);
        ideal.step().map_err(|e| e.to_string())?;
        out.steps += 1;
    }
    Ok((out, recorded))
}

/// The step of a case (see [`STEP_FRACTION`]).
pub fn envelope_step(case: &EnvelopeCase) -> f64 {
    let law = envelope_law(case);
    let mount = mount(case.angle_deg.to_radians(), &case.axis, case.t_off);
    let truth = servo_control::Truth::from_poses(
        &case.start_camera,
        &desired_camera(),
        &plate(false)[0].position,
        &mount,
    );
    let p = truth.reference_point;
    let m_norm = (p.x / p.z).hypot(p.y / p.z);
    let g = loop_gain_now(&law, m_norm, Z1_STAR / p.z);
    STEP_FRACTION / g
}

/// Runs a case; with `halving`, runs it again at half the step and compares V at the
/// common instants (only up to the coarse run's end).
pub fn run_envelope(case: &EnvelopeCase, halving: bool) -> Result<EnvelopeOutcome, String> {
    let h = envelope_step(case);
    let (mut out, coarse) = run_once(case, h, 1)?;
    if halving {
        let (_, fine) = run_once(case, 0.5 * h, 2)?;
        let rel = coarse
            .iter()
            .zip(&fine)
            .map(|(a, b)| ((a - b) / b).abs())
            .fold(0.0, f64::max);
        out.halving_rel = Some(rel);
    }
    Ok(out)
}
