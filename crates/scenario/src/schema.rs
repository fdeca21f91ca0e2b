//! The flat schema of a scenario file, as written in `assets/scenarios/*.toml`.
//!
//! Every table denies unknown keys. Units are in the key names (`_m`, `_deg`,
//! `_rad`, `_s`, `_hz`, `_px`); degrees appear only here, at the user-facing edge.
//! The schema stays flat so that `--set` reaches every key; [`crate::validate`]
//! turns it once into the typed [`crate::Config`].

use std::collections::BTreeMap;
use std::path::PathBuf;

use serde::{Deserialize, Serialize};

/// Whether the arm's dynamics are simulated.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Mode {
    /// Rapier multibody, joint servos, gravity: the velocity interface.
    #[default]
    Dynamic,
    /// Rapier multibody, gravity, driven by joint torques (`[torque]`): the
    /// servos only hold the arm (teach, settle, safe stop).
    Torque,
    /// The control crate's ideal kinematic loop: the commanded twist integrated
    /// exactly, no arm (DESIGN.md, "Simulation model").
    Kinematic,
}

/// One run, as written in `assets/scenarios/*.toml`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// Names the run in summaries and recordings; must not be empty.
    pub name: String,
    /// What the scenario exercises, one line (free text).
    #[serde(default)]
    pub description: String,
    /// Seeds every random draw (noise, drops, outliers).
    pub seed: u64,
    /// Servo time budget from t = 0, s; reaching it is a timeout.
    pub duration_s: f64,
    /// Frames averaged into the desired image p*.
    #[serde(default = "default_teach_frames")]
    pub teach_frames: usize,
    /// With arm dynamics (Rapier) or the ideal kinematic plant.
    #[serde(default)]
    pub mode: Mode,
    /// `[robot]`: the description file and the servoed chain.
    pub robot: RobotSpec,
    /// `[camera]`: the true camera, its rate and imperfections.
    pub camera: CameraSpec,
    /// `[mount]`: the true camera pose on the flange.
    pub mount: MountSpec,
    /// `[target]`: the plate and its features.
    pub target: TargetSpec,
    /// Where the image is taught.
    pub desired: Placement,
    /// Where servoing starts.
    pub initial: Placement,
    /// `[controller]`: the law, its gains and the user's bounds.
    pub controller: ControllerSpec,
    /// `[physics]`: Rapier's step rate, solver iterations and gravity.
    #[serde(default)]
    pub physics: PhysicsSpec,
    /// `[servo]`: the joint servos of the dynamic plant.
    pub servo: ServoSpec,
    /// `[ik]`: the resolved-rate IK's damping schedule.
    #[serde(default)]
    pub ik: IkSpec,
    /// `[vision]`: what the user tells vision about the plate and the camera.
    #[serde(default)]
    pub vision: VisionSpec,
    /// `[stop]`: convergence and singularity rules.
    pub stop: StopSpec,
    /// `[evaluation]`: the tolerance the true pose is judged against, after
    /// the fact; the loop never reads it.
    #[serde(default)]
    pub evaluation: EvaluationSpec,
    /// `[lighting]`: how the plate is lit (rendered mode); evenly without it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lighting: Option<LightingSpec>,
    /// `[payload]`: a mass the flange carries (the simulated truth).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub payload: Option<PayloadSpec>,
    /// `[torque]`: the joint-torque law of `mode = "torque"`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub torque: Option<TorqueSpec>,
    /// `[dynamics]`: what the user believes of the arm's dynamics.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dynamics: Option<DynamicsSpec>,
}

/// `[payload]`: a point mass fixed to the flange, part of the simulated arm.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PayloadSpec {
    /// Its mass, kg.
    pub mass_kg: f64,
    /// Where it sits in the flange frame, m.
    #[serde(default)]
    pub offset_m: [f64; 3],
}

/// `[torque]`: how `mode = "torque"` turns the IK's joint velocities into
/// joint torques.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TorqueSpec {
    /// The joint-torque law.
    #[serde(default)]
    pub law: TorqueLaw,
    /// Its joint-velocity tracking gain, 1/s.
    #[serde(default = "default_tracking_gain_per_s")]
    pub tracking_gain_per_s: f64,
    /// Integral action on the joint-velocity reference, 1/s (default 0: none;
    /// the backstepping proof covers 0 only).
    #[serde(default)]
    pub integral_gain_per_s: f64,
    /// `law = "backstepping"`: the nonlinear damping `k_d` of the coupling, s
    /// (docs/control-backstepping.md); required there, refused elsewhere.
    #[serde(default)]
    pub coupling_damping_s: Option<f64>,
    /// `law = "backstepping"`: the energy `E_0` that counts as one unit of
    /// the visual Lyapunov function, J; required there, refused elsewhere.
    #[serde(default)]
    pub energy_scale_j: Option<f64>,
}

impl Default for TorqueSpec {
    fn default() -> Self {
        Self {
            law: TorqueLaw::default(),
            tracking_gain_per_s: default_tracking_gain_per_s(),
            integral_gain_per_s: 0.0,
            coupling_damping_s: None,
            energy_scale_j: None,
        }
    }
}

fn default_tracking_gain_per_s() -> f64 {
    20.0
}

/// The joint-torque laws.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum TorqueLaw {
    /// Computed torque on the IK's joint velocities, on the believed model.
    #[default]
    ComputedTorque,
    /// Integrator backstepping of the robust law (docs/control-backstepping.md).
    Backstepping,
}

impl TorqueLaw {
    /// The `[torque]` numbers this law reads (what `servo tune` may search).
    pub fn numeric_settings(self) -> &'static [&'static str] {
        match self {
            TorqueLaw::ComputedTorque => {
                &["torque.tracking_gain_per_s", "torque.integral_gain_per_s"]
            }
            TorqueLaw::Backstepping => &[
                "torque.tracking_gain_per_s",
                "torque.integral_gain_per_s",
                "torque.coupling_damping_s",
                "torque.energy_scale_j",
            ],
        }
    }

    /// The `torque.law` value that names it.
    pub fn as_str(self) -> &'static str {
        match self {
            TorqueLaw::ComputedTorque => "computed-torque",
            TorqueLaw::Backstepping => "backstepping",
        }
    }

    /// The law a `torque.law` value names.
    pub fn from_name(name: &str) -> Option<TorqueLaw> {
        [TorqueLaw::ComputedTorque, TorqueLaw::Backstepping]
            .into_iter()
            .find(|law| law.as_str() == name)
    }
}

/// `[dynamics]`: the user's beliefs about the arm's dynamics.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DynamicsSpec {
    /// `[dynamics.believed]`: the model a torque law computes with.
    #[serde(default)]
    pub believed: BelievedDynamicsSpec,
}

/// `[dynamics.believed]`: the believed model is the URDF's inertials scaled,
/// carrying the believed payload; each key defaults to the truth.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BelievedDynamicsSpec {
    /// Every link's mass times this.
    #[serde(default = "one")]
    pub mass_scale: f64,
    /// Every link's inertia about its centre of mass times this.
    #[serde(default = "one")]
    pub inertia_scale: f64,
    /// The believed payload's mass, kg (default: `payload.mass_kg`, or 0).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub payload_mass_kg: Option<f64>,
    /// The believed payload's offset in the flange frame, m (default:
    /// `payload.offset_m`, or 0).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub payload_offset_m: Option<[f64; 3]>,
}

impl Default for BelievedDynamicsSpec {
    fn default() -> Self {
        Self {
            mass_scale: 1.0,
            inertia_scale: 1.0,
            payload_mass_kg: None,
            payload_offset_m: None,
        }
    }
}

fn one() -> f64 {
    1.0
}

fn default_teach_frames() -> usize {
    300
}

/// `[robot]`: which description file, and the chain between two of its links.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobotSpec {
    /// URDF (or `.xacro`) file, relative to the scenario file's directory.
    pub file: PathBuf,
    /// First link of the servoed chain (the world frame F_o is its frame).
    pub base_link: String,
    /// Last link of the chain: the flange the camera is mounted on.
    pub tip_link: String,
    /// Roots for `package://` URIs, relative to the scenario file's directory.
    #[serde(default)]
    pub package_paths: Vec<PathBuf>,
    /// Arguments of a `.xacro` file, `NAME = "VALUE"` (passed to `xacro` as
    /// `NAME:=VALUE`); only with a `.xacro` file.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub xacro_args: BTreeMap<String, String>,
}

/// `[camera]`: the true pinhole camera (what the simulator images with), its
/// frame rate and its seeded imperfections.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraSpec {
    /// Focal length along image x, px.
    pub fx_px: f64,
    /// Focal length along image y, px.
    pub fy_px: f64,
    /// Principal point, column, px (origin at the top-left pixel's centre).
    pub cx_px: f64,
    /// Principal point, row, px.
    pub cy_px: f64,
    /// Image width, px.
    pub width_px: u32,
    /// Image height, px.
    pub height_px: u32,
    /// Frame rate, Hz; must divide the physics rate into a whole number of steps.
    pub rate_hz: f64,
    /// Whole frames between capture and delivery to the controller.
    #[serde(default)]
    pub latency_frames: usize,
    /// Probability that a frame is lost (the controller's last twist is held).
    #[serde(default)]
    pub drop_probability: f64,
    /// Standard deviation of Gaussian pixel noise, per coordinate.
    #[serde(default)]
    pub noise_px: f64,
    /// Round measured pixel coordinates to whole pixels.
    #[serde(default)]
    pub quantize: bool,
    /// Probability that a visible feature is replaced by an outlier.
    #[serde(default)]
    pub outlier_probability: f64,
    /// Outliers are displaced uniformly within this radius.
    #[serde(default = "default_outlier_px")]
    pub outlier_px: f64,
    /// The true lens, Brown-Conrady `[k1, k2, p1, p2, k3]` in OpenCV's convention
    /// (the forward model distorts normalized coordinates); default no distortion.
    #[serde(default)]
    pub distortion: [f64; 5],
    /// Where the feature points come from: the analytic projection of the
    /// features (`projected`), or marker detection on a rendered image (`rendered`).
    #[serde(default)]
    pub features: FeatureMode,
    /// Rendered mode: the sensor's read noise, the standard deviation of
    /// Gaussian noise added to every 8-bit channel of every pixel, DN (0 = none).
    #[serde(default)]
    pub intensity_noise: f64,
    /// Rendered mode: the full-well capacity, electrons; with
    /// `gain_e_per_dn`, every pixel's signal is a Poisson count of electrons
    /// (shot noise), saturating here (0 = no shot noise).
    #[serde(default)]
    pub full_well_e: f64,
    /// Rendered mode: the conversion gain, electrons per DN (8-bit): a signal
    /// of `d` DN holds `d * gain_e_per_dn` electrons. Required with
    /// `full_well_e`, 0 without it.
    #[serde(default)]
    pub gain_e_per_dn: f64,
    /// Rendered mode: the exposure time, s (0 = an instant, no motion blur):
    /// the image integrates the scene over the exposure that ends at the
    /// capture, so whatever moves meanwhile blurs. At most the camera period.
    #[serde(default)]
    pub exposure_s: f64,
    /// Rendered mode: the lens's aperture (entrance pupil) diameter, mm
    /// (0 = a pinhole: everything sharp). With `focus_distance_m`, a point
    /// at depth `z` blurs into a disc of diameter `fx_px * aperture *
    /// |1/z - 1/focus_distance|` pixels (defocus).
    #[serde(default)]
    pub aperture_mm: f64,
    /// Rendered mode: the depth the lens is focused at, m. Required with
    /// `aperture_mm`, 0 without it.
    #[serde(default)]
    pub focus_distance_m: f64,
    /// Rendered mode: the lens's relative illumination in the image corners
    /// (vignetting), in (0, 1]: the image darkens with the square of the
    /// distance from the principal point to this factor in the farthest
    /// corner. 1 = none.
    #[serde(default = "full_illumination")]
    pub corner_illumination: f64,
}

fn full_illumination() -> f64 {
    1.0
}

/// `[lighting]`: how the plate is lit (rendered mode). A plate facing a
/// light of strength `s` shows `s` times its own colour (saturating at 255);
/// the lights add. Without the table the plate shows its own colour
/// everywhere (even, unshaded light). The links keep their own shading.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LightingSpec {
    /// Light from every direction: the same everywhere on the plate.
    #[serde(default)]
    pub ambient: f64,
    /// A distant light (a ceiling panel, a window): its strength on a plate
    /// facing it; `cos` of the incidence on a tilted one, nothing from behind.
    #[serde(default)]
    pub directional: f64,
    /// The direction the distant light travels, world frame (any length but 0).
    #[serde(default = "downwards")]
    pub directional_direction: [f64; 3],
    /// A light at the camera centre (a ring light): its strength on a plate
    /// facing it 1 m away, falling with the square of the distance and with
    /// the cosine of the incidence, so the plate's grey varies across the image.
    #[serde(default)]
    pub camera_light: f64,
}

fn downwards() -> [f64; 3] {
    [0.0, 0.0, -1.0]
}

/// Where a frame's feature points come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FeatureMode {
    /// The features' true positions projected through the true camera model,
    /// then the seeded pixel imperfections (`noise_px`, `quantize`, outliers).
    #[default]
    Projected,
    /// The camera's view rendered (plate, markers, links) and the markers
    /// detected in it; a marker the detector does not find whole is not used.
    Rendered,
}

fn default_outlier_px() -> f64 {
    20.0
}

/// The camera pose in the flange frame, known only to the simulator.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MountSpec {
    /// Axis of R_off in the flange frame (any non-zero length).
    pub axis: [f64; 3],
    /// Angle of R_off about `axis`, degrees (theta_0 of the paper).
    pub angle_deg: f64,
    /// t_off: camera centre in the flange frame, m.
    pub translation_m: [f64; 3],
}

/// `[target]`: the square plate and the coplanar features on its marker face.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TargetSpec {
    /// Origin of the target frame (centre of the marker face) in the world, m.
    pub position_m: [f64; 3],
    /// Orientation, URDF fixed-axis roll-pitch-yaw, degrees.
    pub rpy_deg: [f64; 3],
    /// Side of the square plate, m.
    pub size_m: f64,
    /// Plate thickness behind the marker face, m.
    pub thickness_m: f64,
    /// Features on the marker face (z = 0 of the target frame), in order of
    /// their IDs, m; at least 4, not all on one line.
    pub features_m: Vec<[f64; 2]>,
    /// Radius of the marker disc drawn at each feature (rendered mode), m.
    #[serde(default = "default_marker_radius_m")]
    pub marker_radius_m: f64,
    /// What marks the features: a coloured disc at each (`discs`), or a
    /// tag36h11 AprilTag centred at each entry of `features_m` whose four
    /// corners are the features (`apriltag`: tag `k`'s corners are features
    /// `4k` to `4k + 3`, top-left, top-right, bottom-right, bottom-left as
    /// the tag reads, its rows along the target's `-y`).
    #[serde(default)]
    pub markers: MarkerKind,
    /// `apriltag`: the side of each tag's black square, m (the tag with its
    /// white ring is 10/8 of it).
    #[serde(default = "default_tag_side_m")]
    pub tag_side_m: f64,
    /// `apriltag`: each tag's tag36h11 ID, in the order of `features_m`
    /// (default 0, 1, 2, ...).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub tag_ids: Vec<u16>,
}

fn default_marker_radius_m() -> f64 {
    0.008
}

fn default_tag_side_m() -> f64 {
    0.04
}

/// What marks a target's features.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MarkerKind {
    /// A disc of `marker_radius_m` at each feature, in the palette's colours.
    #[default]
    Discs,
    /// A tag36h11 AprilTag centred at each entry of `features_m`.
    Apriltag,
}

/// A configuration given either as joint values or as a camera pose relative
/// to the target (solved by pose IK with the true mount).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Placement {
    /// Joint values, base first, rad; exclusive with `camera`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub joints_rad: Option<Vec<f64>>,
    /// A camera pose in the target frame; exclusive with `joints_rad`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub camera: Option<CameraPlacement>,
    /// Seed of the pose IK when `camera` is given; absent: the desired
    /// configuration for `initial`, the middle of the joint limits for `desired`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ik_seed_rad: Option<Vec<f64>>,
}

/// A camera pose in the target frame. The orientation is a rotation about
/// `axis` (camera frame) applied to the facing orientation, in which the
/// optical axis points along -z of the target (at the marker face), camera x
/// along target x and camera y along -target y.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraPlacement {
    /// The camera centre in the target frame, m.
    pub position_m: [f64; 3],
    /// Axis of the rotation applied to the facing orientation, camera frame
    /// (any non-zero length); default the optical axis.
    #[serde(default = "default_axis")]
    pub axis: [f64; 3],
    /// Angle of that rotation, degrees.
    #[serde(default)]
    pub angle_deg: f64,
}

fn default_axis() -> [f64; 3] {
    [0.0, 0.0, 1.0]
}

/// `[controller]`: the law, its gains and the user's bounds. Which keys a law
/// needs is checked by [`crate::validate`]; a key a law ignores is a warning.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ControllerSpec {
    /// The law.
    pub name: LawName,
    /// How the gains are chosen; absent: `k_v`, `k_w` (and `k_n1` for the robust law) as given.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub gains: Option<GainsChoice>,
    /// Translational gain; required unless `gains = "certified"`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub k_v: Option<f64>,
    /// Rotational gain; required unless `gains = "certified"`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub k_w: Option<f64>,
    /// The robust law's damping gain; `None` is refused for `robust`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub k_n1: Option<f64>,
    /// Bound on the unknown mount rotation angle theta_0, degrees (robust law).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub theta_0_max_deg: Option<f64>,
    /// Upper bound on z1*, the reference feature's desired depth, m (robust law, eq. 43).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub z_max_m: Option<f64>,
    /// Bound on the camera offset ||t_off||, m (robust law).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub t_max_m: Option<f64>,
    /// Lower bound on z1* for the sampled-loop gain check, m (robust law).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub z_min_m: Option<f64>,
    /// Bound on |m_1*| (reference feature's desired normalized coordinates) for that check.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reference_offset_max: Option<f64>,
    /// The latency, in camera frames, the robust law's sampled-loop check
    /// certifies against (default 0): what the user declares, independent of
    /// the simulated camera's `camera.latency_frames`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub certify_latency_frames: Option<usize>,
    /// The baselines' guess of z1*, m.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub z_guess_m: Option<f64>,
    /// Index of the reference feature; default: nearest the desired principal point.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reference_feature: Option<usize>,
}

/// `controller.gains`: a way of choosing the gains instead of giving them.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum GainsChoice {
    /// The robust law's gains with the fastest certified decay for the scenario's
    /// bounds, camera period and latency (`servo_control::fastest_certified_gains`).
    Certified,
}

/// The gain keys `controller.gains` replaces: a layer (a file, or the `--set`
/// overrides) that sets `gains` drops those of the layers below, and one that
/// sets both is refused.
pub const GAIN_KEYS: [&str; 3] = ["k_v", "k_w", "k_n1"];

/// `controller.name`: the one registry of the laws a scenario may name. The
/// list of names ([`LawName::all`], [`LawName::names`]) is derived from it,
/// and every match on it is exhaustive, so a new law shows the compiler every
/// place it must reach (docs/CONTRIBUTING.md, "Add a control law").
#[derive(
    Debug,
    Clone,
    Copy,
    PartialEq,
    Eq,
    Hash,
    PartialOrd,
    Ord,
    Serialize,
    Deserialize,
    strum::VariantArray,
    strum::VariantNames,
    strum::IntoStaticStr,
)]
#[serde(rename_all = "snake_case")]
#[strum(serialize_all = "snake_case")]
pub enum LawName {
    /// The robust 2.5D law of the paper, eqs. (39)-(42).
    Robust,
    /// Classic 2.5D visual servoing with a guessed depth.
    Classic,
    /// Image-based visual servoing with a guessed depth.
    Ibvs,
    /// Position-based visual servoing with a guessed depth.
    Pbvs,
}

impl LawName {
    /// Every law, in declaration order.
    pub fn all() -> &'static [LawName] {
        <LawName as strum::VariantArray>::VARIANTS
    }

    /// Every law's name as a scenario writes it, in declaration order.
    pub fn names() -> &'static [&'static str] {
        <LawName as strum::VariantNames>::VARIANTS
    }

    /// The name as a scenario writes it.
    pub fn as_str(self) -> &'static str {
        self.into()
    }

    /// The numeric `[controller]` keys this law reads (its gains and the
    /// user's bounds), as dotted keys: what `servo tune` may search. Any
    /// other key is one the law ignores.
    pub fn numeric_settings(self) -> &'static [&'static str] {
        match self {
            LawName::Robust => &[
                "controller.k_v",
                "controller.k_w",
                "controller.k_n1",
                "controller.theta_0_max_deg",
                "controller.z_max_m",
                "controller.z_min_m",
                "controller.t_max_m",
                "controller.reference_offset_max",
            ],
            LawName::Classic | LawName::Ibvs | LawName::Pbvs => {
                &["controller.k_v", "controller.k_w", "controller.z_guess_m"]
            }
        }
    }
}

impl std::fmt::Display for LawName {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// `[physics]`: Rapier's integration settings (dynamic mode).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PhysicsSpec {
    /// Physics steps per second, Hz; the camera rate must divide it.
    pub rate_hz: f64,
    /// Rapier's solver iterations per step.
    pub solver_iterations: usize,
    /// Gravity along -z of the world, m/s^2 (>= 0).
    pub gravity_m_s2: f64,
}

impl Default for PhysicsSpec {
    fn default() -> Self {
        // The shipped choice (DESIGN.md, "The physics A/B"): 500 Hz, and one solver
        // iteration, which tracks as well as 4 at a third of the cost.
        Self {
            rate_hz: 500.0,
            solver_iterations: 1,
            gravity_m_s2: 9.81,
        }
    }
}

/// The joint servos of DESIGN.md's simulation model. Arrays are per joint of
/// the chain, base to tip.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ServoSpec {
    /// Stiffness of each joint's position loop on the integrated reference, N m / rad.
    pub stiffness_nm_per_rad: Vec<f64>,
    /// Damping of each joint's velocity loop, N m s / rad.
    pub damping_nms_per_rad: Vec<f64>,
    /// Each joint reference's acceleration limit, rad/s^2.
    pub max_acceleration_rad_s2: Vec<f64>,
    /// |q_ref - q| above this is a `following_error` fault, rad.
    pub following_error_rad: f64,
    /// Settling time at the desired and at the initial configuration, s.
    #[serde(default = "default_settle_s")]
    pub settle_s: f64,
}

fn default_settle_s() -> f64 {
    1.0
}

/// `[ik]`: the damped-least-squares schedule of the resolved-rate IK.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct IkSpec {
    /// The DLS damping starts when sigma_min falls below this (kinematics crate's `Damping`).
    pub sigma_threshold: f64,
    /// Damping lambda at sigma_min = 0.
    pub lambda_max: f64,
}

impl Default for IkSpec {
    /// The kinematics crate's default schedule (eps = lambda_max = 0.02).
    fn default() -> Self {
        Self {
            sigma_threshold: 0.02,
            lambda_max: 0.02,
        }
    }
}

/// What the user tells vision about the plate: the branch choice of the first
/// frames starts from this prior, never from the simulator's truth.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VisionSpec {
    /// The plate normal n* expected in the desired camera frame F* (any non-zero
    /// length). The default `[0, 0, 1]` says the plate faces the taught camera.
    #[serde(default = "default_normal_prior")]
    pub normal_prior: [f64; 3],
    /// Half-angle of the cone around `normal_prior` in which decomposition
    /// branches are admitted on the first frame; motion then confirms one.
    #[serde(default = "default_normal_cone_deg")]
    pub normal_cone_deg: f64,
    /// The pixel noise the user expects (standard deviation per coordinate): the
    /// floor of the tracker's robust scale and the unit of its branch test.
    #[serde(default = "default_noise_px")]
    pub noise_px: f64,
    /// The rounding step of the delivered pixel coordinates, px (1 for a
    /// detector that reports whole pixels; 0: none). Its error does not
    /// average over the frames of a still camera, so the convergence rule
    /// counts it as a bias.
    #[serde(default)]
    pub quantization_px: f64,
    /// The camera model vision and the controller believe in (a calibration);
    /// each key defaults to the true camera's value.
    #[serde(default, skip_serializing_if = "BelievedCameraSpec::is_empty")]
    pub believed: BelievedCameraSpec,
}

impl Default for VisionSpec {
    fn default() -> Self {
        Self {
            normal_prior: default_normal_prior(),
            normal_cone_deg: default_normal_cone_deg(),
            noise_px: default_noise_px(),
            quantization_px: 0.0,
            believed: BelievedCameraSpec::default(),
        }
    }
}

/// The believed camera model, `[vision.believed]`: a key left out takes the true
/// camera's value (`[camera]`), so an empty table is a perfect calibration.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BelievedCameraSpec {
    /// Believed focal length along x, px.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fx_px: Option<f64>,
    /// Believed focal length along y, px.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fy_px: Option<f64>,
    /// Believed principal point column, px.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cx_px: Option<f64>,
    /// Believed principal point row, px.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cy_px: Option<f64>,
    /// `[k1, k2, p1, p2, k3]`, OpenCV's convention.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub distortion: Option<[f64; 5]>,
}

impl BelievedCameraSpec {
    /// No key given: the believed model is the true one.
    pub fn is_empty(&self) -> bool {
        *self == Self::default()
    }
}

fn default_normal_prior() -> [f64; 3] {
    [0.0, 0.0, 1.0]
}

/// The vision crate's default: wide, because the false branch inside the cone
/// is rejected by motion, not by the cone.
fn default_normal_cone_deg() -> f64 {
    servo_vision::DEFAULT_NORMAL_CONE_DEG
}

fn default_noise_px() -> f64 {
    servo_vision::DEFAULT_NOISE_PX
}

/// Convergence and fault thresholds, on measured quantities only.
///
/// Converged (DESIGN.md, "The convergence rule"): over some window of the
/// last `hold_s` to `hold_max_s` of frames, the tracker's pose estimates are
/// still (no drift between the window's halves, no scatter beyond what
/// `vision.noise_px` predicts), and the mean estimate's confidence bound, at
/// `confidence`, with the pixel noise propagated through each frame's fit,
/// the taught image's own noise and `vision.quantization_px`, lies within
/// `true_rotation_deg` and `true_translation`. What the stated measurement
/// cannot resolve it never declares.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StopSpec {
    /// The rotation from the taught pose the rule must show the camera to be
    /// within, degrees.
    pub true_rotation_deg: f64,
    /// The translation from the taught pose over the plane distance d*
    /// (|x_f| / d* = |x_h|, dimensionless: 2.2e-3 is 1 mm at d* = 0.45 m) the
    /// rule must show the camera to be within; a planar image gives no
    /// metric scale.
    pub true_translation: f64,
    /// One-sided confidence of the bound.
    #[serde(default = "default_confidence")]
    pub confidence: f64,
    /// The shortest window, s.
    #[serde(default = "default_hold_s")]
    pub hold_s: f64,
    /// The longest window, s (a longer window averages more noise down).
    #[serde(default = "default_hold_max_s")]
    pub hold_max_s: f64,
    /// `singularity` fault when sigma_min stays below this ...
    pub sigma_min: f64,
    /// ... for longer than this, s.
    pub singular_for_s: f64,
}

fn default_confidence() -> f64 {
    0.95
}

fn default_hold_max_s() -> f64 {
    10.0
}

fn default_hold_s() -> f64 {
    1.0
}

/// The judge's tolerance on the true pose (DESIGN.md, "Verdicts against the
/// truth"): a run truly converged when the mean true error over its last
/// second is within both bounds. Evaluation only: the summary and the sweep
/// tables report it beside the measured verdict, and nothing in the loop
/// reads it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EvaluationSpec {
    /// Bound on the mean true translation error, m.
    #[serde(default = "default_true_translation_m")]
    pub true_translation_m: f64,
    /// Bound on the mean true rotation error, degrees.
    #[serde(default = "default_true_rotation_deg")]
    pub true_rotation_deg: f64,
}

impl Default for EvaluationSpec {
    fn default() -> Self {
        Self {
            true_translation_m: default_true_translation_m(),
            true_rotation_deg: default_true_rotation_deg(),
        }
    }
}

fn default_true_translation_m() -> f64 {
    1e-3
}

fn default_true_rotation_deg() -> f64 {
    0.1
}
