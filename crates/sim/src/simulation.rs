//! The teach-and-servo loop: a [`Simulation`] built from a scenario runs any
//! [`Controller`] and returns the [`RunSummary`].
//!
//! Order of one run (DESIGN.md, "Teach then servo"):
//! 1. The arm starts at the desired configuration (joint values, or a camera
//!    pose relative to the target solved by pose IK with the true mount) and
//!    settles for `servo.settle_s` with the servos holding it.
//! 2. `teach_frames` frames (with the scenario's pixel noise) are averaged into
//!    p*; the taught pose is the true camera pose at the last teach frame.
//! 3. The arm is placed at the initial configuration and settles again.
//! 4. Servoing, t = 0: every camera period the delivered frame (latency,
//!    drops) goes through the homography tracker into a [`Measurement`], the
//!    controller returns a twist (a dropped frame holds the last twist), the
//!    resolved-rate IK turns it into joint velocities (on every camera frame,
//!    with the limit horizon of one period), and the joint servos track them
//!    for the period's physics steps.
//! 5. Stop: converged (the measured errors, averaged over the last
//!    `stop.hold_s`, under `stop.*`; `time_to_converge_s` is when that first held),
//!    timeout (`duration_s`), a fault (a safe stop holding the measured q), or
//!    a [`StopFlag`] request (interrupted).
//!
//! The kinematic mode replaces the arm by a flange that moves exactly as
//! commanded (the base-frame twist integrated on SE(3) over each physics
//! step, `servo_geometry::integrate_world_twist`): no dynamics, no IK, no
//! occlusion (there are no link colliders); same camera, vision and
//! controller, so one scenario runs with and without arm dynamics.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Instant;

use nalgebra::{
    Isometry3, Point3, Rotation3, Translation3, UnitQuaternion, Vector2, Vector3, Vector6,
};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use servo_control::{
    Classic25D, ControlError, Controller, EndEffectorTwist, Evaluator, FeatureObservation, Ibvs,
    InteractionAt, Measurement, Pbvs, ReferenceFeature, Robust25D, RobustBounds, RobustConfig,
    RobustGains, SampledLoop, Truth,
};
use servo_geometry::rotation_angle_between;
use servo_kinematics::{Damping, LimitedBy, PoseIk, PoseIkConfig, ResolvedRate};
use servo_robot::{LoadOptions, MeshLoading, Robot, RobotChain};
use servo_vision::{HomographyTracker, Intrinsics, VisionError};

use crate::camera::{Camera, Imperfections, Pinhole, Unseen};
use crate::observe::{
    FeatureSample, IkSample, LyapunovSample, Observer, RunInfo, Snapshot, TickEvent,
};
use crate::scenario::{CameraPlacement, LoadedScenario, Mode, Placement, ScenarioError};
use crate::servo::{JointServos, ServoParams};
use crate::summary::{
    AssumptionsHeld, Fault, FaultKind, PoseError, RunSummary, SpeedRatio, StopReason, WindowError,
    SCHEMA,
};
use crate::world::{ArmWorld, PhysicsSettings, PlateGeometry, WorldError};

/// Length of the window `final_error_window` averages over.
pub const FINAL_WINDOW_S: f64 = 1.0;

/// Everything that stops a run from starting: all of it is the user's input.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
    #[error("robot.file: {0}")]
    Robot(#[from] servo_robot::RobotError),
    #[error("robot: {0}")]
    World(#[from] WorldError),
    #[error("controller: {0}")]
    Controller(#[from] ControlError),
    #[error("{key}: {message}")]
    Placement { key: String, message: String },
    #[error("desired: {0}")]
    Teach(String),
}

fn placement_error(key: &str, message: impl Into<String>) -> SimError {
    SimError::Placement {
        key: key.to_owned(),
        message: message.into(),
    }
}

/// A shared flag that asks a running simulation to stop (SIGINT handlers set it).
#[derive(Debug, Clone, Default)]
pub struct StopFlag(Arc<AtomicBool>);

impl StopFlag {
    pub fn new() -> Self {
        Self::default()
    }
    /// Ask the run to stop at the end of the current tick (`stop_reason: interrupted`).
    pub fn request(&self) {
        self.0.store(true, Ordering::SeqCst);
    }
    pub fn is_requested(&self) -> bool {
        self.0.load(Ordering::SeqCst)
    }
}

/// A scenario resolved against its robot: ready to run any controller.
pub struct Simulation {
    loaded: LoadedScenario,
    robot: Robot,
    chain: RobotChain,
    base: usize,
    tip: usize,
    mount: Isometry3<f64>,
    target_pose: Isometry3<f64>,
    features: Vec<Vector3<f64>>,
    desired_q: Vec<f64>,
    initial_q: Vec<f64>,
}

/// The facing orientation of a camera placement: optical axis along -z of the
/// target, camera x along target x, camera y along -target y (`Rx(pi)`).
fn camera_in_target(placement: &CameraPlacement) -> Isometry3<f64> {
    let facing = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI);
    let axis = Vector3::from(placement.axis).normalize();
    let turn = UnitQuaternion::from_scaled_axis(axis * placement.angle_deg.to_radians());
    Isometry3::from_parts(
        Translation3::from(Vector3::from(placement.position_m)),
        facing * turn,
    )
}

impl Simulation {
    /// Loads a shipped scenario or a file, applies `--set` overrides, resolves it.
    pub fn load(name_or_path: &str, overrides: &[String]) -> Result<Simulation, SimError> {
        Simulation::new(crate::scenario::load(name_or_path, overrides)?)
    }

    /// Resolves a loaded scenario: robot file, chain, servo arrays, placements.
    pub fn new(loaded: LoadedScenario) -> Result<Simulation, SimError> {
        let s = &loaded.scenario;
        let mut options = LoadOptions::from_env().with_meshes(MeshLoading::Required);
        for path in &s.robot.package_paths {
            options = options.with_package_path(loaded.resolve_path(path));
        }
        let robot = Robot::from_urdf_file(loaded.resolve_path(&s.robot.file), &options)?;
        let chain = robot.chain(Some(&s.robot.base_link), Some(&s.robot.tip_link))?;
        let base = robot
            .link_index(&chain.base)
            .expect("the chain's base exists");
        let tip = robot
            .link_index(&chain.tip)
            .expect("the chain's tip exists");
        let dof = chain.chain.dof();
        for (key, values) in [
            ("servo.stiffness_nm_per_rad", &s.servo.stiffness_nm_per_rad),
            ("servo.damping_nms_per_rad", &s.servo.damping_nms_per_rad),
            (
                "servo.max_acceleration_rad_s2",
                &s.servo.max_acceleration_rad_s2,
            ),
        ] {
            if values.len() != dof {
                return Err(placement_error(
                    key,
                    format!(
                        "{} values given; the chain {} -> {} has {dof} joints",
                        values.len(),
                        chain.base,
                        chain.tip
                    ),
                ));
            }
        }
        let mount = Isometry3::from_parts(
            Translation3::from(Vector3::from(s.mount.translation_m)),
            UnitQuaternion::from_scaled_axis(
                Vector3::from(s.mount.axis).normalize() * s.mount.angle_deg.to_radians(),
            ),
        );
        let [r, p, y] = s.target.rpy_deg.map(f64::to_radians);
        let target_pose = Isometry3::from_parts(
            Translation3::from(Vector3::from(s.target.position_m)),
            UnitQuaternion::from_euler_angles(r, p, y),
        );
        let features = s
            .target
            .features_m
            .iter()
            .map(|f| Vector3::new(f[0], f[1], 0.0))
            .collect();
        let mut sim = Simulation {
            robot,
            chain,
            base,
            tip,
            mount,
            target_pose,
            features,
            desired_q: Vec::new(),
            initial_q: Vec::new(),
            loaded,
        };
        let desired = sim.loaded.scenario.desired.clone();
        let initial = sim.loaded.scenario.initial.clone();
        sim.desired_q = sim.resolve_placement("desired", &desired, None)?;
        let seed = sim.desired_q.clone();
        sim.initial_q = sim.resolve_placement("initial", &initial, Some(&seed))?;
        Ok(sim)
    }

    fn resolve_placement(
        &self,
        key: &str,
        placement: &Placement,
        default_seed: Option<&[f64]>,
    ) -> Result<Vec<f64>, SimError> {
        let joints = self.chain.chain.joints();
        let check = |what: &str, q: &[f64]| -> Result<(), SimError> {
            if q.len() != joints.len() {
                return Err(placement_error(
                    &format!("{key}.{what}"),
                    format!(
                        "{} values given; the chain has {} joints",
                        q.len(),
                        joints.len()
                    ),
                ));
            }
            for (joint, &v) in joints.iter().zip(q) {
                if !joint.limits.contains(v) {
                    return Err(placement_error(
                        &format!("{key}.{what}"),
                        format!(
                            "joint `{}` = {v} is outside its limits [{}, {}]",
                            joint.name, joint.limits.lower, joint.limits.upper
                        ),
                    ));
                }
            }
            Ok(())
        };
        if let Some(q) = &placement.joints_rad {
            check("joints_rad", q)?;
            return Ok(q.clone());
        }
        let camera = placement
            .camera
            .as_ref()
            .expect("validated: joints or camera");
        let seed = match (&placement.ik_seed_rad, default_seed) {
            (Some(seed), _) => seed.clone(),
            (None, Some(seed)) => seed.to_vec(),
            (None, None) => {
                return Err(placement_error(
                    &format!("{key}.ik_seed_rad"),
                    "is required with `camera` (the pose IK needs a starting configuration)",
                ))
            }
        };
        check("ik_seed_rad", &seed)?;
        let flange = self.target_pose * camera_in_target(camera) * self.mount.inverse();
        let mut ik = PoseIk::new(self.chain.chain.clone(), PoseIkConfig::default())
            .expect("the default pose IK configuration is valid");
        ik.solve(&flange, &seed)
            .map(|solution| solution.q)
            .map_err(|e| {
                placement_error(
                    &format!("{key}.camera"),
                    format!("unreachable camera pose: {e}"),
                )
            })
    }

    pub fn scenario(&self) -> &crate::Scenario {
        &self.loaded.scenario
    }

    pub fn loaded(&self) -> &LoadedScenario {
        &self.loaded
    }

    pub fn robot(&self) -> &Robot {
        &self.robot
    }

    pub fn chain(&self) -> &RobotChain {
        &self.chain
    }

    /// Joint values of the desired and initial configurations.
    pub fn configurations(&self) -> (&[f64], &[f64]) {
        (&self.desired_q, &self.initial_q)
    }

    fn camera_period(&self) -> f64 {
        self.scenario().steps_per_frame() as f64 / self.scenario().physics.rate_hz
    }

    fn reference(&self) -> ReferenceFeature {
        match self.scenario().controller.reference_feature {
            Some(i) => ReferenceFeature::Id(i as u32),
            None => ReferenceFeature::NearestDesiredPrincipalPoint,
        }
    }

    fn robust_parts(&self) -> Option<(RobustGains, RobustBounds)> {
        let k = &self.scenario().controller;
        Some((
            RobustGains {
                k_v: k.k_v,
                k_w: k.k_w,
                k_n1: k.k_n1?,
            },
            RobustBounds {
                z_max_m: k.z_max_m?,
                theta0_max_rad: k.theta_0_max_deg?.to_radians(),
                t_max_m: k.t_max_m.unwrap_or(0.0),
            },
        ))
    }

    /// The scenario's controller, validated (gains the validator refuses are an error).
    pub fn controller(&self) -> Result<Box<dyn Controller>, SimError> {
        let k = &self.scenario().controller;
        let reference = self.reference();
        let guess = || k.z_guess_m.expect("validated: baselines have z_guess_m");
        let controller: Box<dyn Controller> = match k.name.as_str() {
            "robust" => {
                let (gains, bounds) = self.robust_parts().expect("validated: robust bounds given");
                Box::new(Robust25D::new(RobustConfig {
                    gains,
                    bounds,
                    sampled: Some(SampledLoop {
                        camera_period_s: self.camera_period(),
                        z_min_m: k.z_min_m.expect("validated"),
                        reference_offset_max: k.reference_offset_max.expect("validated"),
                    }),
                    reference,
                })?)
            }
            "classic" => Box::new(Classic25D {
                k_v: k.k_v,
                k_w: k.k_w,
                z1_guess_m: guess(),
                reference,
            }),
            "ibvs" => Box::new(Ibvs {
                k_v: k.k_v,
                k_w: k.k_w,
                z1_guess_m: guess(),
                reference,
                interaction: InteractionAt::Current,
            }),
            "pbvs" => Box::new(Pbvs {
                k_v: k.k_v,
                k_w: k.k_w,
                z1_guess_m: guess(),
                reference,
            }),
            other => unreachable!("validated controller name {other}"),
        };
        controller.validate()?;
        Ok(controller)
    }

    /// Runs the scenario's own controller.
    pub fn run_default(
        &self,
        observers: &mut [&mut dyn Observer],
        stop: &StopFlag,
    ) -> Result<RunSummary, SimError> {
        let mut controller = self.controller()?;
        self.run(&mut *controller, observers, stop)
    }

    /// Runs `controller` (validated first) and returns the summary.
    pub fn run(
        &self,
        controller: &mut dyn Controller,
        observers: &mut [&mut dyn Observer],
        stop: &StopFlag,
    ) -> Result<RunSummary, SimError> {
        controller.validate()?;
        let mut run = Run::prepare(self)?;
        run.teach()?;
        run.servo(controller, observers, stop)
    }
}

/// The plant: the simulated arm or the ideal flange.
enum Plant {
    Arm {
        world: Box<ArmWorld>,
        servos: JointServos,
        ik: ResolvedRate,
    },
    Ideal {
        flange: Isometry3<f64>,
    },
}

/// One run's state.
struct Run<'s> {
    sim: &'s Simulation,
    plant: Plant,
    camera: Camera,
    intrinsics: Intrinsics,
    features_world: Vec<Vector3<f64>>,
    face_normal: Vector3<f64>,
    steps_per_frame: usize,
    dt: f64,
    desired_pixels: Vec<Vector2<f64>>,
    desired_normalized: Vec<Vector2<f64>>,
    taught_pose: Isometry3<f64>,
    motor_commands: Vec<crate::servo::MotorCommand>,
}

impl<'s> Run<'s> {
    fn prepare(sim: &'s Simulation) -> Result<Run<'s>, SimError> {
        let s = sim.scenario();
        let dt = 1.0 / s.physics.rate_hz;
        let plant = match s.mode {
            Mode::Dynamic => {
                let plate = PlateGeometry {
                    pose: sim.target_pose,
                    size_m: s.target.size_m,
                    thickness_m: s.target.thickness_m,
                };
                let settings = PhysicsSettings {
                    dt_s: dt,
                    solver_iterations: s.physics.solver_iterations,
                    gravity_m_s2: s.physics.gravity_m_s2,
                };
                let world = ArmWorld::build(
                    &sim.robot,
                    sim.base,
                    sim.tip,
                    &sim.chain.joints,
                    &sim.desired_q,
                    &plate,
                    settings,
                )?;
                let joints = sim.chain.chain.joints();
                let params = ServoParams {
                    stiffness: s.servo.stiffness_nm_per_rad.clone(),
                    damping: s.servo.damping_nms_per_rad.clone(),
                    max_acceleration: s.servo.max_acceleration_rad_s2.clone(),
                    lower: joints.iter().map(|j| j.limits.lower).collect(),
                    upper: joints.iter().map(|j| j.limits.upper).collect(),
                    effort: joints
                        .iter()
                        .map(|j| j.limits.effort.unwrap_or(f64::INFINITY))
                        .collect(),
                    following_error: s.servo.following_error_rad,
                };
                let servos = JointServos::new(params, &sim.desired_q);
                let damping = Damping::new(s.ik.sigma_threshold, s.ik.lambda_max)
                    .map_err(|e| placement_error("ik", e.to_string()))?;
                let ik = ResolvedRate::new(sim.chain.chain.clone(), damping, sim.camera_period())
                    .expect("a positive camera period");
                Plant::Arm {
                    world: Box::new(world),
                    servos,
                    ik,
                }
            }
            Mode::Kinematic => Plant::Ideal {
                flange: sim
                    .chain
                    .chain
                    .tip_pose(&sim.desired_q)
                    .expect("validated joint count"),
            },
        };
        let c = &s.camera;
        let model = Pinhole {
            fx: c.fx_px,
            fy: c.fy_px,
            cx: c.cx_px,
            cy: c.cy_px,
            width: c.width_px,
            height: c.height_px,
        };
        let imperfections = Imperfections {
            noise_px: c.noise_px,
            quantize: c.quantize,
            outlier_probability: c.outlier_probability,
            outlier_px: c.outlier_px,
            drop_probability: c.drop_probability,
            latency_frames: c.latency_frames,
        };
        let intrinsics = Intrinsics::new(c.fx_px, c.fy_px, c.cx_px, c.cy_px, 0.0)
            .map_err(|e| placement_error("camera", e.to_string()))?;
        let features_world = sim
            .features
            .iter()
            .map(|f| (sim.target_pose * Point3::from(*f)).coords)
            .collect();
        Ok(Run {
            sim,
            plant,
            camera: Camera::new(model, imperfections, ChaCha8Rng::seed_from_u64(s.seed)),
            intrinsics,
            features_world,
            face_normal: sim.target_pose.rotation * Vector3::z(),
            steps_per_frame: s.steps_per_frame(),
            dt,
            desired_pixels: Vec::new(),
            desired_normalized: Vec::new(),
            taught_pose: Isometry3::identity(),
            motor_commands: Vec::new(),
        })
    }

    fn flange_pose(&self) -> Isometry3<f64> {
        match &self.plant {
            Plant::Arm { world, .. } => world.tip_pose(),
            Plant::Ideal { flange } => *flange,
        }
    }

    fn camera_pose(&self) -> Isometry3<f64> {
        self.flange_pose() * self.sim.mount
    }

    fn ideal_pixels(&self) -> Vec<Result<Vector2<f64>, Unseen>> {
        let pose = self.camera_pose();
        match &self.plant {
            Plant::Arm { world, .. } => {
                self.camera
                    .ideal(&pose, &self.features_world, &self.face_normal, |a, b| {
                        world.segment_blocked(a, b)
                    })
            }
            Plant::Ideal { .. } => {
                self.camera
                    .ideal(&pose, &self.features_world, &self.face_normal, |_, _| false)
            }
        }
    }

    /// Holds the plant for `steps` physics steps.
    fn hold(&mut self, steps: usize) {
        if let Plant::Arm { world, servos, .. } = &mut self.plant {
            for _ in 0..steps {
                let q = world.positions();
                servos.step(&[], &q, self.dt, &mut self.motor_commands);
                world.set_motors(&self.motor_commands);
                world.step();
            }
        }
    }

    fn settle(&mut self) {
        let steps = (self.sim.scenario().servo.settle_s / self.dt).round() as usize;
        self.hold(steps);
    }

    fn place_initial(&mut self) {
        let q0 = self.sim.initial_q.clone();
        match &mut self.plant {
            Plant::Arm { world, servos, .. } => {
                world.set_positions(&q0);
                servos.hold(&q0);
            }
            Plant::Ideal { flange } => {
                *flange = self
                    .sim
                    .chain
                    .chain
                    .tip_pose(&q0)
                    .expect("validated joint count");
            }
        }
    }

    fn teach(&mut self) -> Result<(), SimError> {
        self.settle();
        let n = self.features_world.len();
        let frames = self.sim.scenario().teach_frames;
        let mut sums = vec![Vector2::zeros(); n];
        for _ in 0..frames {
            self.hold(self.steps_per_frame);
            let ideal = self.ideal_pixels();
            for (i, seen) in ideal.iter().enumerate() {
                if let Err(reason) = seen {
                    return Err(SimError::Teach(format!(
                        "feature {i} is not seen at the desired pose ({reason:?}); every feature must be visible where the image is taught"
                    )));
                }
            }
            let frame = self.camera.measure(&ideal);
            for (i, pixel) in frame.pixels.iter().enumerate() {
                let pixel = pixel.ok_or_else(|| {
                    SimError::Teach(format!("feature {i} left the image under pixel noise at the desired pose; move it away from the border"))
                })?;
                sums[i] += pixel;
            }
        }
        self.taught_pose = self.camera_pose();
        self.desired_pixels = sums.iter().map(|s| s / frames as f64).collect();
        self.desired_normalized = self
            .desired_pixels
            .iter()
            .map(|p| self.intrinsics.pixel_to_normalized(p).xy())
            .collect();
        self.place_initial();
        self.settle();
        self.camera.reset_queue();
        Ok(())
    }

    fn pose_error(&self, camera: &Isometry3<f64>) -> PoseError {
        PoseError {
            translation_m: (camera.translation.vector - self.taught_pose.translation.vector).norm(),
            rotation_deg: rotation_angle_between(
                &camera.rotation.to_rotation_matrix(),
                &self.taught_pose.rotation.to_rotation_matrix(),
            )
            .to_degrees(),
        }
    }

    fn servo(
        mut self,
        controller: &mut dyn Controller,
        observers: &mut [&mut dyn Observer],
        stop: &StopFlag,
    ) -> Result<RunSummary, SimError> {
        let sim = self.sim;
        let s = sim.scenario();
        let period = self.steps_per_frame as f64 * self.dt;
        let frames_total = (s.duration_s / period).ceil() as u64;
        let reference_id = sim
            .reference()
            .resolve(
                self.desired_normalized
                    .iter()
                    .enumerate()
                    .map(|(i, m)| (i as u32, m)),
            )
            .ok_or_else(|| {
                placement_error(
                    "controller.reference_feature",
                    "names no feature of the target",
                )
            })?;
        let reference_world = Point3::from(self.features_world[reference_id as usize]);
        let truth = |camera: &Isometry3<f64>, taught: &Isometry3<f64>| {
            Truth::from_poses(camera, taught, &reference_world, &sim.mount)
        };
        let mut evaluator = match (s.controller.name.as_str(), sim.robust_parts()) {
            ("robust", Some((gains, bounds))) => Evaluator::for_robust_law(
                &gains,
                &bounds,
                &truth(&self.camera_pose(), &self.taught_pose),
            )?,
            _ => Evaluator::without_envelope(),
        };
        let normal_prior = {
            // The taught view of the plate: its normal in F*, pointing from the camera to the plate.
            let n = -(self.taught_pose.rotation.inverse() * self.face_normal);
            nalgebra::Unit::new_normalize(n)
        };
        let mut tracker =
            HomographyTracker::new(normal_prior, s.vision.normal_cone_deg.to_radians())
                .map_err(|e| placement_error("vision.normal_cone_deg", e.to_string()))?
                .with_intrinsics(self.intrinsics);

        let dof = sim.chain.chain.dof();
        let velocity_limits: Vec<f64> = sim
            .chain
            .chain
            .joints()
            .iter()
            .map(|j| j.limits.velocity)
            .collect();
        let joints = sim.chain.chain.joints();
        let info = RunInfo {
            scenario: s,
            robot: &sim.robot,
            chain_joints: &sim.chain.joints,
            controller: controller.name(),
            mode: s.mode,
            intrinsics: [
                s.camera.fx_px,
                s.camera.fy_px,
                s.camera.cx_px,
                s.camera.cy_px,
            ],
            resolution: [s.camera.width_px, s.camera.height_px],
            target_pose: sim.target_pose,
            features_in_target: &sim.features,
            desired_pixels: &self.desired_pixels,
            taught_camera_pose: self.taught_pose,
            mount: sim.mount,
            camera_period_s: period,
            physics_dt_s: self.dt,
        };
        for observer in observers.iter_mut() {
            observer.on_start(&info);
        }
        let controller_name = controller.name().to_owned();

        if let Plant::Arm { world, servos, .. } = &mut self.plant {
            servos.restart(&world.positions());
        }
        let margin_of = |q: &[f64]| {
            q.iter()
                .zip(joints)
                .map(|(q, j)| (q - j.limits.lower).min(j.limits.upper - q))
                .fold(f64::INFINITY, f64::min)
        };
        let wall = Instant::now();
        let mut twist = EndEffectorTwist::default();
        let mut qdot_cmd = vec![0.0; dof];
        let mut ik_sample: Option<IkSample> = None;
        let mut recent: std::collections::VecDeque<(f64, Vector3<f64>, Vector3<f64>)> =
            Default::default();
        let mut singular_since: Option<f64> = None;
        let mut history: Vec<(f64, PoseError)> = Vec::new();
        let mut max_cmd_ratio: f64 = 0.0;
        let mut max_meas_ratio: f64 = 0.0;
        let mut min_margin = match &self.plant {
            Plant::Arm { world, .. } => margin_of(&world.positions()),
            Plant::Ideal { .. } => margin_of(&sim.initial_q),
        };
        let mut outcome: Option<(StopReason, Option<Fault>)> = None;
        let mut converge_time = None;
        let mut tick: u64 = 0;
        let mut time = 0.0;

        loop {
            let t_frame = tick as f64 * period;
            // 1. Capture and deliver.
            let ideal = self.ideal_pixels();
            let captured = self.camera.measure(&ideal);
            let delivered = self.camera.deliver(captured);
            let frame_dropped = delivered.is_none();
            let mut features = Vec::with_capacity(self.desired_pixels.len());
            let mut vision = None;
            let mut fault: Option<Fault> = None;
            let mut e_v_tick: Option<Vector3<f64>> = None;
            let mut e_w_tick: Option<Vector3<f64>> = None;
            let fault_at = |kind: FaultKind, detail: String| Fault {
                kind,
                time_s: t_frame,
                detail,
            };
            if let Some(frame) = &delivered {
                for (i, pixel) in frame.pixels.iter().enumerate() {
                    features.push(FeatureSample {
                        id: i as u32,
                        pixel: *pixel,
                        desired_pixel: self.desired_pixels[i],
                    });
                }
                let visible: Vec<usize> = (0..frame.pixels.len())
                    .filter(|&i| frame.pixels[i].is_some())
                    .collect();
                if visible.len() < 4 || frame.pixels[reference_id as usize].is_none() {
                    let lost: Vec<String> = ideal
                        .iter()
                        .enumerate()
                        .filter_map(|(i, r)| r.as_ref().err().map(|why| format!("{i}: {why:?}")))
                        .collect();
                    fault = Some(fault_at(
                        FaultKind::FeaturesLost,
                        format!(
                            "{} of {} features visible (reference feature {reference_id} {}); not seen: {}",
                            visible.len(),
                            frame.pixels.len(),
                            if frame.pixels[reference_id as usize].is_some() { "visible" } else { "lost" },
                            lost.join(", ")
                        ),
                    ));
                } else {
                    let desired: Vec<Vector3<f64>> = visible
                        .iter()
                        .map(|&i| self.desired_normalized[i].push(1.0))
                        .collect();
                    let current: Vec<Vector3<f64>> = visible
                        .iter()
                        .map(|&i| {
                            self.intrinsics
                                .pixel_to_normalized(&frame.pixels[i].expect("visible"))
                        })
                        .collect();
                    match tracker.update(&desired, &current) {
                        Err(e) => fault = Some(fault_at(vision_fault_kind(&e), e.to_string())),
                        Ok(estimate) => {
                            let observations: Vec<FeatureObservation> = visible
                                .iter()
                                .zip(&current)
                                .zip(&estimate.alpha)
                                .map(|((&i, m), &alpha)| FeatureObservation {
                                    id: i as u32,
                                    pixel: frame.pixels[i].expect("visible"),
                                    desired_pixel: self.desired_pixels[i],
                                    normalized: m.xy(),
                                    desired_normalized: self.desired_normalized[i],
                                    alpha,
                                })
                                .collect();
                            let k_ref = visible
                                .iter()
                                .position(|&i| i as u32 == reference_id)
                                .expect("reference visible");
                            let reference = &observations[k_ref];
                            let e_v = servo_control::error_system::translation_error(
                                &reference.normalized,
                                &reference.desired_normalized,
                                reference.alpha,
                            );
                            let e_w = estimate.theta_u;
                            e_v_tick = Some(e_v);
                            e_w_tick = Some(e_w);
                            recent.push_back((t_frame, e_v, e_w));
                            let measurement = Measurement {
                                features: observations,
                                motion: estimate.motion.clone(),
                                flange_rotation: self.measured_flange_rotation(),
                                time_s: t_frame,
                                camera_period_s: period,
                            };
                            vision = Some(estimate.motion);
                            match controller.compute(&measurement) {
                                Ok(new_twist) if new_twist.is_finite() => twist = new_twist,
                                Ok(_) => {
                                    fault = Some(fault_at(
                                        FaultKind::Controller,
                                        "the controller returned a non-finite twist".into(),
                                    ))
                                }
                                Err(ControlError::MissingFeature { id }) => {
                                    fault = Some(fault_at(
                                        FaultKind::FeaturesLost,
                                        format!("the controller's feature {id} is not visible"),
                                    ))
                                }
                                Err(e) => {
                                    fault = Some(fault_at(
                                        FaultKind::Controller,
                                        format!("controller `{}`: {e}", controller.name()),
                                    ))
                                }
                            }
                        }
                    }
                }
            } else {
                for (i, p) in self.desired_pixels.iter().enumerate() {
                    features.push(FeatureSample {
                        id: i as u32,
                        pixel: None,
                        desired_pixel: *p,
                    });
                }
            }

            // 2. Convergence on the measured errors averaged over the last `hold_s`: pixel
            // noise makes single-frame errors fluctuate far above the true ones (at 0.3 px the
            // measured theta of the default scene reads 0.3-0.9 deg where the true error is
            // 0.05 deg); the mean of the error vectors over the window averages it out.
            while recent
                .front()
                .is_some_and(|(t, _, _)| t_frame - t > s.stop.hold_s + 1e-9)
            {
                recent.pop_front();
            }
            let window_full = recent
                .front()
                .is_some_and(|(t, _, _)| t_frame - t >= s.stop.hold_s - period - 1e-9)
                && recent.back().is_some_and(|(t, _, _)| *t == t_frame);
            let converged_now = window_full && {
                let count = recent.len() as f64;
                let mean_v = recent.iter().map(|(_, v, _)| v).sum::<Vector3<f64>>() / count;
                let mean_w = recent.iter().map(|(_, _, w)| w).sum::<Vector3<f64>>() / count;
                mean_v.norm() < s.stop.image_error
                    && mean_w.norm().to_degrees() < s.stop.rotation_deg
            };

            // 3. IK on every camera frame (the held twist on a dropped frame).
            if fault.is_none() {
                if let Plant::Arm { world, ik, .. } = &mut self.plant {
                    let q = world.positions();
                    let v6 = Vector6::new(
                        twist.linear.x,
                        twist.linear.y,
                        twist.linear.z,
                        twist.angular.x,
                        twist.angular.y,
                        twist.angular.z,
                    );
                    match ik.solve(&q, &v6) {
                        Err(e) => {
                            fault = Some(fault_at(FaultKind::Singularity, format!("IK: {e}")))
                        }
                        Ok(solution) => {
                            qdot_cmd.copy_from_slice(solution.qdot);
                            let sigma = solution.measures.sigma_min;
                            ik_sample = Some(IkSample {
                                scale: solution.scale,
                                limited_by: match solution.limited_by {
                                    LimitedBy::Nothing => None,
                                    LimitedBy::Velocity { joint } => {
                                        Some(format!("velocity joint {joint}"))
                                    }
                                    LimitedBy::Position { joint } => {
                                        Some(format!("position joint {joint}"))
                                    }
                                },
                                sigma_min: sigma,
                                manipulability: solution.measures.manipulability,
                                damping: solution.lambda,
                            });
                            if let LimitedBy::Position { joint } = solution.limited_by {
                                if solution.scale < 1e-9
                                    && twist.linear.norm() + twist.angular.norm() > 0.0
                                {
                                    fault = Some(fault_at(
                                        FaultKind::JointLimit,
                                        format!("joint `{}` is at its limit and the command pushes it further", joints[joint].name),
                                    ));
                                }
                            }
                            if sigma < s.stop.sigma_min {
                                let since = *singular_since.get_or_insert(t_frame);
                                if t_frame - since > s.stop.singular_for_s {
                                    fault = Some(fault_at(
                                        FaultKind::Singularity,
                                        format!(
                                            "sigma_min = {sigma:.3e} below {} for {:.2} s",
                                            s.stop.sigma_min,
                                            t_frame - since
                                        ),
                                    ));
                                }
                            } else {
                                singular_since = None;
                            }
                            for (qd, vmax) in qdot_cmd.iter().zip(&velocity_limits) {
                                max_cmd_ratio = max_cmd_ratio.max(qd.abs() / vmax);
                            }
                        }
                    }
                }
            }

            let stop_now = if fault.is_some() {
                outcome = Some((StopReason::Fault, fault.clone()));
                true
            } else if converged_now {
                converge_time = Some(t_frame);
                outcome = Some((StopReason::Converged, None));
                true
            } else if tick >= frames_total {
                outcome = Some((StopReason::Timeout, None));
                true
            } else if stop.is_requested() {
                outcome = Some((StopReason::Interrupted, None));
                true
            } else {
                false
            };

            // 4. Physics over the period (not after the stop: the final state is the one measured).
            if !stop_now {
                match &mut self.plant {
                    Plant::Arm { world, servos, .. } => {
                        for _ in 0..self.steps_per_frame {
                            let q = world.positions();
                            if let Some(error) =
                                servos.step(&qdot_cmd, &q, self.dt, &mut self.motor_commands)
                            {
                                outcome = Some((
                                    StopReason::Fault,
                                    Some(Fault {
                                        kind: FaultKind::FollowingError,
                                        time_s: time,
                                        detail: format!(
                                            "joint `{}`: |q_ref - q| = {:.4} rad above {}",
                                            joints[error.joint].name,
                                            error.error_rad,
                                            s.servo.following_error_rad
                                        ),
                                    }),
                                ));
                                break;
                            }
                            world.set_motors(&self.motor_commands);
                            world.step();
                            time += self.dt;
                            let (q, qdot) = (world.positions(), world.velocities());
                            for k in 0..dof {
                                max_meas_ratio =
                                    max_meas_ratio.max(qdot[k].abs() / velocity_limits[k]);
                            }
                            min_margin = min_margin.min(margin_of(&q));
                        }
                    }
                    Plant::Ideal { flange } => {
                        for _ in 0..self.steps_per_frame {
                            *flange = servo_geometry::integrate_world_twist(
                                flange,
                                &twist.linear,
                                &twist.angular,
                                self.dt,
                            );
                            time += self.dt;
                        }
                    }
                }
            }
            if let Some((StopReason::Fault, _)) = &outcome {
                if let Plant::Arm { world, servos, .. } = &mut self.plant {
                    servos.hold(&world.positions());
                }
            }

            // 5. Snapshot.
            let camera_pose = self.camera_pose();
            let true_error = self.pose_error(&camera_pose);
            history.push((time, true_error));
            let evaluation = evaluator.observe(time, &truth(&camera_pose, &self.taught_pose));
            let (q_measured, qdot_measured, q_reference, link_poses) = match &self.plant {
                Plant::Arm { world, servos, .. } => (
                    world.positions(),
                    world.velocities(),
                    servos.reference().to_vec(),
                    world.link_poses(),
                ),
                Plant::Ideal { .. } => (Vec::new(), Vec::new(), Vec::new(), Vec::new()),
            };
            let snapshot = Snapshot {
                tick,
                time_s: time,
                camera_pose,
                flange_pose: self.flange_pose(),
                link_poses,
                true_error,
                e_v: e_v_tick,
                e_w: e_w_tick,
                frame_dropped,
                features,
                vision,
                twist_linear: twist.linear,
                twist_angular: twist.angular,
                ik: ik_sample.clone(),
                qdot_commanded: qdot_cmd.clone(),
                q_reference,
                q_measured,
                qdot_measured,
                lyapunov: match (evaluation.lyapunov_envelope, evaluation.z_envelope) {
                    (Some(v_envelope), Some(z_envelope)) => Some(LyapunovSample {
                        v: evaluation.lyapunov,
                        v_envelope,
                        z_norm: evaluation.z_norm,
                        z_envelope,
                    }),
                    _ => None,
                },
                event: outcome
                    .as_ref()
                    .map(|(reason, fault)| TickEvent::Stopped(*reason, fault.clone())),
            };
            for observer in observers.iter_mut() {
                observer.on_tick(&snapshot);
            }
            if outcome.is_some() {
                break;
            }
            tick += 1;
        }

        let wall_time_s = wall.elapsed().as_secs_f64();
        let (stop_reason, fault) = outcome.expect("the loop ends with an outcome");
        let final_error = history.last().map(|(_, e)| *e).expect("at least one tick");
        let window: Vec<&PoseError> = history
            .iter()
            .filter(|(t, _)| *t >= time - FINAL_WINDOW_S - 1e-9)
            .map(|(_, e)| e)
            .collect();
        let mean = |f: fn(&PoseError) -> f64| {
            window.iter().map(|e| f(e)).sum::<f64>() / window.len() as f64
        };
        let truth_now = truth(&self.camera_pose(), &self.taught_pose);
        let k = &s.controller;
        let summary = RunSummary {
            schema: SCHEMA.to_owned(),
            scenario: s.name.clone(),
            controller: controller_name,
            seed: s.seed,
            overrides: sim.loaded.overrides_json(),
            stop_reason,
            converged: stop_reason == StopReason::Converged,
            time_to_converge_s: converge_time,
            final_error,
            final_error_window: WindowError {
                window_s: FINAL_WINDOW_S,
                translation_m: mean(|e| e.translation_m),
                rotation_deg: mean(|e| e.rotation_deg),
            },
            fault,
            sim_time_s: time,
            wall_time_s,
            real_time_factor: if wall_time_s > 0.0 {
                time / wall_time_s
            } else {
                f64::INFINITY
            },
            max_joint_speed_ratio: SpeedRatio {
                commanded: max_cmd_ratio,
                measured: max_meas_ratio,
            },
            min_limit_margin_rad: min_margin,
            assumptions_held: AssumptionsHeld {
                theta_0_within_bound: k
                    .theta_0_max_deg
                    .is_some_and(|b| truth_now.mount_angle_rad() <= b.to_radians()),
                z_max_bounds_depth: k.z_max_m.is_some_and(|z| truth_now.z1_star() <= z),
                t_off_within_t_max: truth_now.t_off.norm() <= k.t_max_m.unwrap_or(0.0),
            },
            recording: None,
        };
        for observer in observers.iter_mut() {
            observer.on_finish(&summary);
        }
        Ok(summary)
    }

    /// R_0 from the joint encoders through FK (what a real controller has).
    fn measured_flange_rotation(&self) -> Rotation3<f64> {
        match &self.plant {
            Plant::Arm { world, .. } => self
                .sim
                .chain
                .chain
                .tip_pose(&world.positions())
                .expect("joint count")
                .rotation
                .to_rotation_matrix(),
            // The ideal flange has no encoders; its orientation is exact.
            Plant::Ideal { flange } => flange.rotation.to_rotation_matrix(),
        }
    }
}

fn vision_fault_kind(error: &VisionError) -> FaultKind {
    match error {
        VisionError::Ambiguous { .. } => FaultKind::HomographyAmbiguous,
        _ => FaultKind::HomographyNoSolution,
    }
}
