//! Scenarios: the TOML description of one run, its validation, and `--set` overrides.
//!
//! A scenario file is strict: every table denies unknown keys, every number is
//! range-checked by [`Scenario::validate`] with an error naming the dotted key
//! and the allowed range. Relative paths inside a file (the robot file, package
//! roots) are relative to the directory of the scenario file.
//!
//! A file may start from another scenario: `base = "default"` (a shipped name,
//! or a path relative to the file) takes every key of that scenario, and the
//! file's own keys replace them, table by table (`[desired]` and `[initial]`
//! are replaced whole). So a variant states only what it changes. The base's
//! relative paths stay relative to the base's directory.
//!
//! Units are in the key names (`_m`, `_deg`, `_rad`, `_s`, `_hz`, `_px`);
//! degrees appear only here, at the user-facing edge.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

/// Errors of loading, overriding and validating a scenario. Each names the
/// file or the dotted key and what is allowed.
#[derive(Debug, thiserror::Error)]
pub enum ScenarioError {
    #[error("{path}: cannot read the scenario file: {source}")]
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error(
        "unknown scenario `{name}`: not a shipped scenario ({shipped}) and no file of that name"
    )]
    UnknownName { name: String, shipped: String },
    #[error("unknown scenario `{name}`: no file of that name, and the shipped scenarios are not at {} (this binary was built from a checkout that has since moved); pass a scenario file's path, or run the binary built in the repository", dir.display())]
    ShippedDirMissing { name: String, dir: PathBuf },
    #[error("{path}: {message}")]
    Parse { path: String, message: String },
    #[error("--set {assignment}: {message}")]
    Override { assignment: String, message: String },
    #[error("{key}: {message}")]
    Invalid { key: String, message: String },
    #[error("{path}: `base` chains through more than {MAX_BASE_DEPTH} scenarios (a cycle?); a scenario's base must not lead back to it")]
    BaseTooDeep { path: PathBuf },
}

/// How many `base` links a scenario may chain through.
const MAX_BASE_DEPTH: usize = 8;

fn invalid(key: &str, message: impl Into<String>) -> ScenarioError {
    ScenarioError::Invalid {
        key: key.to_owned(),
        message: message.into(),
    }
}

/// Whether the arm's dynamics are simulated.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Mode {
    /// Rapier multibody, joint servos, gravity.
    #[default]
    Dynamic,
    /// The control crate's ideal kinematic loop: the commanded twist integrated
    /// exactly, no arm (DESIGN.md, "Simulation model").
    Kinematic,
}

/// One run, as written in `assets/scenarios/*.toml`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    pub name: String,
    #[serde(default)]
    pub description: String,
    /// Seeds every random draw (noise, drops, outliers).
    pub seed: u64,
    /// Servo time budget from t = 0; reaching it is a timeout.
    pub duration_s: f64,
    /// Frames averaged into the desired image p*.
    #[serde(default = "default_teach_frames")]
    pub teach_frames: usize,
    #[serde(default)]
    pub mode: Mode,
    pub robot: RobotSpec,
    pub camera: CameraSpec,
    pub mount: MountSpec,
    pub target: TargetSpec,
    /// Where the image is taught.
    pub desired: Placement,
    /// Where servoing starts.
    pub initial: Placement,
    pub controller: ControllerSpec,
    #[serde(default)]
    pub physics: PhysicsSpec,
    pub servo: ServoSpec,
    #[serde(default)]
    pub ik: IkSpec,
    #[serde(default)]
    pub vision: VisionSpec,
    pub stop: StopSpec,
}

fn default_teach_frames() -> usize {
    300
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobotSpec {
    /// URDF file, relative to the scenario file's directory.
    pub file: PathBuf,
    pub base_link: String,
    pub tip_link: String,
    /// Roots for `package://` URIs, relative to the scenario file's directory.
    #[serde(default)]
    pub package_paths: Vec<PathBuf>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraSpec {
    pub fx_px: f64,
    pub fy_px: f64,
    pub cx_px: f64,
    pub cy_px: f64,
    pub width_px: u32,
    pub height_px: u32,
    /// Must divide the physics rate into a whole number of steps.
    pub rate_hz: f64,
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
    pub angle_deg: f64,
    /// t_off: camera centre in the flange frame.
    pub translation_m: [f64; 3],
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TargetSpec {
    /// Origin of the target frame (centre of the marker face) in the world.
    pub position_m: [f64; 3],
    /// Orientation, URDF fixed-axis roll-pitch-yaw.
    pub rpy_deg: [f64; 3],
    /// Side of the square plate.
    pub size_m: f64,
    pub thickness_m: f64,
    /// Features on the marker face (z = 0 of the target frame), in order of their IDs.
    pub features_m: Vec<[f64; 2]>,
}

/// A configuration given either as joint values or as a camera pose relative
/// to the target (solved by pose IK with the true mount).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Placement {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub joints_rad: Option<Vec<f64>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub camera: Option<CameraPlacement>,
    /// Seed of the pose IK when `camera` is given.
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
    pub position_m: [f64; 3],
    #[serde(default = "default_axis")]
    pub axis: [f64; 3],
    #[serde(default)]
    pub angle_deg: f64,
}

fn default_axis() -> [f64; 3] {
    [0.0, 0.0, 1.0]
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ControllerSpec {
    /// One of [`CONTROLLERS`].
    pub name: String,
    pub k_v: f64,
    pub k_w: f64,
    /// The robust law's damping gain; `None` is refused for `robust`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub k_n1: Option<f64>,
    /// Bound on the unknown mount rotation angle.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub theta_0_max_deg: Option<f64>,
    /// Upper bound on z1*, the reference feature's desired depth.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub z_max_m: Option<f64>,
    /// Bound on the camera offset ||t_off||.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub t_max_m: Option<f64>,
    /// Lower bound on z1* for the sampled-loop gain check (robust law).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub z_min_m: Option<f64>,
    /// Bound on |m_1*| (reference feature's desired normalized coordinates) for that check.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reference_offset_max: Option<f64>,
    /// The baselines' guess of z1*.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub z_guess_m: Option<f64>,
    /// Index of the reference feature; default: nearest the desired principal point.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reference_feature: Option<usize>,
}

/// Controller names a scenario may use.
pub const CONTROLLERS: [&str; 4] = ["robust", "classic", "ibvs", "pbvs"];

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PhysicsSpec {
    pub rate_hz: f64,
    pub solver_iterations: usize,
    pub gravity_m_s2: f64,
}

impl Default for PhysicsSpec {
    fn default() -> Self {
        // DESIGN.md, Rapier notes: 1 kHz, one solver iteration tracks as well as 4 at a third of the cost.
        Self {
            rate_hz: 1000.0,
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
    pub stiffness_nm_per_rad: Vec<f64>,
    pub damping_nms_per_rad: Vec<f64>,
    pub max_acceleration_rad_s2: Vec<f64>,
    /// |q_ref - q| above this is a `following_error` fault.
    pub following_error_rad: f64,
    /// Settling time at the desired and at the initial configuration.
    #[serde(default = "default_settle_s")]
    pub settle_s: f64,
}

fn default_settle_s() -> f64 {
    1.0
}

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

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VisionSpec {
    /// Half-angle of the cone around the taught normal prior that selects the
    /// decomposition branch on the first frame.
    pub normal_cone_deg: f64,
}

impl Default for VisionSpec {
    fn default() -> Self {
        Self {
            // The second physically valid normal is often 10-30 deg from the first (13.6 deg
            // under 0.3 px noise in the default scene, seed 2); the prior is the taught view.
            normal_cone_deg: 8.0,
        }
    }
}

/// Convergence and fault thresholds, on measured quantities only.
///
/// Converged: the mean of the measured error vectors e_v and e_w = u theta over
/// the frames of the last `hold_s` (a full window) has ||mean e_v|| below
/// `image_error` and ||mean e_w|| below `rotation_deg`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StopSpec {
    /// Converged when ||e_v|| (dimensionless, eqs. 21-24) stays below this ...
    pub image_error: f64,
    /// ... and the measured rotation angle theta stays below this ...
    pub rotation_deg: f64,
    /// ... for this long.
    #[serde(default = "default_hold_s")]
    pub hold_s: f64,
    /// `singularity` fault when sigma_min stays below this ...
    pub sigma_min: f64,
    /// ... for longer than this.
    pub singular_for_s: f64,
}

fn default_hold_s() -> f64 {
    1.0
}

/// Where a scenario came from, for resolving relative paths and for the summary.
#[derive(Debug, Clone, PartialEq)]
pub struct LoadedScenario {
    pub scenario: Scenario,
    /// Directory relative paths are resolved against.
    pub base_dir: PathBuf,
    /// `--set` overrides applied, key -> value, in the order given.
    pub overrides: BTreeMap<String, toml::Value>,
}

/// Directory of the shipped scenarios (`assets/scenarios` of this repository).
pub fn shipped_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/scenarios")
}

/// Names of the shipped scenarios, sorted.
pub fn shipped_names() -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(shipped_dir())
        .into_iter()
        .flatten()
        .flatten()
        .filter_map(|entry| {
            let path = entry.path();
            (path.extension()? == "toml").then(|| path.file_stem()?.to_str().map(str::to_owned))?
        })
        .collect();
    names.sort();
    names
}

/// Resolves `SCENARIO` as the CLI takes it: a path to an existing file, or a shipped name.
pub fn resolve(name_or_path: &str) -> Result<PathBuf, ScenarioError> {
    let as_path = Path::new(name_or_path);
    if as_path.is_file() {
        return Ok(as_path.to_path_buf());
    }
    let shipped = shipped_dir().join(format!("{name_or_path}.toml"));
    if !name_or_path.contains(['/', '\\']) && shipped.is_file() {
        return Ok(shipped);
    }
    if !shipped_dir().is_dir() {
        return Err(ScenarioError::ShippedDirMissing {
            name: name_or_path.to_owned(),
            dir: shipped_dir(),
        });
    }
    Err(ScenarioError::UnknownName {
        name: name_or_path.to_owned(),
        shipped: shipped_names().join(", "),
    })
}

/// Loads a scenario by name or path, applies `--set` overrides (`key.path=value`,
/// value in TOML syntax) and validates the result.
pub fn load(name_or_path: &str, overrides: &[String]) -> Result<LoadedScenario, ScenarioError> {
    let path = resolve(name_or_path)?;
    let table = read_with_base(&path, 0)?;
    from_table(
        table,
        &path.display().to_string(),
        directory_of(&path),
        overrides,
    )
}

fn directory_of(path: &Path) -> PathBuf {
    path.parent()
        .map(Path::to_path_buf)
        .unwrap_or_else(|| PathBuf::from("."))
}

fn parse_table(text: &str, origin: &str) -> Result<toml::Table, ScenarioError> {
    toml::from_str(text).map_err(|e| ScenarioError::Parse {
        path: origin.to_owned(),
        message: e.to_string().trim_end().to_owned(),
    })
}

/// The file's table with its `base` (if any) merged underneath.
fn read_with_base(path: &Path, depth: usize) -> Result<toml::Table, ScenarioError> {
    if depth > MAX_BASE_DEPTH {
        return Err(ScenarioError::BaseTooDeep {
            path: path.to_path_buf(),
        });
    }
    let text = std::fs::read_to_string(path).map_err(|source| ScenarioError::Read {
        path: path.to_path_buf(),
        source,
    })?;
    let origin = path.display().to_string();
    let mut table = parse_table(&text, &origin)?;
    let Some(base) = table.remove("base") else {
        return Ok(table);
    };
    let base = base.as_str().ok_or_else(|| ScenarioError::Parse {
        path: origin.clone(),
        message: "`base` must be a string: a shipped scenario name or a path to a scenario file"
            .to_owned(),
    })?;
    let dir = directory_of(path);
    let base_path = if base.contains(['/', '\\']) {
        dir.join(base)
    } else {
        resolve(base)?
    };
    let mut merged = read_with_base(&base_path, depth + 1)?;
    let base_dir = directory_of(&base_path);
    if base_dir != dir {
        rebase_paths(&mut merged, &base_dir);
    }
    merge_into(&mut merged, table);
    Ok(merged)
}

/// Makes the base's relative paths (robot file, package roots) absolute, so
/// that they keep pointing where the base meant them to.
fn rebase_paths(table: &mut toml::Table, base_dir: &Path) {
    let Some(toml::Value::Table(robot)) = table.get_mut("robot") else {
        return;
    };
    // Absolute, not just joined: the variant resolves relative paths against its own directory.
    let rebase = |value: &mut toml::Value| {
        if let toml::Value::String(path) = value {
            if Path::new(path.as_str()).is_relative() {
                let joined = base_dir.join(path.as_str());
                *path = std::path::absolute(&joined)
                    .unwrap_or(joined)
                    .display()
                    .to_string();
            }
        }
    };
    if let Some(file) = robot.get_mut("file") {
        rebase(file);
    }
    if let Some(toml::Value::Array(roots)) = robot.get_mut("package_paths") {
        roots.iter_mut().for_each(rebase);
    }
}

/// Tables a variant replaces whole: a placement is one thing (joint values or
/// one camera pose), not a set of keys to mix with the base's.
const WHOLE_TABLES: [&str; 2] = ["desired", "initial"];

/// `over`'s keys replace `under`'s; tables present in both merge key by key,
/// except the [`WHOLE_TABLES`] at the top level.
fn merge_into(under: &mut toml::Table, over: toml::Table) {
    for (key, value) in over {
        if WHOLE_TABLES.contains(&key.as_str()) {
            under.insert(key, value);
        } else {
            merge_tables(under, key, value);
        }
    }
}

fn merge_tables(under: &mut toml::Table, key: String, value: toml::Value) {
    match (under.get_mut(&key), value) {
        (Some(toml::Value::Table(below)), toml::Value::Table(above)) => {
            for (key, value) in above {
                merge_tables(below, key, value);
            }
        }
        (_, value) => {
            under.insert(key, value);
        }
    }
}

/// Parses scenario text (`origin` names it in errors), applies overrides and
/// validates. The text is a complete scenario: a `base` key is only followed
/// by [`load`], which knows the file's directory.
pub fn from_toml_str(
    text: &str,
    origin: &str,
    base_dir: PathBuf,
    overrides: &[String],
) -> Result<LoadedScenario, ScenarioError> {
    from_table(parse_table(text, origin)?, origin, base_dir, overrides)
}

fn from_table(
    mut table: toml::Table,
    origin: &str,
    base_dir: PathBuf,
    overrides: &[String],
) -> Result<LoadedScenario, ScenarioError> {
    // The file alone must be well-formed, so that an error after an override is that override's.
    let mut scenario: Scenario =
        table
            .clone()
            .try_into()
            .map_err(|e: toml::de::Error| ScenarioError::Parse {
                path: origin.to_owned(),
                message: e.message().to_owned(),
            })?;
    let mut applied = BTreeMap::new();
    for assignment in overrides {
        let (key, value) = parse_assignment(assignment)?;
        set_path(&mut table, &key, value.clone()).map_err(|message| ScenarioError::Override {
            assignment: assignment.clone(),
            message,
        })?;
        scenario =
            table
                .clone()
                .try_into()
                .map_err(|e: toml::de::Error| ScenarioError::Override {
                    assignment: assignment.clone(),
                    message: format!("`{key}`: {}", e.message()),
                })?;
        applied.insert(key, value);
    }
    scenario.validate()?;
    Ok(LoadedScenario {
        scenario,
        base_dir,
        overrides: applied,
    })
}

/// Splits `key.path=value` and parses the value as TOML.
fn parse_assignment(assignment: &str) -> Result<(String, toml::Value), ScenarioError> {
    let fail = |message: String| ScenarioError::Override {
        assignment: assignment.to_owned(),
        message,
    };
    let (key, value) = assignment
        .split_once('=')
        .ok_or_else(|| fail("expected key.path=value".into()))?;
    let key = key.trim();
    if key.is_empty()
        || key.split('.').any(|part| {
            part.is_empty() || !part.chars().all(|c| c.is_ascii_alphanumeric() || c == '_')
        })
    {
        return Err(fail(format!(
            "`{key}` is not a dotted key (letters, digits and `_` separated by `.`)"
        )));
    }
    let document: toml::Table = toml::from_str(&format!("value = {value}")).map_err(|_| {
        fail(format!(
            "`{value}` is not a TOML value (strings need quotes, e.g. {key}='\"robust\"'; arrays: [1.0, 2.0])"
        ))
    })?;
    let value = document
        .get("value")
        .cloned()
        .ok_or_else(|| fail("missing value".into()))?;
    Ok((key.to_owned(), value))
}

/// Sets a dotted path in a TOML table, creating intermediate tables; refuses
/// to descend into a non-table.
fn set_path(table: &mut toml::Table, key: &str, value: toml::Value) -> Result<(), String> {
    let mut parts: Vec<&str> = key.split('.').collect();
    let last = parts.pop().expect("non-empty key");
    let mut current = table;
    let mut walked = String::new();
    for part in parts {
        if !walked.is_empty() {
            walked.push('.');
        }
        walked.push_str(part);
        let entry = current
            .entry(part.to_owned())
            .or_insert_with(|| toml::Value::Table(toml::Table::new()));
        current = entry
            .as_table_mut()
            .ok_or_else(|| format!("`{walked}` is a value, not a table"))?;
    }
    current.insert(last.to_owned(), value);
    Ok(())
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

fn nonzero_axis(key: &str, axis: &[f64; 3]) -> Result<(), ScenarioError> {
    finite_all(key, axis)?;
    let norm = axis.iter().map(|a| a * a).sum::<f64>().sqrt();
    check(key, norm > 1e-9, || {
        format!("{axis:?} has zero length; allowed: any non-zero direction")
    })
}

impl Placement {
    fn validate(&self, key: &str) -> Result<(), ScenarioError> {
        match (&self.joints_rad, &self.camera) {
            (Some(q), None) => finite_all(&format!("{key}.joints_rad"), q),
            (None, Some(camera)) => {
                finite_all(&format!("{key}.camera.position_m"), &camera.position_m)?;
                nonzero_axis(&format!("{key}.camera.axis"), &camera.axis)?;
                check(
                    &format!("{key}.camera.angle_deg"),
                    camera.angle_deg.is_finite() && camera.angle_deg.abs() <= 180.0,
                    || {
                        format!(
                            "{} is out of range; allowed: -180 ..= 180",
                            camera.angle_deg
                        )
                    },
                )?;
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
                if let Some(seed) = &self.ik_seed_rad {
                    finite_all(&format!("{key}.ik_seed_rad"), seed)?;
                }
                Ok(())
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
}

impl Scenario {
    /// Checks every range that does not need the robot file (joint counts and
    /// limits are checked when the world is built).
    pub fn validate(&self) -> Result<(), ScenarioError> {
        check("name", !self.name.trim().is_empty(), || {
            "is empty; allowed: a non-empty name".into()
        })?;
        positive("duration_s", self.duration_s)?;
        check("teach_frames", self.teach_frames >= 1, || {
            "0 is out of range; allowed: >= 1 (300 or more averages the noise out)".into()
        })?;

        let c = &self.camera;
        positive("camera.fx_px", c.fx_px)?;
        positive("camera.fy_px", c.fy_px)?;
        check("camera.width_px", c.width_px >= 2, || {
            format!("{} is out of range; allowed: >= 2", c.width_px)
        })?;
        check("camera.height_px", c.height_px >= 2, || {
            format!("{} is out of range; allowed: >= 2", c.height_px)
        })?;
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
        positive("camera.rate_hz", c.rate_hz)?;
        check("camera.latency_frames", c.latency_frames <= 30, || {
            format!("{} is out of range; allowed: 0 ..= 30", c.latency_frames)
        })?;
        probability("camera.drop_probability", c.drop_probability)?;
        non_negative("camera.noise_px", c.noise_px)?;
        probability("camera.outlier_probability", c.outlier_probability)?;
        positive("camera.outlier_px", c.outlier_px)?;

        nonzero_axis("mount.axis", &self.mount.axis)?;
        check(
            "mount.angle_deg",
            self.mount.angle_deg.is_finite() && self.mount.angle_deg.abs() <= 180.0,
            || {
                format!(
                    "{} is out of range; allowed: -180 ..= 180",
                    self.mount.angle_deg
                )
            },
        )?;
        finite_all("mount.translation_m", &self.mount.translation_m)?;

        let t = &self.target;
        finite_all("target.position_m", &t.position_m)?;
        finite_all("target.rpy_deg", &t.rpy_deg)?;
        positive("target.size_m", t.size_m)?;
        positive("target.thickness_m", t.thickness_m)?;
        check("target.features_m", t.features_m.len() >= 4, || {
            format!(
                "has {} features; allowed: >= 4 coplanar features",
                t.features_m.len()
            )
        })?;
        for (i, f) in t.features_m.iter().enumerate() {
            let half = t.size_m / 2.0;
            check(
                &format!("target.features_m[{i}]"),
                f.iter().all(|v| v.is_finite() && v.abs() <= half),
                || format!("{f:?} lies off the plate; allowed: |x|, |y| <= size_m / 2 = {half}"),
            )?;
        }
        for i in 0..t.features_m.len() {
            for j in 0..i {
                let (a, b) = (t.features_m[i], t.features_m[j]);
                check(
                    &format!("target.features_m[{i}]"),
                    (a[0] - b[0]).hypot(a[1] - b[1]) > 1e-6,
                    || format!("coincides with features_m[{j}]; allowed: distinct features"),
                )?;
            }
        }
        check("target.features_m", !collinear(&t.features_m), || {
            "all features lie on one line; allowed: features spanning the plate, not all on one line".into()
        })?;

        self.desired.validate("desired")?;
        self.initial.validate("initial")?;

        let k = &self.controller;
        check(
            "controller.name",
            CONTROLLERS.contains(&k.name.as_str()),
            || {
                format!(
                    "`{}` is unknown; allowed: {}",
                    k.name,
                    CONTROLLERS.join(", ")
                )
            },
        )?;
        positive("controller.k_v", k.k_v)?;
        positive("controller.k_w", k.k_w)?;
        if let Some(v) = k.k_n1 {
            positive("controller.k_n1", v)?;
        }
        if let Some(v) = k.theta_0_max_deg {
            check(
                "controller.theta_0_max_deg",
                v.is_finite() && (0.0..90.0).contains(&v),
                || format!("{v} is out of range; allowed: 0 <= theta_0_max_deg < 90"),
            )?;
        }
        if let Some(v) = k.z_max_m {
            positive("controller.z_max_m", v)?;
        }
        if let Some(v) = k.t_max_m {
            non_negative("controller.t_max_m", v)?;
        }
        if let Some(v) = k.z_min_m {
            positive("controller.z_min_m", v)?;
        }
        if let Some(v) = k.reference_offset_max {
            non_negative("controller.reference_offset_max", v)?;
        }
        if let Some(v) = k.z_guess_m {
            positive("controller.z_guess_m", v)?;
        }
        if let Some(i) = k.reference_feature {
            check(
                "controller.reference_feature",
                i < t.features_m.len(),
                || {
                    format!(
                        "{i} is out of range; allowed: 0 ..= {}",
                        t.features_m.len() - 1
                    )
                },
            )?;
        }
        if k.name != "robust" {
            check("controller.z_guess_m", k.z_guess_m.is_some(), || {
                format!("is required by the `{}` law (its guess of z1*, m)", k.name)
            })?;
        }
        if k.name == "robust" {
            for (key, given) in [
                ("controller.k_n1", k.k_n1.is_some()),
                ("controller.theta_0_max_deg", k.theta_0_max_deg.is_some()),
                ("controller.z_max_m", k.z_max_m.is_some()),
                ("controller.z_min_m", k.z_min_m.is_some()),
                (
                    "controller.reference_offset_max",
                    k.reference_offset_max.is_some(),
                ),
            ] {
                check(key, given, || {
                    "is required by the robust law; allowed: see the bounds in DESIGN.md".into()
                })?;
            }
        }

        let p = &self.physics;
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

        let s = &self.servo;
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
            s.settle_s.is_finite() && s.settle_s >= 1.0,
            || format!("{} is out of range; allowed: >= 1 s", s.settle_s),
        )?;

        positive("ik.sigma_threshold", self.ik.sigma_threshold)?;
        non_negative("ik.lambda_max", self.ik.lambda_max)?;
        check(
            "vision.normal_cone_deg",
            self.vision.normal_cone_deg > 0.0 && self.vision.normal_cone_deg < 90.0,
            || {
                format!(
                    "{} is out of range; allowed: 0 < cone < 90",
                    self.vision.normal_cone_deg
                )
            },
        )?;

        let st = &self.stop;
        positive("stop.image_error", st.image_error)?;
        positive("stop.rotation_deg", st.rotation_deg)?;
        positive("stop.hold_s", st.hold_s)?;
        non_negative("stop.sigma_min", st.sigma_min)?;
        positive("stop.singular_for_s", st.singular_for_s)?;
        Ok(())
    }

    /// Physics steps per camera frame (validated to be whole).
    pub fn steps_per_frame(&self) -> usize {
        (self.physics.rate_hz / self.camera.rate_hz).round() as usize
    }

    /// The fully resolved scenario as TOML (what `servo scenario print` shows).
    pub fn to_toml(&self) -> String {
        toml::to_string_pretty(self).expect("a scenario always serializes")
    }
}

fn collinear(points: &[[f64; 2]]) -> bool {
    let Some(a) = points.first() else { return true };
    let far = points
        .iter()
        .max_by(|p, q| {
            let d = |r: &[f64; 2]| (r[0] - a[0]).hypot(r[1] - a[1]);
            d(p).total_cmp(&d(q))
        })
        .expect("non-empty");
    let (dx, dy) = (far[0] - a[0], far[1] - a[1]);
    let length = dx.hypot(dy);
    length < 1e-9
        || points
            .iter()
            .all(|p| ((p[0] - a[0]) * dy - (p[1] - a[1]) * dx).abs() / length < 1e-6)
}

impl LoadedScenario {
    /// A path from the scenario file, resolved against its directory.
    pub fn resolve_path(&self, path: &Path) -> PathBuf {
        if path.is_absolute() {
            path.to_path_buf()
        } else {
            self.base_dir.join(path)
        }
    }

    /// The overrides as JSON, for the summary.
    pub fn overrides_json(&self) -> serde_json::Map<String, serde_json::Value> {
        self.overrides
            .iter()
            .map(|(k, v)| {
                (
                    k.clone(),
                    serde_json::to_value(v).unwrap_or(serde_json::Value::Null),
                )
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn default_text() -> String {
        std::fs::read_to_string(shipped_dir().join("default.toml")).expect("the default scenario")
    }

    fn load_text(text: &str, overrides: &[&str]) -> Result<LoadedScenario, ScenarioError> {
        let overrides: Vec<String> = overrides.iter().map(|s| (*s).to_owned()).collect();
        from_toml_str(text, "test.toml", shipped_dir(), &overrides)
    }

    /// A scratch directory for scenario files, unique to this test.
    fn scratch(test: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("servo25d-{test}-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        dir
    }

    #[test]
    fn a_variant_takes_its_base_and_replaces_only_what_it_sets() {
        let dir = scratch("variant");
        // Elsewhere than the base: its robot file must still be the base's.
        let file = dir.join("mine.toml");
        std::fs::write(
            &file,
            "base = \"default\"\nname = \"mine\"\n\n[camera]\nnoise_px = 0.1\n\n\
             [initial]\njoints_rad = [0.0, -1.5, 1.5, -1.5, -1.5, 0.0]\n",
        )
        .unwrap();
        let mine = load(file.to_str().unwrap(), &[]).unwrap();
        let default = load("default", &[]).unwrap();
        assert_eq!(mine.scenario.name, "mine");
        assert_eq!(mine.scenario.camera.noise_px, 0.1);
        // Untouched keys of a touched table, and untouched tables, are the base's.
        assert_eq!(mine.scenario.camera.fx_px, default.scenario.camera.fx_px);
        assert_eq!(mine.scenario.controller, default.scenario.controller);
        assert_eq!(mine.scenario.description, default.scenario.description);
        // `[initial]` is replaced whole: the base's camera placement is gone.
        assert!(mine.scenario.initial.camera.is_none());
        assert!(mine.scenario.initial.joints_rad.is_some());
        // The base's relative robot file, resolved from the variant, is the same file.
        let robot = |l: &LoadedScenario| {
            l.resolve_path(&l.scenario.robot.file)
                .canonicalize()
                .unwrap()
        };
        assert_eq!(robot(&mine), robot(&default));

        // A variant of the variant, by relative path, and `--set` on top of both.
        std::fs::write(
            dir.join("mine-fast.toml"),
            "base = \"./mine.toml\"\nname = \"mine-fast\"\n[camera]\nrate_hz = 125.0\n",
        )
        .unwrap();
        let fast = load(
            dir.join("mine-fast.toml").to_str().unwrap(),
            &["camera.noise_px=0.0".to_owned()],
        )
        .unwrap();
        assert_eq!(fast.scenario.camera.rate_hz, 125.0);
        assert_eq!(fast.scenario.camera.noise_px, 0.0);
        assert!(fast.scenario.initial.joints_rad.is_some());
        std::fs::remove_dir_all(dir).unwrap();
    }

    #[test]
    fn bad_bases_are_errors_naming_the_file() {
        let dir = scratch("bad-base");
        let write = |name: &str, text: &str| {
            let path = dir.join(name);
            std::fs::write(&path, text).unwrap();
            path.to_str().unwrap().to_owned()
        };
        let a = write("a.toml", "base = \"./b.toml\"\nname = \"a\"\n");
        write("b.toml", "base = \"./a.toml\"\nname = \"b\"\n");
        let err = load(&a, &[]).unwrap_err();
        assert!(matches!(err, ScenarioError::BaseTooDeep { .. }), "{err}");
        let number = write("number.toml", "base = 3\n");
        let err = load(&number, &[]).unwrap_err().to_string();
        assert!(
            err.contains("number.toml") && err.contains("`base` must be a string"),
            "{err}"
        );
        let missing = write("missing.toml", "base = \"no-such-scenario\"\n");
        let err = load(&missing, &[]).unwrap_err().to_string();
        assert!(err.contains("no-such-scenario"), "{err}");
        // The variant's own keys are as strict as a whole file's.
        let unknown = write(
            "unknown.toml",
            "base = \"default\"\n[camera]\nnoise = 0.1\n",
        );
        let err = load(&unknown, &[]).unwrap_err().to_string();
        assert!(
            err.contains("unknown.toml") && err.contains("noise"),
            "{err}"
        );
        std::fs::remove_dir_all(dir).unwrap();
    }

    #[test]
    fn every_shipped_scenario_parses_and_validates() {
        let names = shipped_names();
        for name in [
            "default",
            "paper-ideal",
            "large-rotation",
            "near-singularity",
            "mount-80",
            "latency-drops",
            "target-lost",
        ] {
            assert!(
                names.contains(&name.to_owned()),
                "{name} missing from {names:?}"
            );
            let loaded = load(name, &[]).unwrap_or_else(|e| panic!("{name}: {e}"));
            assert_eq!(loaded.scenario.name, name);
        }
    }

    #[test]
    fn overrides_set_dotted_keys_and_are_recorded() {
        let loaded = load_text(
            &default_text(),
            &[
                "camera.noise_px=0.0",
                "controller.name=\"classic\"",
                "controller.z_guess_m=0.5",
            ],
        )
        .unwrap();
        assert_eq!(loaded.scenario.camera.noise_px, 0.0);
        assert_eq!(loaded.scenario.controller.name, "classic");
        assert_eq!(loaded.overrides.len(), 3);
        assert_eq!(
            loaded.overrides_json()["camera.noise_px"],
            serde_json::json!(0.0)
        );
    }

    #[test]
    fn unknown_keys_and_malformed_overrides_name_the_key() {
        let text = default_text();
        let message = load_text(&text, &["camera.fps=30"])
            .unwrap_err()
            .to_string();
        assert!(
            message.contains("--set camera.fps=30") && message.contains("unknown field `fps`"),
            "{message}"
        );
        let message = load_text(&text, &["camera.noise_px"])
            .unwrap_err()
            .to_string();
        assert!(message.contains("key.path=value"), "{message}");
        let message = load_text(&text, &["controller.name=robust"])
            .unwrap_err()
            .to_string();
        assert!(
            message.contains("not a TOML value") && message.contains("quotes"),
            "{message}"
        );
        let message = load_text(&text, &["seed.x=1"]).unwrap_err().to_string();
        assert!(
            message.contains("`seed` is a value, not a table"),
            "{message}"
        );
        let message = load_text(&(text.clone() + "\nextra = 1\n"), &[])
            .unwrap_err()
            .to_string();
        assert!(
            message.contains("test.toml") && message.contains("extra"),
            "{message}"
        );
    }

    #[test]
    fn out_of_range_values_name_the_key_and_the_allowed_range() {
        let text = default_text();
        for (set, key, allowed) in [
            ("camera.noise_px=-0.1", "camera.noise_px", ">= 0"),
            (
                "camera.drop_probability=1.0",
                "camera.drop_probability",
                "0 <= p < 1",
            ),
            (
                "camera.rate_hz=45.0",
                "camera.rate_hz",
                "whole number of physics steps",
            ),
            (
                "controller.theta_0_max_deg=90.0",
                "controller.theta_0_max_deg",
                "< 90",
            ),
            (
                "controller.name=\"magic\"",
                "controller.name",
                "robust, classic, ibvs, pbvs",
            ),
            (
                "target.features_m=[[0.0, 0.0], [0.01, 0.0], [0.02, 0.0], [0.03, 0.0]]",
                "target.features_m",
                "not all on one line",
            ),
            (
                "target.features_m=[[0.0, 0.0], [0.01, 0.0], [0.0, 0.01]]",
                "target.features_m",
                ">= 4",
            ),
            ("mount.axis=[0.0, 0.0, 0.0]", "mount.axis", "non-zero"),
            (
                "initial.joints_rad=[0.0, 0.0, 0.0, 0.0, 0.0, 0.0]",
                "initial",
                "exactly one",
            ),
            ("teach_frames=0", "teach_frames", ">= 1"),
        ] {
            let message = load_text(&text, &[set]).unwrap_err().to_string();
            assert!(
                message.starts_with(key) && message.contains(allowed),
                "{set}: {message}"
            );
        }
    }
}
