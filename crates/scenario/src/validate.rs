//! Validation: the flat [`Scenario`] becomes a typed [`Config`], once.
//!
//! Every range is checked here, with an error naming the dotted key, the value
//! and what is allowed. The controller is built and its own check run here too
//! (the robust law's gain check), so `servo scenario check` and `servo run`
//! accept and refuse the same files; the law's warnings travel in
//! [`Config::warnings`]. Nothing here looks at the simulator's truth beyond the
//! user's own numbers: the true mount is a scenario value like any other, and
//! whether the law's assumptions hold for it is judged after the run.

use std::path::Path;

use nalgebra::{Isometry3, Translation3, Unit, UnitQuaternion, Vector2, Vector3};
use servo_control::{
    Classic25D, Ibvs, InteractionAt, Pbvs, ReferenceFeature, Robust25D, RobustBounds, RobustConfig,
    RobustGains, SampledLoop, TwistHold,
};
use servo_dynamics::{BacksteppingGains, BacksteppingRates};
use servo_kinematics::Damping;
use servo_vision::apriltag::{tag_corners, TAG36H11_COUNT};
use servo_vision::{CameraModel, Distortion, Intrinsics, PALETTE};

use crate::config::{
    BacksteppingControl, BelievedDynamics, CameraConfig, Config, ControllerConfig, ConvergenceRule,
    Defocus, ImageFormation, Imperfections, Law, Lighting, Payload, PhysicsConfig, Placement,
    RobotFiles, ServoConfig, ShotNoise, SingularityRule, TagLayout, TargetConfig, TorqueControl,
    TrueTolerance, VisionConfig,
};
use crate::schema::{self, FeatureMode, LawName, MarkerKind, Mode, Scenario, TorqueLaw};
use crate::{invalid, ScenarioError};

/// Longest servo time budget, `duration_s`: one day of simulated time. Memory
/// does not grow with it; the bound keeps a typo (`3.6e9`) from running for ever.
pub const MAX_DURATION_S: f64 = 86_400.0;
/// Most frames averaged into p*, `teach_frames`: every frame's pixels are kept
/// until the average, so this bounds the teach phase's memory.
pub const MAX_TEACH_FRAMES: usize = 10_000;
/// Longest settle at each configuration, `servo.settle_s`.
pub const MAX_SETTLE_S: f64 = 600.0;
/// Most frames in the convergence window (`stop.hold_max_s` times
/// `camera.rate_hz`): the window keeps every frame's cumulative sums, about
/// 1 KB a frame, so this is about 150 MB.
pub const MAX_WINDOW_FRAMES: f64 = 150_000.0;
/// Most features on the target, `target.features_m`: vision's cost per frame
/// and the distinctness check grow with their number.
pub const MAX_FEATURES: usize = 256;
/// Largest image side, `camera.width_px` and `camera.height_px` (a rendered
/// frame of 8192 x 8192 px is 200 MB of RGB).
pub const MAX_IMAGE_SIDE_PX: u32 = 8192;

/// Checks every range of `scenario` and resolves it into a [`Config`];
/// relative robot paths are taken from `base_dir`.
pub fn validate(scenario: &Scenario, base_dir: &Path) -> Result<Config, ScenarioError> {
    let s = scenario;
    check("name", !s.name.trim().is_empty(), || {
        "is empty; allowed: a non-empty name".into()
    })?;
    run_length(s)?;
    let physics = physics(&s.physics)?;
    let camera = camera(&s.camera, &s.physics)?;
    let target = target(&s.target)?;
    if camera.features == FeatureMode::Rendered {
        rendered_target(&s.target)?;
    }
    let lighting = s.lighting.as_ref().map(lighting).transpose()?;
    check(
        "lighting",
        lighting.is_none() || camera.features == FeatureMode::Rendered,
        || {
            "applies to rendered images only; remove the [lighting] table, or set camera.features = \"rendered\"".into()
        },
    )?;
    let (payload, torque, believed_dynamics) = dynamics(s)?;
    let desired = placement("desired", &s.desired)?;
    let initial = placement("initial", &s.initial)?;
    let mut warnings = Vec::new();
    let period = camera.steps_per_frame as f64 * physics.dt_s;
    let controller = controller(
        &s.controller,
        target.features.len(),
        SampledCamera {
            period_s: period,
            latency_frames: certify_latency_frames(&s.controller)?,
            hold: if torque.is_some_and(|t| t.law == TorqueLaw::Backstepping) {
                TwistHold::Ramp
            } else {
                TwistHold::ZeroOrder
            },
        },
        &mut warnings,
    )?;
    let torque = torque
        .map(|t| backstepping(s, t, &controller.law))
        .transpose()?;
    let validation = controller.law.controller().validate().map_err(|e| {
        invalid(
            &format!("controller ({})", controller.name()),
            e.to_string(),
        )
    })?;
    let (convergence, singularity) = stop(&s.stop, s.camera.rate_hz, &s.vision, s.teach_frames)?;
    let law = controller.name();
    Ok(Config {
        name: s.name.clone(),
        description: s.description.clone(),
        seed: s.seed,
        duration_s: s.duration_s,
        teach_frames: s.teach_frames,
        mode: s.mode,
        robot: robot(&s.robot, base_dir)?,
        camera,
        mount: mount(&s.mount)?,
        target,
        desired,
        initial,
        controller,
        physics,
        servo: servo(&s.servo)?,
        ik: Damping::new(s.ik.sigma_threshold, s.ik.lambda_max)
            .map_err(|e| invalid("ik", e.to_string()))?,
        vision: vision(&s.vision, &camera)?,
        convergence,
        singularity,
        evaluation: evaluation(&s.evaluation)?,
        lighting,
        payload,
        torque,
        believed_dynamics,
        warnings: warnings
            .into_iter()
            .chain(
                validation
                    .warnings
                    .into_iter()
                    .map(|w| controller_warning(law, &w)),
            )
            .collect(),
    })
}

fn check(key: &str, ok: bool, message: impl FnOnce() -> String) -> Result<(), ScenarioError> {
    if ok {
        Ok(())
    } else {
        Err(invalid(key, message()))
    }
}

fn positive(key: &str, value: f64) -> Result<(), ScenarioError> {
    check(key, value.is_finite() && value > 0.0, || {
        format!("{value} is out of range; allowed: a finite number > 0")
    })
}

fn non_negative(key: &str, value: f64) -> Result<(), ScenarioError> {
    check(key, value.is_finite() && value >= 0.0, || {
        format!("{value} is out of range; allowed: a finite number >= 0")
    })
}

fn probability(key: &str, value: f64) -> Result<(), ScenarioError> {
    check(key, (0.0..1.0).contains(&value), || {
        format!("{value} is out of range; allowed: 0 <= p < 1")
    })
}

fn finite_all(key: &str, values: &[f64]) -> Result<(), ScenarioError> {
    check(key, values.iter().all(|v| v.is_finite()), || {
        format!("{values:?} contains a non-finite number; allowed: finite numbers")
    })
}

fn unit_axis(key: &str, axis: &[f64; 3]) -> Result<Unit<Vector3<f64>>, ScenarioError> {
    finite_all(key, axis)?;
    let axis = Vector3::from(*axis);
    check(key, axis.norm() > 1e-9, || {
        format!(
            "{:?} has zero length; allowed: any non-zero direction",
            [axis.x, axis.y, axis.z]
        )
    })?;
    Ok(Unit::new_normalize(axis))
}

fn angle_deg(key: &str, value: f64) -> Result<f64, ScenarioError> {
    check(key, value.is_finite() && value.abs() <= 180.0, || {
        format!("{value} is out of range; allowed: -180 ..= 180")
    })?;
    Ok(value.to_radians())
}

fn robot(r: &schema::RobotSpec, base_dir: &Path) -> Result<RobotFiles, ScenarioError> {
    let resolve = |path: &Path| {
        if path.is_absolute() {
            path.to_path_buf()
        } else {
            base_dir.join(path)
        }
    };
    let xacro = r.file.extension().is_some_and(|ext| ext == "xacro");
    check("robot.xacro_args", xacro || r.xacro_args.is_empty(), || {
        format!(
            "are given, but robot.file `{}` is not a .xacro file; allowed: arguments only for a .xacro file (remove robot.xacro_args)",
            r.file.display()
        )
    })?;
    for name in r.xacro_args.keys() {
        check(
            "robot.xacro_args",
            !name.is_empty() && !name.contains(":=") && !name.contains(char::is_whitespace),
            || {
                format!("`{name}` is not an argument name; allowed: a name without spaces or `:=`, as in <xacro:arg name=\"...\"/>")
            },
        )?;
    }
    Ok(RobotFiles {
        file: resolve(&r.file),
        package_paths: r.package_paths.iter().map(|p| resolve(p)).collect(),
        xacro_args: r
            .xacro_args
            .iter()
            .map(|(name, value)| (name.clone(), value.clone()))
            .collect(),
        base_link: r.base_link.clone(),
        tip_link: r.tip_link.clone(),
    })
}

fn physics(p: &schema::PhysicsSpec) -> Result<PhysicsConfig, ScenarioError> {
    check(
        "physics.rate_hz",
        p.rate_hz.is_finite() && (100.0..=20_000.0).contains(&p.rate_hz),
        || format!("{} is out of range; allowed: 100 ..= 20000", p.rate_hz),
    )?;
    check(
        "physics.solver_iterations",
        (1..=16).contains(&p.solver_iterations),
        || format!("{} is out of range; allowed: 1 ..= 16", p.solver_iterations),
    )?;
    non_negative("physics.gravity_m_s2", p.gravity_m_s2)?;
    Ok(PhysicsConfig {
        dt_s: 1.0 / p.rate_hz,
        solver_iterations: p.solver_iterations,
        gravity_m_s2: p.gravity_m_s2,
    })
}

fn camera(c: &schema::CameraSpec, p: &schema::PhysicsSpec) -> Result<CameraConfig, ScenarioError> {
    image_geometry(c)?;
    let steps = steps_per_frame(c, p)?;
    check("camera.latency_frames", c.latency_frames <= 30, || {
        format!("{} is out of range; allowed: 0 ..= 30", c.latency_frames)
    })?;
    probability("camera.drop_probability", c.drop_probability)?;
    non_negative("camera.noise_px", c.noise_px)?;
    probability("camera.outlier_probability", c.outlier_probability)?;
    positive("camera.outlier_px", c.outlier_px)?;
    let intrinsics = Intrinsics::new(c.fx_px, c.fy_px, c.cx_px, c.cy_px, 0.0)
        .map_err(|e| invalid("camera", e.to_string()))?;
    let distortion = lens("camera.distortion", &c.distortion)?;
    invertible_over_image(
        "camera.distortion",
        &CameraModel::new(intrinsics, distortion),
        c.width_px,
        c.height_px,
    )?;
    non_negative("camera.intensity_noise", c.intensity_noise)?;
    feature_mode_keys(c)?;
    let shot_noise = shot_noise(c)?;
    let formation = formation(c, steps / p.rate_hz)?;
    Ok(CameraConfig {
        intrinsics,
        distortion,
        features: c.features,
        intensity_noise: c.intensity_noise,
        shot_noise,
        formation,
        width_px: c.width_px,
        height_px: c.height_px,
        steps_per_frame: steps.round() as usize,
        imperfections: Imperfections {
            noise_px: c.noise_px,
            quantize: c.quantize,
            outlier_probability: c.outlier_probability,
            outlier_px: c.outlier_px,
            drop_probability: c.drop_probability,
            latency_frames: c.latency_frames,
        },
    })
}

/// The intrinsics' and the image size's ranges.
fn image_geometry(c: &schema::CameraSpec) -> Result<(), ScenarioError> {
    positive("camera.fx_px", c.fx_px)?;
    positive("camera.fy_px", c.fy_px)?;
    for (key, side) in [
        ("camera.width_px", c.width_px),
        ("camera.height_px", c.height_px),
    ] {
        check(key, (2..=MAX_IMAGE_SIDE_PX).contains(&side), || {
            format!("{side} is out of range; allowed: 2 ..= {MAX_IMAGE_SIDE_PX}")
        })?;
    }
    let (w, h) = (f64::from(c.width_px), f64::from(c.height_px));
    check(
        "camera.cx_px",
        c.cx_px.is_finite() && c.cx_px >= 0.0 && c.cx_px <= w - 1.0,
        || {
            format!(
                "{} is out of range; allowed: 0 ..= width_px - 1 = {}",
                c.cx_px,
                w - 1.0
            )
        },
    )?;
    check(
        "camera.cy_px",
        c.cy_px.is_finite() && c.cy_px >= 0.0 && c.cy_px <= h - 1.0,
        || {
            format!(
                "{} is out of range; allowed: 0 ..= height_px - 1 = {}",
                c.cy_px,
                h - 1.0
            )
        },
    )?;
    Ok(())
}

/// Physics steps per camera frame: a whole number by the rule checked here.
fn steps_per_frame(c: &schema::CameraSpec, p: &schema::PhysicsSpec) -> Result<f64, ScenarioError> {
    positive("camera.rate_hz", c.rate_hz)?;
    let steps = p.rate_hz / c.rate_hz;
    check(
        "camera.rate_hz",
        steps >= 1.0 && (steps - steps.round()).abs() < 1e-9,
        || {
            format!(
                "{} Hz is not a whole number of physics steps at physics.rate_hz = {}; allowed: physics.rate_hz / n for a whole n >= 1 (e.g. {}, {}, {})",
                c.rate_hz,
                p.rate_hz,
                p.rate_hz / 10.0,
                p.rate_hz / 20.0,
                p.rate_hz / 40.0
            )
        },
    )?;
    Ok(steps)
}

/// `full_well_e` and `gain_e_per_dn`: both positive (shot noise), or both 0.
fn shot_noise(c: &schema::CameraSpec) -> Result<Option<ShotNoise>, ScenarioError> {
    non_negative("camera.full_well_e", c.full_well_e)?;
    non_negative("camera.gain_e_per_dn", c.gain_e_per_dn)?;
    match (c.full_well_e > 0.0, c.gain_e_per_dn > 0.0) {
        (false, false) => Ok(None),
        (true, true) => Ok(Some(ShotNoise {
            full_well_e: c.full_well_e,
            gain_e_per_dn: c.gain_e_per_dn,
        })),
        (true, false) => Err(invalid(
            "camera.gain_e_per_dn",
            format!(
                "is required with camera.full_well_e = {}: the electrons per DN of the sensor's conversion gain (a typical machine-vision camera: full well / 255)",
                c.full_well_e
            ),
        )),
        (false, true) => Err(invalid(
            "camera.full_well_e",
            format!(
                "is required with camera.gain_e_per_dn = {}: the sensor's full-well capacity, electrons (or set both to 0 for no shot noise)",
                c.gain_e_per_dn
            ),
        )),
    }
}

/// The exposure, the defocus (`aperture_mm` and `focus_distance_m`, both
/// positive or both 0) and the vignetting, for a camera of `period_s`.
fn formation(c: &schema::CameraSpec, period_s: f64) -> Result<ImageFormation, ScenarioError> {
    check(
        "camera.exposure_s",
        c.exposure_s.is_finite() && (0.0..=period_s + 1e-12).contains(&c.exposure_s),
        || {
            format!(
                "{} is out of range; allowed: 0 ..= {period_s} s (the camera period: an exposure ends before the next one starts)",
                c.exposure_s
            )
        },
    )?;
    non_negative("camera.aperture_mm", c.aperture_mm)?;
    non_negative("camera.focus_distance_m", c.focus_distance_m)?;
    let defocus = match (c.aperture_mm > 0.0, c.focus_distance_m > 0.0) {
        (false, false) => None,
        (true, true) => Some(Defocus {
            aperture_m: c.aperture_mm * 1e-3,
            focus_distance_m: c.focus_distance_m,
        }),
        (true, false) => {
            return Err(invalid(
                "camera.focus_distance_m",
                format!(
                    "is required with camera.aperture_mm = {}: the depth the lens is focused at, m (the taught distance, say)",
                    c.aperture_mm
                ),
            ))
        }
        (false, true) => {
            return Err(invalid(
                "camera.aperture_mm",
                format!(
                    "is required with camera.focus_distance_m = {}: the aperture diameter, mm (focal length over f-number; or set both to 0 for a pinhole)",
                    c.focus_distance_m
                ),
            ))
        }
    };
    check(
        "camera.corner_illumination",
        c.corner_illumination > 0.0 && c.corner_illumination <= 1.0,
        || {
            format!(
                "{} is out of range; allowed: 0 < corner_illumination <= 1 (1 = no vignetting)",
                c.corner_illumination
            )
        },
    )?;
    Ok(ImageFormation {
        exposure_s: c.exposure_s,
        defocus,
        corner_illumination: c.corner_illumination,
    })
}

/// `duration_s` and `teach_frames` within their bounds.
fn run_length(s: &Scenario) -> Result<(), ScenarioError> {
    check(
        "duration_s",
        s.duration_s.is_finite() && s.duration_s > 0.0 && s.duration_s <= MAX_DURATION_S,
        || {
            format!(
                "{} is out of range; allowed: 0 < duration_s <= {MAX_DURATION_S} s (one day; split a longer study into runs)",
                s.duration_s
            )
        },
    )?;
    check(
        "teach_frames",
        (1..=MAX_TEACH_FRAMES).contains(&s.teach_frames),
        || {
            format!(
                "{} is out of range; allowed: 1 ..= {MAX_TEACH_FRAMES} (300 or more averages the noise out)",
                s.teach_frames
            )
        },
    )
}

/// `[payload]`, `[torque]` and `[dynamics.believed]`: masses, offsets and
/// scales finite (masses >= 0, scales and the gain > 0); `[torque]` only with
/// `mode = "torque"`, where it defaults; the believed payload defaults to the
/// true one, key by key.
fn dynamics(
    s: &Scenario,
) -> Result<(Option<Payload>, Option<TorqueControl>, BelievedDynamics), ScenarioError> {
    let payload = s
        .payload
        .as_ref()
        .map(|p| {
            non_negative("payload.mass_kg", p.mass_kg)?;
            finite_all("payload.offset_m", &p.offset_m)?;
            Ok(Payload {
                mass_kg: p.mass_kg,
                offset_m: Vector3::from(p.offset_m),
            })
        })
        .transpose()?;
    check(
        "torque",
        s.torque.is_none() || s.mode == Mode::Torque,
        || {
            "applies to mode = \"torque\" only; remove the [torque] table, or set mode = \"torque\""
                .into()
        },
    )?;
    let torque = (s.mode == Mode::Torque)
        .then(|| {
            let t = s.torque.clone().unwrap_or_default();
            positive("torque.tracking_gain_per_s", t.tracking_gain_per_s)?;
            non_negative("torque.integral_gain_per_s", t.integral_gain_per_s)?;
            for (key, given) in [
                ("torque.coupling_damping_s", t.coupling_damping_s.is_some()),
                ("torque.energy_scale_j", t.energy_scale_j.is_some()),
            ] {
                check(key, !given || t.law == TorqueLaw::Backstepping, || {
                    "applies to law = \"backstepping\" only; remove it".into()
                })?;
            }
            Ok(TorqueControl {
                law: t.law,
                tracking_gain_per_s: t.tracking_gain_per_s,
                integral_gain_per_s: t.integral_gain_per_s,
                backstepping: None,
            })
        })
        .transpose()?;
    let believed = s.dynamics.clone().unwrap_or_default().believed;
    positive("dynamics.believed.mass_scale", believed.mass_scale)?;
    positive("dynamics.believed.inertia_scale", believed.inertia_scale)?;
    let mass_kg = believed
        .payload_mass_kg
        .or(payload.map(|p| p.mass_kg))
        .unwrap_or(0.0);
    non_negative("dynamics.believed.payload_mass_kg", mass_kg)?;
    let offset = believed
        .payload_offset_m
        .unwrap_or(s.payload.as_ref().map_or([0.0; 3], |p| p.offset_m));
    finite_all("dynamics.believed.payload_offset_m", &offset)?;
    let believed_dynamics = BelievedDynamics {
        mass_scale: believed.mass_scale,
        inertia_scale: believed.inertia_scale,
        payload: (mass_kg > 0.0).then(|| Payload {
            mass_kg,
            offset_m: Vector3::from(offset),
        }),
    };
    Ok((payload, torque, believed_dynamics))
}

/// `law = "backstepping"`: the robust law's own extension, so it needs that
/// law; `coupling_damping_s` given and above the least its proof allows for
/// the robust law's certified rates (docs/control-backstepping.md).
fn backstepping(
    s: &Scenario,
    torque: TorqueControl,
    law: &Law,
) -> Result<TorqueControl, ScenarioError> {
    if torque.law != TorqueLaw::Backstepping {
        return Ok(torque);
    }
    let Law::Robust(robust) = law else {
        return Err(invalid(
            "torque.law",
            "\"backstepping\" extends the robust law and needs controller.name = \"robust\"; \
             use law = \"computed-torque\" with the other laws",
        ));
    };
    let spec = s.torque.as_ref();
    let k_d = spec.and_then(|t| t.coupling_damping_s).ok_or_else(|| {
        invalid(
            "torque.coupling_damping_s",
            "is required by law = \"backstepping\"; allowed: a number of seconds above \
             max(1/(4 c_w), 1/(6 c_v)) of the robust law's certificate",
        )
    })?;
    let e_0 = spec.and_then(|t| t.energy_scale_j).ok_or_else(|| {
        invalid(
            "torque.energy_scale_j",
            "is required by law = \"backstepping\"; allowed: a number of joules > 0 \
             (docs/control-backstepping.md, \"The energy scale\")",
        )
    })?;
    positive("torque.energy_scale_j", e_0)?;
    let gains = BacksteppingGains {
        tracking_gain_per_s: torque.tracking_gain_per_s,
        coupling_damping_s: k_d,
        energy_scale_j: e_0,
    };
    let certificate = robust.certificate();
    let rates = BacksteppingRates::new(
        certificate.c_w,
        certificate.c_v,
        certificate.lambda_4,
        &gains,
    )
    .map_err(|e| invalid("torque.coupling_damping_s", e.to_string()))?;
    Ok(TorqueControl {
        backstepping: Some(BacksteppingControl { gains, rates }),
        ..torque
    })
}

/// `[lighting]`: strengths finite and >= 0, some light, a direction.
fn lighting(l: &schema::LightingSpec) -> Result<Lighting, ScenarioError> {
    non_negative("lighting.ambient", l.ambient)?;
    non_negative("lighting.directional", l.directional)?;
    non_negative("lighting.camera_light", l.camera_light)?;
    let directional_direction =
        unit_axis("lighting.directional_direction", &l.directional_direction)?;
    check(
        "lighting",
        l.ambient + l.directional + l.camera_light > 0.0,
        || {
            "has no light (ambient, directional and camera_light all 0): the plate would be black; give one of them a strength, or remove the table for even light".into()
        },
    )?;
    Ok(Lighting {
        ambient: l.ambient,
        directional: l.directional,
        directional_direction,
        camera_light: l.camera_light,
    })
}

/// The keys that belong to one feature mode are left unset in the other.
fn feature_mode_keys(c: &schema::CameraSpec) -> Result<(), ScenarioError> {
    match c.features {
        FeatureMode::Projected => {
            for (key, unset) in [
                ("camera.intensity_noise", c.intensity_noise == 0.0),
                ("camera.full_well_e", c.full_well_e == 0.0),
                ("camera.gain_e_per_dn", c.gain_e_per_dn == 0.0),
                ("camera.exposure_s", c.exposure_s == 0.0),
                ("camera.aperture_mm", c.aperture_mm == 0.0),
                ("camera.focus_distance_m", c.focus_distance_m == 0.0),
                ("camera.corner_illumination", c.corner_illumination == 1.0),
            ] {
                check(key, unset, || {
                    "applies to rendered images only; allowed: its default (0; 1 for corner_illumination) with camera.features = \"projected\" (set camera.features = \"rendered\", or camera.noise_px for pixel noise)".into()
                })?;
            }
        }
        FeatureMode::Rendered => {
            for (key, unset) in [
                ("camera.noise_px", c.noise_px == 0.0),
                ("camera.quantize", !c.quantize),
                ("camera.outlier_probability", c.outlier_probability == 0.0),
            ] {
                check(key, unset, || {
                    "applies to projected features only; with camera.features = \"rendered\" the detector measures the points: set it to 0 (false), and camera.intensity_noise for sensor noise".into()
                })?;
            }
        }
    }
    Ok(())
}

fn mount(m: &schema::MountSpec) -> Result<Isometry3<f64>, ScenarioError> {
    let axis = unit_axis("mount.axis", &m.axis)?;
    let angle = angle_deg("mount.angle_deg", m.angle_deg)?;
    finite_all("mount.translation_m", &m.translation_m)?;
    Ok(Isometry3::from_parts(
        Translation3::from(Vector3::from(m.translation_m)),
        UnitQuaternion::from_axis_angle(&axis, angle),
    ))
}

fn target(t: &schema::TargetSpec) -> Result<TargetConfig, ScenarioError> {
    finite_all("target.position_m", &t.position_m)?;
    finite_all("target.rpy_deg", &t.rpy_deg)?;
    positive("target.size_m", t.size_m)?;
    positive("target.thickness_m", t.thickness_m)?;
    // A tag brings four features, its corners: one tag is enough.
    let least = match t.markers {
        MarkerKind::Discs => 4,
        MarkerKind::Apriltag => 1,
    };
    check(
        "target.features_m",
        (least..=MAX_FEATURES).contains(&t.features_m.len()),
        || {
            format!(
                "has {} features; allowed: >= {least} and <= {MAX_FEATURES} coplanar features (tag centres with target.markers = \"apriltag\")",
                t.features_m.len()
            )
        },
    )?;
    let half = t.size_m / 2.0;
    for (i, f) in t.features_m.iter().enumerate() {
        check(
            &format!("target.features_m[{i}]"),
            f.iter().all(|v| v.is_finite() && v.abs() <= half),
            || format!("{f:?} lies off the plate; allowed: |x|, |y| <= size_m / 2 = {half}"),
        )?;
        for (j, g) in t.features_m[..i].iter().enumerate() {
            check(
                &format!("target.features_m[{i}]"),
                (f[0] - g[0]).hypot(f[1] - g[1]) > 1e-6,
                || format!("coincides with features_m[{j}]; allowed: distinct features"),
            )?;
        }
    }
    // Tags' corners span their squares wherever their centres lie.
    check(
        "target.features_m",
        t.markers == MarkerKind::Apriltag || !collinear(&t.features_m),
        || {
            "all features lie on one line; allowed: features spanning the plate, not all on one line"
                .into()
        },
    )?;
    let [r, p, y] = t.rpy_deg.map(f64::to_radians);
    let tags = match t.markers {
        MarkerKind::Discs => {
            check("target.tag_ids", t.tag_ids.is_empty(), || {
                "applies to target.markers = \"apriltag\" only; remove it, or set target.markers = \"apriltag\"".into()
            })?;
            None
        }
        MarkerKind::Apriltag => Some(tag_layout(t)?),
    };
    let features = match &tags {
        None => t
            .features_m
            .iter()
            .map(|f| Vector3::new(f[0], f[1], 0.0))
            .collect(),
        Some(layout) => layout
            .tags
            .iter()
            .flat_map(|(_, centre)| tag_corners(centre, layout.side_m))
            .map(|c| c.push(0.0))
            .collect(),
    };
    Ok(TargetConfig {
        pose: Isometry3::from_parts(
            Translation3::from(Vector3::from(t.position_m)),
            UnitQuaternion::from_euler_angles(r, p, y),
        ),
        size_m: t.size_m,
        thickness_m: t.thickness_m,
        features,
        marker_radius_m: t.marker_radius_m,
        tags,
    })
}

/// `target.markers = "apriltag"`: a tag36h11 tag centred at each entry of
/// `features_m`, its black square of `tag_side_m`, its IDs `tag_ids` (0, 1,
/// ... by default), each tag with its white ring wholly on the plate and
/// apart from the others.
fn tag_layout(t: &schema::TargetSpec) -> Result<TagLayout, ScenarioError> {
    positive("target.tag_side_m", t.tag_side_m)?;
    let ids: Vec<u16> = if t.tag_ids.is_empty() {
        (0..t.features_m.len() as u16).collect()
    } else {
        t.tag_ids.clone()
    };
    check("target.tag_ids", ids.len() == t.features_m.len(), || {
        format!(
            "has {} IDs for {} tags (features_m); allowed: one ID per tag, or none for 0, 1, 2, ...",
            ids.len(),
            t.features_m.len()
        )
    })?;
    for (i, &id) in ids.iter().enumerate() {
        check("target.tag_ids", usize::from(id) < TAG36H11_COUNT, || {
            format!(
                "{id} is not a tag36h11 ID; allowed: 0 to {}",
                TAG36H11_COUNT - 1
            )
        })?;
        check("target.tag_ids", !ids[..i].contains(&id), || {
            format!(
                "{id} appears twice; allowed: distinct IDs (the detector tells tags apart by them)"
            )
        })?;
    }
    // With its white ring a tag is 10/8 of its black square.
    let (whole, half) = (t.tag_side_m * 1.25, t.size_m / 2.0);
    for (i, f) in t.features_m.iter().enumerate() {
        check(
            "target.tag_side_m",
            f[0].abs() + whole / 2.0 <= half && f[1].abs() + whole / 2.0 <= half,
            || {
                format!("{}: the tag at features_m[{i}] = {f:?} overhangs the plate; allowed: tags with their white ring wholly on the plate (|x|, |y| + 0.625 tag_side_m <= size_m / 2 = {half})", t.tag_side_m)
            },
        )?;
        for (j, g) in t.features_m[..i].iter().enumerate() {
            check(
                "target.tag_side_m",
                (f[0] - g[0]).abs() >= whole || (f[1] - g[1]).abs() >= whole,
                || {
                    format!("{}: the tags at features_m[{j}] and features_m[{i}] overlap (white rings included); allowed: tags 1.25 tag_side_m apart in x or y", t.tag_side_m)
                },
            )?;
        }
    }
    check(
        "target.features_m",
        4 * t.features_m.len() <= MAX_FEATURES,
        || {
            format!(
                "has {} tags, {} corners; allowed: at most {MAX_FEATURES} features",
                t.features_m.len(),
                4 * t.features_m.len()
            )
        },
    )?;
    Ok(TagLayout {
        side_m: t.tag_side_m,
        tags: ids
            .into_iter()
            .zip(t.features_m.iter().map(|f| Vector2::new(f[0], f[1])))
            .collect(),
    })
}

/// A rendered target: at most one marker per palette colour, discs of
/// `marker_radius_m` wholly on the plate and apart from each other.
fn rendered_target(t: &schema::TargetSpec) -> Result<(), ScenarioError> {
    if t.markers == MarkerKind::Apriltag {
        return Ok(()); // the tags' layout is checked with the target
    }
    check(
        "target.features_m",
        t.features_m.len() <= PALETTE.len(),
        || {
            format!(
            "has {} features; allowed with camera.features = \"rendered\": at most {} (the detector tells markers apart by the {} colours of its palette)",
            t.features_m.len(),
            PALETTE.len(),
            PALETTE.len()
        )
        },
    )?;
    positive("target.marker_radius_m", t.marker_radius_m)?;
    let (r, half) = (t.marker_radius_m, t.size_m / 2.0);
    for (i, f) in t.features_m.iter().enumerate() {
        check(
            "target.marker_radius_m",
            f[0].abs() + r <= half && f[1].abs() + r <= half,
            || {
                format!("{r}: the disc of features_m[{i}] = {f:?} overhangs the plate; allowed: discs wholly on the plate (|x|, |y| + radius <= size_m / 2 = {half})")
            },
        )?;
        for (j, g) in t.features_m[..i].iter().enumerate() {
            check(
                "target.marker_radius_m",
                (f[0] - g[0]).hypot(f[1] - g[1]) > 2.0 * r,
                || {
                    format!("{r}: the discs of features_m[{j}] and features_m[{i}] overlap; allowed: a radius under half their distance")
                },
            )?;
        }
    }
    Ok(())
}

/// Brown-Conrady coefficients `[k1, k2, p1, p2, k3]`, each finite.
fn lens(key: &str, k: &[f64; 5]) -> Result<Distortion, ScenarioError> {
    Distortion::new(k[0], k[1], k[2], k[3], k[4]).map_err(|e| invalid(key, e.to_string()))
}

/// The lens maps every pixel of the image to one ray: the image border (every
/// 4 px, corners included) undistorts. A lens that folds inside the image would
/// leave pixels with no ray (renderer) and points vision cannot undistort.
fn invertible_over_image(
    key: &str,
    model: &CameraModel,
    width: u32,
    height: u32,
) -> Result<(), ScenarioError> {
    let (w, h) = (f64::from(width) - 0.5, f64::from(height) - 0.5);
    let mut border = Vec::new();
    let steps = |length: f64| (length / 4.0).ceil() as usize;
    for k in 0..=steps(w + 0.5) {
        let u = (-0.5 + 4.0 * k as f64).min(w);
        border.extend([[u, -0.5], [u, h]]);
    }
    for k in 0..=steps(h + 0.5) {
        let v = (-0.5 + 4.0 * k as f64).min(h);
        border.extend([[-0.5, v], [w, v]]);
    }
    for [u, v] in border {
        if let Err(e) = model.pixel_to_normalized(&nalgebra::Vector2::new(u, v)) {
            return Err(invalid(
                key,
                format!("{:?}: the lens model has no ray at pixel ({u}, {v}) of the image ({e}); allowed: coefficients whose model is invertible over the whole image (|k1| <= 0.3 with k2 = k3 = 0 is for a field of view up to about 70 deg)", model.distortion().coefficients()),
            ));
        }
    }
    Ok(())
}

fn collinear(points: &[[f64; 2]]) -> bool {
    let Some(a) = points.first() else { return true };
    let distance = |r: &[f64; 2]| (r[0] - a[0]).hypot(r[1] - a[1]);
    let Some(far) = points
        .iter()
        .max_by(|p, q| distance(p).total_cmp(&distance(q)))
    else {
        return true;
    };
    let (dx, dy) = (far[0] - a[0], far[1] - a[1]);
    let length = dx.hypot(dy);
    length < 1e-9
        || points
            .iter()
            .all(|p| ((p[0] - a[0]) * dy - (p[1] - a[1]) * dx).abs() / length < 1e-6)
}

/// The facing orientation of a camera placement: optical axis along -z of the
/// target, camera x along target x, camera y along -target y (`Rx(pi)`), then
/// the placement's turn about its axis (camera frame).
fn placement(key: &str, p: &schema::Placement) -> Result<Placement, ScenarioError> {
    match (&p.joints_rad, &p.camera) {
        (Some(q), None) => {
            finite_all(&format!("{key}.joints_rad"), q)?;
            check(
                &format!("{key}.ik_seed_rad"),
                p.ik_seed_rad.is_none(),
                || {
                    "is given with `joints_rad`; allowed: only with `camera` (the pose IK's seed)"
                        .into()
                },
            )?;
            Ok(Placement::Joints(q.clone()))
        }
        (None, Some(camera)) => {
            finite_all(&format!("{key}.camera.position_m"), &camera.position_m)?;
            let axis = unit_axis(&format!("{key}.camera.axis"), &camera.axis)?;
            let angle = angle_deg(&format!("{key}.camera.angle_deg"), camera.angle_deg)?;
            check(
                &format!("{key}.camera.position_m"),
                camera.position_m[2] > 0.0,
                || {
                    format!(
                        "z = {} puts the camera behind the marker face; allowed: z > 0",
                        camera.position_m[2]
                    )
                },
            )?;
            if let Some(seed) = &p.ik_seed_rad {
                finite_all(&format!("{key}.ik_seed_rad"), seed)?;
            }
            let facing = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI);
            Ok(Placement::Camera {
                in_target: Isometry3::from_parts(
                    Translation3::from(Vector3::from(camera.position_m)),
                    facing * UnitQuaternion::from_axis_angle(&axis, angle),
                ),
                ik_seed: p.ik_seed_rad.clone(),
            })
        }
        (Some(_), Some(_)) => Err(invalid(
            key,
            "gives both `joints_rad` and `camera`; allowed: exactly one of them",
        )),
        (None, None) => Err(invalid(
            key,
            "gives neither `joints_rad` nor `camera`; allowed: exactly one of them",
        )),
    }
}

/// A law's own warning (its gain check's) as the configuration lists it.
pub fn controller_warning(law: LawName, warning: &str) -> String {
    format!("controller ({law}): {warning}")
}

/// The law and its settings. Keys of another law are not an error (a variant
/// may switch `controller.name` on top of a base that sets them) but a warning:
/// a silently ignored gain would make a user believe it acts.
fn controller(
    k: &schema::ControllerSpec,
    feature_count: usize,
    camera: SampledCamera,
    warnings: &mut Vec<String>,
) -> Result<ControllerConfig, ScenarioError> {
    let certified = k.gains == Some(schema::GainsChoice::Certified);
    check(
        "controller.gains",
        !certified || k.name == LawName::Robust,
        || {
            format!(
                "\"certified\" is for the robust law; `{}` takes controller.k_v and controller.k_w",
                k.name
            )
        },
    )?;
    let gains = GivenGains { certified };
    let (k_v, k_w) = (
        gains.get("controller.k_v", k.k_v)?,
        gains.get("controller.k_w", k.k_w)?,
    );
    let reference = match k.reference_feature {
        None => ReferenceFeature::NearestDesiredPrincipalPoint,
        Some(i) => {
            check("controller.reference_feature", i < feature_count, || {
                format!(
                    "{i} is out of range; allowed: 0 ..= {} (one of the target's features)",
                    feature_count - 1
                )
            })?;
            ReferenceFeature::Id(i as u32)
        }
    };
    let law = match k.name {
        LawName::Robust => Law::Robust(robust_law(
            k,
            (k_v, k_w),
            gains,
            reference,
            camera,
            warnings,
        )?),
        LawName::Classic => {
            let z1_guess_m = baseline_depth_guess(k, warnings)?;
            Law::Classic(Classic25D {
                k_v,
                k_w,
                z1_guess_m,
                reference,
            })
        }
        LawName::Ibvs => {
            let z1_guess_m = baseline_depth_guess(k, warnings)?;
            Law::Ibvs(Ibvs {
                k_v,
                k_w,
                z1_guess_m,
                reference,
                interaction: InteractionAt::Current,
            })
        }
        LawName::Pbvs => {
            let z1_guess_m = baseline_depth_guess(k, warnings)?;
            Law::Pbvs(Pbvs {
                k_v,
                k_w,
                z1_guess_m,
                reference,
            })
        }
    };
    Ok(ControllerConfig {
        law,
        reference,
        certified_gains: certified,
    })
}

/// `controller.certify_latency_frames`: the latency the gain check assumes, as
/// the user declares it (0 when not), at most `camera.latency_frames`' bound.
/// Never the simulated camera's latency: that is the truth of the scene.
fn certify_latency_frames(k: &schema::ControllerSpec) -> Result<usize, ScenarioError> {
    let frames = k.certify_latency_frames.unwrap_or(0);
    check("controller.certify_latency_frames", frames <= 30, || {
        format!("{frames} is out of range; allowed: 0 ..= 30")
    })?;
    Ok(frames)
}

/// The camera the robust law's sampled-loop check is run for.
#[derive(Debug, Clone, Copy)]
struct SampledCamera {
    period_s: f64,
    latency_frames: usize,
    /// A ramp under the backstepping law, else a zero-order hold.
    hold: TwistHold,
}

/// Gains as the scenario gives them; with `controller.gains = "certified"`
/// none is read (the certified ones replace them).
#[derive(Debug, Clone, Copy)]
struct GivenGains {
    certified: bool,
}

impl GivenGains {
    fn get(self, key: &str, value: Option<f64>) -> Result<f64, ScenarioError> {
        if self.certified {
            return Ok(f64::NAN);
        }
        let value = value.ok_or_else(|| {
            invalid(
                key,
                "is required; allowed: a finite number > 0 (or controller.gains = \"certified\" for the robust law)",
            )
        })?;
        positive(key, value)?;
        Ok(value)
    }
}

/// The robust law from its gains (given or certified) and the user's bounds;
/// its gain check runs here, once per run.
fn robust_law(
    k: &schema::ControllerSpec,
    (k_v, k_w): (f64, f64),
    gains: GivenGains,
    reference: ReferenceFeature,
    camera: SampledCamera,
    warnings: &mut Vec<String>,
) -> Result<Robust25D, ScenarioError> {
    if k.z_guess_m.is_some() {
        warnings.push(
            "controller.z_guess_m is a setting of the baselines; the robust law ignores it".into(),
        );
    }
    let required = |key: &str, value: Option<f64>| {
        value.ok_or_else(|| {
            invalid(
                key,
                "is required by the robust law; allowed: see the bounds in DESIGN.md",
            )
        })
    };
    let k_n1 = gains.get("controller.k_n1", k.k_n1)?;
    let theta_0_max_deg = required("controller.theta_0_max_deg", k.theta_0_max_deg)?;
    check(
        "controller.theta_0_max_deg",
        theta_0_max_deg.is_finite() && (0.0..90.0).contains(&theta_0_max_deg),
        || format!("{theta_0_max_deg} is out of range; allowed: 0 <= theta_0_max_deg < 90"),
    )?;
    let z_max_m = required("controller.z_max_m", k.z_max_m)?;
    positive("controller.z_max_m", z_max_m)?;
    let z_min_m = required("controller.z_min_m", k.z_min_m)?;
    positive("controller.z_min_m", z_min_m)?;
    check("controller.z_min_m", z_min_m <= z_max_m, || {
        format!("{z_min_m} is above controller.z_max_m = {z_max_m}; allowed: z_min_m <= z_max_m")
    })?;
    let t_max_m = k.t_max_m.unwrap_or(0.0);
    non_negative("controller.t_max_m", t_max_m)?;
    let reference_offset_max = required("controller.reference_offset_max", k.reference_offset_max)?;
    non_negative("controller.reference_offset_max", reference_offset_max)?;
    let bounds = RobustBounds {
        z_max_m,
        theta0_max_rad: theta_0_max_deg.to_radians(),
        t_max_m,
    };
    let sampled = SampledLoop {
        camera_period_s: camera.period_s,
        z_min_m,
        reference_offset_max,
        latency_frames: camera.latency_frames,
        hold: camera.hold,
        servos: None,
    };
    if gains.certified {
        Robust25D::certified(bounds, sampled, reference)
            .map_err(|e| invalid("controller.gains", format!("no certified gains: {e}")))
    } else {
        Robust25D::new(RobustConfig {
            gains: RobustGains { k_v, k_w, k_n1 },
            bounds,
            sampled: Some(sampled),
            reference,
        })
        .map_err(|e| invalid("controller (robust)", e.to_string()))
    }
}

/// A baseline's guess of z1*, warning about the robust law's keys it ignores.
fn baseline_depth_guess(
    k: &schema::ControllerSpec,
    warnings: &mut Vec<String>,
) -> Result<f64, ScenarioError> {
    let robust_keys = [
        ("controller.k_n1", k.k_n1),
        ("controller.theta_0_max_deg", k.theta_0_max_deg),
        ("controller.z_max_m", k.z_max_m),
        ("controller.z_min_m", k.z_min_m),
        ("controller.t_max_m", k.t_max_m),
        ("controller.reference_offset_max", k.reference_offset_max),
        (
            "controller.certify_latency_frames",
            k.certify_latency_frames.map(|frames| frames as f64),
        ),
    ];
    let ignored: Vec<&str> = robust_keys
        .iter()
        .filter(|(_, value)| value.is_some())
        .map(|(key, _)| *key)
        .collect();
    if !ignored.is_empty() {
        warnings.push(format!(
            "{} {} of the robust law; `{}` ignores {}",
            ignored.join(", "),
            if ignored.len() == 1 {
                "is a setting"
            } else {
                "are settings"
            },
            k.name,
            if ignored.len() == 1 { "it" } else { "them" }
        ));
    }
    let z_guess_m = k.z_guess_m.ok_or_else(|| {
        invalid(
            "controller.z_guess_m",
            format!("is required by the `{}` law (its guess of z1*, m)", k.name),
        )
    })?;
    positive("controller.z_guess_m", z_guess_m)?;
    Ok(z_guess_m)
}

fn servo(s: &schema::ServoSpec) -> Result<ServoConfig, ScenarioError> {
    for (key, values) in [
        ("servo.stiffness_nm_per_rad", &s.stiffness_nm_per_rad),
        ("servo.damping_nms_per_rad", &s.damping_nms_per_rad),
        ("servo.max_acceleration_rad_s2", &s.max_acceleration_rad_s2),
    ] {
        check(
            key,
            values.iter().all(|v| v.is_finite() && *v > 0.0),
            || format!("{values:?} is out of range; allowed: one finite number > 0 per joint"),
        )?;
    }
    positive("servo.following_error_rad", s.following_error_rad)?;
    check(
        "servo.settle_s",
        s.settle_s.is_finite() && (1.0..=MAX_SETTLE_S).contains(&s.settle_s),
        || {
            format!(
                "{} is out of range; allowed: 1 ..= {MAX_SETTLE_S} s",
                s.settle_s
            )
        },
    )?;
    Ok(ServoConfig {
        stiffness_nm_per_rad: s.stiffness_nm_per_rad.clone(),
        damping_nms_per_rad: s.damping_nms_per_rad.clone(),
        max_acceleration_rad_s2: s.max_acceleration_rad_s2.clone(),
        following_error_rad: s.following_error_rad,
        settle_s: s.settle_s,
    })
}

fn vision(v: &schema::VisionSpec, camera: &CameraConfig) -> Result<VisionConfig, ScenarioError> {
    let normal_prior = unit_axis("vision.normal_prior", &v.normal_prior)?;
    check(
        "vision.normal_cone_deg",
        v.normal_cone_deg > 0.0 && v.normal_cone_deg < 90.0,
        || {
            format!(
                "{} is out of range; allowed: 0 < cone < 90",
                v.normal_cone_deg
            )
        },
    )?;
    positive("vision.noise_px", v.noise_px)?;
    non_negative("vision.quantization_px", v.quantization_px)?;
    Ok(VisionConfig {
        normal_prior,
        normal_cone_rad: v.normal_cone_deg.to_radians(),
        noise_px: v.noise_px,
        quantization_px: v.quantization_px,
        believed: believed(&v.believed, camera)?,
    })
}

/// The believed camera: each key given replaces the true camera's value.
fn believed(
    b: &schema::BelievedCameraSpec,
    camera: &CameraConfig,
) -> Result<CameraModel, ScenarioError> {
    let a = camera.intrinsics;
    let fx = b.fx_px.unwrap_or(a.fx());
    let fy = b.fy_px.unwrap_or(a.fy());
    positive("vision.believed.fx_px", fx)?;
    positive("vision.believed.fy_px", fy)?;
    let (cx, cy) = (b.cx_px.unwrap_or(a.cx()), b.cy_px.unwrap_or(a.cy()));
    finite_all("vision.believed.cx_px", &[cx])?;
    finite_all("vision.believed.cy_px", &[cy])?;
    let intrinsics = Intrinsics::new(fx, fy, cx, cy, 0.0)
        .map_err(|e| invalid("vision.believed", e.to_string()))?;
    let distortion = match &b.distortion {
        Some(k) => lens("vision.believed.distortion", k)?,
        None => camera.distortion,
    };
    let model = CameraModel::new(intrinsics, distortion);
    invertible_over_image(
        "vision.believed.distortion",
        &model,
        camera.width_px,
        camera.height_px,
    )?;
    Ok(model)
}

fn evaluation(e: &schema::EvaluationSpec) -> Result<TrueTolerance, ScenarioError> {
    positive("evaluation.true_translation_m", e.true_translation_m)?;
    positive("evaluation.true_rotation_deg", e.true_rotation_deg)?;
    Ok(TrueTolerance {
        translation_m: e.true_translation_m,
        rotation_deg: e.true_rotation_deg,
    })
}

/// `camera_rate_hz` (validated before) sizes the convergence window; the
/// vision statements and `teach_frames` are the rule's measurement model.
fn stop(
    s: &schema::StopSpec,
    camera_rate_hz: f64,
    vision: &schema::VisionSpec,
    teach_frames: usize,
) -> Result<(ConvergenceRule, SingularityRule), ScenarioError> {
    positive("stop.true_rotation_deg", s.true_rotation_deg)?;
    positive("stop.true_translation", s.true_translation)?;
    check(
        "stop.confidence",
        (0.5..=0.9999).contains(&s.confidence),
        || format!("{} is out of range; allowed: 0.5 ..= 0.9999", s.confidence),
    )?;
    positive("stop.hold_s", s.hold_s)?;
    check("stop.hold_max_s", s.hold_max_s >= s.hold_s, || {
        format!(
            "{} is below stop.hold_s = {}; allowed: the longest window >= the shortest",
            s.hold_max_s, s.hold_s
        )
    })?;
    let window_frames = s.hold_max_s * camera_rate_hz;
    check(
        "stop.hold_max_s",
        window_frames <= MAX_WINDOW_FRAMES,
        || {
            format!(
            "{} s at camera.rate_hz = {camera_rate_hz} is {window_frames} frames in the convergence window; allowed: hold_max_s * camera.rate_hz <= {MAX_WINDOW_FRAMES} (a shorter hold or a slower camera)",
            s.hold_max_s
        )
        },
    )?;
    non_negative("stop.sigma_min", s.sigma_min)?;
    positive("stop.singular_for_s", s.singular_for_s)?;
    Ok((
        ConvergenceRule {
            true_rotation_rad: s.true_rotation_deg.to_radians(),
            true_translation: s.true_translation,
            confidence: s.confidence,
            hold_s: s.hold_s,
            hold_max_s: s.hold_max_s,
            noise_px: vision.noise_px,
            quantization_px: vision.quantization_px,
            teach_frames,
        },
        SingularityRule {
            sigma_min: s.sigma_min,
            for_s: s.singular_for_s,
        },
    ))
}
