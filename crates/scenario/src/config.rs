//! The resolved configuration of one run: real types, checked once.
//!
//! [`crate::validate`] builds a [`Config`] from the flat [`crate::Scenario`];
//! nothing downstream re-checks a range or `expect`s a validated value. Only
//! what needs the robot file (joint counts, limits, reachable placements) is
//! checked later, by the simulator that loads it.

use std::path::PathBuf;

use nalgebra::{Isometry3, Unit, Vector2, Vector3};
use servo_control::{Classic25D, Controller, Ibvs, Pbvs, ReferenceFeature, Robust25D};
use servo_kinematics::Damping;
use servo_vision::{CameraModel, Distortion, Intrinsics};

pub use crate::schema::{FeatureMode, LawName, Mode};

/// One run, validated.
#[derive(Debug, Clone, PartialEq)]
pub struct Config {
    /// The scenario's name.
    pub name: String,
    /// What the scenario exercises.
    pub description: String,
    /// Seeds every random draw (noise, drops, outliers).
    pub seed: u64,
    /// Servo time budget from t = 0, s.
    pub duration_s: f64,
    /// Frames averaged into the desired image p*.
    pub teach_frames: usize,
    /// With or without arm dynamics.
    pub mode: Mode,
    /// The robot file and the chain to servo.
    pub robot: RobotFiles,
    /// The true camera: model, rate and imperfections.
    pub camera: CameraConfig,
    /// The true camera pose in the flange frame (R_off, t_off), known only to the simulator.
    pub mount: Isometry3<f64>,
    /// The target plate.
    pub target: TargetConfig,
    /// Where the image is taught.
    pub desired: Placement,
    /// Where servoing starts.
    pub initial: Placement,
    /// The law and its settings.
    pub controller: ControllerConfig,
    /// Rapier's settings.
    pub physics: PhysicsConfig,
    /// The joint servos, per joint of the chain, base first.
    pub servo: ServoConfig,
    /// The resolved-rate IK's damping schedule.
    pub ik: Damping,
    /// What the user tells vision.
    pub vision: VisionConfig,
    /// When a run has converged.
    pub convergence: ConvergenceRule,
    /// When a near-singular Jacobian is a fault.
    pub singularity: SingularityRule,
    /// The judge's tolerance on the true pose: evaluation only, never read by
    /// the loop.
    pub evaluation: TrueTolerance,
    /// How the plate is lit (rendered mode); `None`: evenly, at its own colour.
    pub lighting: Option<Lighting>,
    /// The mass the flange carries (the simulated truth); `None`: nothing.
    pub payload: Option<Payload>,
    /// The joint-torque law of `mode = "torque"`; `None` in the other modes.
    pub torque: Option<TorqueControl>,
    /// The dynamics model a torque law computes with.
    pub believed_dynamics: BelievedDynamics,
    /// Doubts that do not forbid running (e.g. a gain near its minimum).
    pub warnings: Vec<String>,
}

impl Config {
    /// Physics steps per camera frame (a whole number by validation).
    pub fn steps_per_frame(&self) -> usize {
        self.camera.steps_per_frame
    }

    /// The camera period, s.
    pub fn camera_period_s(&self) -> f64 {
        self.camera.steps_per_frame as f64 * self.physics.dt_s
    }
}

/// The robot file, resolved against the scenario file's directory.
#[derive(Debug, Clone, PartialEq)]
pub struct RobotFiles {
    /// The URDF (or `.xacro`) file.
    pub file: PathBuf,
    /// Roots for `package://` URIs.
    pub package_paths: Vec<PathBuf>,
    /// `(NAME, VALUE)` arguments of a `.xacro` file, by name; empty for a URDF.
    pub xacro_args: Vec<(String, String)>,
    /// First link of the servoed chain.
    pub base_link: String,
    /// Last link of the chain (the flange).
    pub tip_link: String,
}

/// The true camera.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CameraConfig {
    /// True intrinsics, pixels.
    pub intrinsics: Intrinsics,
    /// The true lens (OpenCV's Brown-Conrady convention).
    pub distortion: Distortion,
    /// Analytic projection or detection on a rendered image.
    pub features: FeatureMode,
    /// Rendered mode: read noise, Gaussian per 8-bit channel, standard deviation, DN.
    pub intensity_noise: f64,
    /// Rendered mode: shot noise, `None` without it.
    pub shot_noise: Option<ShotNoise>,
    /// Rendered mode: the lens and the exposure beyond the pinhole.
    pub formation: ImageFormation,
    /// Image size, pixels.
    pub width_px: u32,
    /// Image size, pixels.
    pub height_px: u32,
    /// Physics steps per frame.
    pub steps_per_frame: usize,
    /// Noise, outliers, drops, latency.
    pub imperfections: Imperfections,
}

impl CameraConfig {
    /// The true camera model: intrinsics and lens.
    pub fn model(&self) -> CameraModel {
        CameraModel::new(self.intrinsics, self.distortion)
    }
}

/// The sensor's photon statistics: a signal of `d` DN is a Poisson count of
/// `d * gain_e_per_dn` electrons, at most `full_well_e`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ShotNoise {
    /// Full-well capacity, electrons (> 0).
    pub full_well_e: f64,
    /// Conversion gain, electrons per DN (> 0).
    pub gain_e_per_dn: f64,
}

/// Rendered mode: how the image forms beyond the pinhole: the exposure's
/// motion blur, the lens's defocus and vignetting.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImageFormation {
    /// The exposure time, s, ending at the capture (0: an instant).
    pub exposure_s: f64,
    /// Defocus; `None` for a pinhole.
    pub defocus: Option<Defocus>,
    /// Relative illumination in the farthest image corner, in (0, 1].
    pub corner_illumination: f64,
}

impl ImageFormation {
    /// A pinhole's instantaneous exposure: none of the effects.
    pub const IDEAL: Self = Self {
        exposure_s: 0.0,
        defocus: None,
        corner_illumination: 1.0,
    };
}

/// A thin lens focused at one depth: a point at depth `z` blurs into a disc
/// of diameter `fx * aperture_m * |1/z - 1/focus_distance_m|` pixels.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Defocus {
    /// The aperture (entrance pupil) diameter, m (> 0).
    pub aperture_m: f64,
    /// The depth in focus, m (> 0).
    pub focus_distance_m: f64,
}

/// How the plate is lit: a plate facing a light of strength `s` shows `s`
/// times its colour; the lights add (`[lighting]`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Lighting {
    /// The same on every point of the plate.
    pub ambient: f64,
    /// A distant light's strength, times the cosine of its incidence.
    pub directional: f64,
    /// The direction the distant light travels, world frame.
    pub directional_direction: Unit<Vector3<f64>>,
    /// A light at the camera centre: its strength 1 m away, times the cosine
    /// of the incidence over the squared distance.
    pub camera_light: f64,
}

/// A point mass fixed to the flange (`[payload]`, or the believed one).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Payload {
    /// kg, >= 0.
    pub mass_kg: f64,
    /// Its place in the flange frame, m.
    pub offset_m: Vector3<f64>,
}

/// The joint-torque law of `mode = "torque"` (`[torque]`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TorqueControl {
    /// The law.
    pub law: crate::schema::TorqueLaw,
    /// Its joint-velocity tracking gain, 1/s, > 0.
    pub tracking_gain_per_s: f64,
    /// Integral action on the joint-velocity reference, 1/s, >= 0 (0: none).
    pub integral_gain_per_s: f64,
    /// `law = "backstepping"`: its gains and the rates they certify with the
    /// robust law's (checked in validation); `None` for computed torque.
    pub backstepping: Option<BacksteppingControl>,
}

/// `law = "backstepping"`'s gains (`tracking_gain_per_s`, `coupling_damping_s`)
/// and the rates they certify on top of the robust law's.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BacksteppingControl {
    /// `k` and `k_d`.
    pub gains: servo_dynamics::BacksteppingGains,
    /// `c_w`, `c_v` and `lambda_total` of docs/control-backstepping.md.
    pub rates: servo_dynamics::BacksteppingRates,
}

/// What the user believes of the arm's dynamics (`[dynamics.believed]`):
/// the URDF's inertials scaled, and a payload.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BelievedDynamics {
    /// Every link's mass times this, > 0.
    pub mass_scale: f64,
    /// Every link's inertia about its centre of mass times this, > 0.
    pub inertia_scale: f64,
    /// The believed payload; `None`: none.
    pub payload: Option<Payload>,
}

/// Seeded imperfections of a real camera.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Imperfections {
    /// Standard deviation of Gaussian pixel noise, per coordinate.
    pub noise_px: f64,
    /// Round measured pixels to whole pixels.
    pub quantize: bool,
    /// Probability that a visible feature is replaced by an outlier.
    pub outlier_probability: f64,
    /// Outliers are displaced uniformly within this radius, px.
    pub outlier_px: f64,
    /// Probability that a frame is lost (the last twist is held).
    pub drop_probability: f64,
    /// Frames between capture and delivery.
    pub latency_frames: usize,
}

impl Imperfections {
    /// A perfect camera.
    pub const NONE: Imperfections = Imperfections {
        noise_px: 0.0,
        quantize: false,
        outlier_probability: 0.0,
        outlier_px: 0.0,
        drop_probability: 0.0,
        latency_frames: 0,
    };
}

/// The target plate in the world.
#[derive(Debug, Clone, PartialEq)]
pub struct TargetConfig {
    /// Target frame (origin at the centre of the marker face, z out of it) in the world.
    pub pose: Isometry3<f64>,
    /// Side of the square plate, m.
    pub size_m: f64,
    /// Thickness, m.
    pub thickness_m: f64,
    /// Features on the marker face (z = 0 of the target frame), by ID.
    pub features: Vec<Vector3<f64>>,
    /// Radius of the marker disc at each feature (rendered mode), m.
    pub marker_radius_m: f64,
    /// AprilTags instead of discs: `features` are their corners.
    pub tags: Option<TagLayout>,
}

/// A target's AprilTags (`target.markers = "apriltag"`).
#[derive(Debug, Clone, PartialEq)]
pub struct TagLayout {
    /// The side of each tag's black square, m.
    pub side_m: f64,
    /// `(tag36h11 ID, centre on the marker face)`, in feature order: tag `k`'s
    /// corners are features `4k..4k + 4`.
    pub tags: Vec<(u16, Vector2<f64>)>,
}

/// A configuration of the arm.
#[derive(Debug, Clone, PartialEq)]
pub enum Placement {
    /// Joint values, base first, rad.
    Joints(Vec<f64>),
    /// A camera pose in the target frame, solved by pose IK with the true mount.
    Camera {
        /// The camera pose in the target frame.
        in_target: Isometry3<f64>,
        /// The pose IK's first seed; `None` takes the desired configuration for
        /// `initial`, and the middle of the joint limits for `desired`.
        ik_seed: Option<Vec<f64>>,
    },
}

/// The law to run, built and its configuration checked once, in validation:
/// one variant per [`LawName`], each the law itself with its settings.
#[derive(Debug, Clone, PartialEq)]
#[allow(
    clippy::large_enum_variant,
    reason = "one Law per run's configuration, never in a collection: boxing would add an indirection and save nothing"
)]
pub enum Law {
    /// The robust 2.5D law, eqs. (39)-(42), with the certificate of its gain check.
    Robust(Robust25D),
    /// Classic 2.5D with a guessed depth.
    Classic(Classic25D),
    /// Image-based visual servoing with a guessed depth.
    Ibvs(Ibvs),
    /// Position-based visual servoing with a guessed depth.
    Pbvs(Pbvs),
}

impl Law {
    /// The law's name, as in scenario files and summaries.
    pub fn name(&self) -> LawName {
        match self {
            Law::Robust(_) => LawName::Robust,
            Law::Classic(_) => LawName::Classic,
            Law::Ibvs(_) => LawName::Ibvs,
            Law::Pbvs(_) => LawName::Pbvs,
        }
    }

    /// The law as a controller, ready to run (its check already passed).
    pub fn controller(&self) -> Box<dyn Controller + Send> {
        match self {
            Law::Robust(law) => Box::new(law.clone()),
            Law::Classic(law) => Box::new(law.clone()),
            Law::Ibvs(law) => Box::new(law.clone()),
            Law::Pbvs(law) => Box::new(law.clone()),
        }
    }
}

/// The law and the feature playing O_1.
#[derive(Debug, Clone, PartialEq)]
pub struct ControllerConfig {
    /// The law, its gain check run for the camera. At the velocity interface
    /// the simulator checks the robust law again with the joint servos, which
    /// need the robot, and chooses `gains = "certified"` there
    /// (`servo_sim`'s `Simulation::new`): read a run's law from its
    /// `Simulation`, not from here.
    pub law: Law,
    /// The reference feature (the law's, and the perceiver's).
    pub reference: ReferenceFeature,
    /// Whether the gains were chosen by `controller.gains = "certified"`.
    pub certified_gains: bool,
}

impl ControllerConfig {
    /// The law's name, as in scenario files and summaries.
    pub fn name(&self) -> LawName {
        self.law.name()
    }
}

/// Rapier's integration settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PhysicsConfig {
    /// The physics step, s.
    pub dt_s: f64,
    /// Solver iterations per step.
    pub solver_iterations: usize,
    /// Gravity along -z of the world, m/s^2.
    pub gravity_m_s2: f64,
}

/// The joint servos (DESIGN.md, "Simulation model"), per joint of the chain.
#[derive(Debug, Clone, PartialEq)]
pub struct ServoConfig {
    /// PD stiffness, N m / rad.
    pub stiffness_nm_per_rad: Vec<f64>,
    /// PD damping, N m s / rad.
    pub damping_nms_per_rad: Vec<f64>,
    /// Acceleration limit of the reference, rad/s^2.
    pub max_acceleration_rad_s2: Vec<f64>,
    /// |q_ref - q| above this is a `following_error` fault, rad.
    pub following_error_rad: f64,
    /// Settling time at the desired and at the initial configuration, s.
    pub settle_s: f64,
}

/// What the user tells vision about the plate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VisionConfig {
    /// The expected plate normal n* in F*.
    pub normal_prior: Unit<Vector3<f64>>,
    /// Half-angle of the admitted cone around it, rad.
    pub normal_cone_rad: f64,
    /// The pixel noise the user expects, px.
    pub noise_px: f64,
    /// The rounding step of the delivered pixels the user states, px.
    pub quantization_px: f64,
    /// The camera model vision and the controller undistort with (the user's
    /// calibration; equal to the true model unless `[vision.believed]` says otherwise).
    pub believed: CameraModel,
}

/// When a run has converged (`[stop]`; DESIGN.md, "The convergence rule"):
/// what the user states about the tolerance and the measurement, nothing else.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ConvergenceRule {
    /// The rotation error to resolve, rad.
    pub true_rotation_rad: f64,
    /// The translation error over d* to resolve (`|x_h|`).
    pub true_translation: f64,
    /// One-sided confidence of the bound.
    pub confidence: f64,
    /// The shortest window, s.
    pub hold_s: f64,
    /// The longest window, s.
    pub hold_max_s: f64,
    /// The stated white pixel noise (`vision.noise_px`), px.
    pub noise_px: f64,
    /// The stated rounding step of the pixels (`vision.quantization_px`), px.
    pub quantization_px: f64,
    /// Frames averaged into the taught image (`teach_frames`).
    pub teach_frames: usize,
}

/// The tolerance the true pose error is judged against after the fact
/// (`[evaluation]`): the truth scores a run, it never steers one.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrueTolerance {
    /// Bound on the mean true translation error over the final window, m.
    pub translation_m: f64,
    /// Bound on the mean true rotation error over the final window, deg.
    pub rotation_deg: f64,
}

/// When a near-singular Jacobian is a fault.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SingularityRule {
    /// sigma_min below this ...
    pub sigma_min: f64,
    /// ... for longer than this, s.
    pub for_s: f64,
}
