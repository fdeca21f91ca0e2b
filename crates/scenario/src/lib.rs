//! servo-scenario: the description of one run of the bench.
//!
//! A scenario file is flat TOML ([`schema`]) so that `--set key.path=value`
//! reaches every key (`overrides`); it may start from another scenario
//! (`base = "default"`, [`files`]). [`validate`] checks every range once, with
//! an error naming the dotted key and what is allowed, and returns a typed
//! [`Config`] ([`config`]): the law as an enum with its own settings, poses
//! as isometries, intrinsics as `Intrinsics`. Downstream code needs no
//! re-validation.
//!
//! Pure: no physics, no recording; the only files read are scenario files.
//! The shipped scenarios and their arm are compiled in and written out to a
//! cache directory on first use ([`shipped_dir`]).

#![warn(missing_docs)]

pub mod config;
mod error;
pub mod files;
mod overrides;
pub mod schema;
pub mod validate;

#[cfg(test)]
mod tests;

use std::collections::BTreeMap;
use std::path::PathBuf;

pub use config::{
    BacksteppingControl, BelievedDynamics, CameraConfig, Config, ControllerConfig, ConvergenceRule,
    Defocus, ImageFormation, Imperfections, Law, Lighting, Payload, PhysicsConfig, Placement,
    RobotFiles, ServoConfig, ShotNoise, SingularityRule, TagLayout, TargetConfig, TorqueControl,
    TrueTolerance, VisionConfig,
};
pub(crate) use error::invalid;
pub use error::ScenarioError;
pub use files::{export, resolve, shipped_dir, shipped_names, shipped_text};
pub use schema::{FeatureMode, GainsChoice, LawName, Mode, Scenario, TorqueLaw, GAIN_KEYS};

use files::{directory_of, parse_table, read_with_base};

/// A scenario as loaded: the flat file (what `servo scenario print` shows), the
/// typed configuration it validated into, and where it came from.
#[derive(Debug, Clone, PartialEq)]
pub struct LoadedScenario {
    /// The flat scenario, every default filled in, overrides applied.
    pub scenario: Scenario,
    /// The validated configuration.
    pub config: Config,
    /// Directory relative paths are resolved against.
    pub base_dir: PathBuf,
    /// `--set` overrides applied, key -> value, in key order.
    pub overrides: BTreeMap<String, toml::Value>,
}

impl LoadedScenario {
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

impl Scenario {
    /// The fully resolved scenario as TOML (what `servo scenario print` shows).
    pub fn to_toml(&self) -> String {
        toml::to_string_pretty(self).expect("a scenario always serializes")
    }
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

/// The scenario a merged table describes; an error names the dotted key it is at.
fn scenario_of(table: &toml::Table) -> Result<Scenario, String> {
    use serde::de::IntoDeserializer;
    serde_path_to_error::deserialize(table.clone().into_deserializer()).map_err(
        |e: serde_path_to_error::Error<toml::de::Error>| match e.path().to_string().as_str() {
            "." => e.inner().message().to_owned(),
            key => format!("`{key}`: {}", e.inner().message()),
        },
    )
}

fn from_table(
    mut table: toml::Table,
    origin: &str,
    base_dir: PathBuf,
    overrides: &[String],
) -> Result<LoadedScenario, ScenarioError> {
    // The file alone must be well-formed, so that an error after an override is that override's.
    let file = scenario_of(&table).map_err(|message| ScenarioError::Parse {
        path: origin.to_owned(),
        message,
    })?;
    let (scenario, applied) =
        overrides::apply(&mut table, overrides)?.unwrap_or((file, BTreeMap::new()));
    let config = validate::validate(&scenario, &base_dir)?;
    Ok(LoadedScenario {
        scenario,
        config,
        base_dir,
        overrides: applied,
    })
}
