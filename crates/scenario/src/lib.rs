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
pub mod files;
mod overrides;
pub mod schema;
pub mod validate;

#[cfg(test)]
mod tests;

use std::collections::BTreeMap;
use std::path::PathBuf;

pub use config::{
    BaselineGains, CameraConfig, Config, ControllerConfig, ConvergenceRule, Imperfections, Law,
    PhysicsConfig, Placement, RobotFiles, ServoConfig, SingularityRule, TargetConfig, VisionConfig,
};
pub use files::{export, resolve, shipped_dir, shipped_names, shipped_text};
pub use schema::{FeatureMode, GainsChoice, Mode, Scenario, CONTROLLERS, GAIN_KEYS};

use files::{directory_of, parse_table, read_with_base, MAX_BASE_DEPTH};

/// Errors of loading, overriding and validating a scenario. Each names the
/// file or the dotted key and what is allowed.
#[derive(Debug, thiserror::Error)]
pub enum ScenarioError {
    /// The file cannot be read.
    #[error("{path}: cannot read the scenario file: {source}")]
    Read {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// Neither a file nor a shipped name.
    #[error(
        "unknown scenario `{name}`: not a shipped scenario ({shipped}) and no file of that name"
    )]
    UnknownName {
        /// What was asked for.
        name: String,
        /// The shipped names, comma-separated.
        shipped: String,
    },
    /// The shipped scenarios cannot be written out where they are read from.
    #[error("{}: cannot write the shipped scenarios there ({message}); set XDG_CACHE_HOME to a writable directory, or pass a scenario file's path", path.display())]
    Shipped {
        /// The file that could not be written (the last place tried).
        path: PathBuf,
        /// Why.
        message: String,
    },
    /// `servo scenario export` cannot write a file.
    #[error("{}: {message}", path.display())]
    Export {
        /// The file or directory.
        path: PathBuf,
        /// What is wrong and what to do.
        message: String,
    },
    /// Malformed TOML or a key the schema does not know.
    #[error("{path}: {message}")]
    Parse {
        /// The file (or origin) that holds the error.
        path: String,
        /// The parser's message.
        message: String,
    },
    /// A `--set` assignment that cannot be applied.
    #[error("--set {assignment}: {message}")]
    Override {
        /// The assignment as given.
        assignment: String,
        /// What is wrong with it.
        message: String,
    },
    /// A value out of range.
    #[error("{key}: {message}")]
    Invalid {
        /// The dotted key.
        key: String,
        /// The value and what is allowed.
        message: String,
    },
    /// A `base` chain that does not end.
    #[error("{path}: `base` chains through more than {MAX_BASE_DEPTH} scenarios (a cycle?); a scenario's base must not lead back to it")]
    BaseTooDeep {
        /// The file at which the chain was cut.
        path: PathBuf,
    },
}

pub(crate) fn invalid(key: &str, message: impl Into<String>) -> ScenarioError {
    ScenarioError::Invalid {
        key: key.to_owned(),
        message: message.into(),
    }
}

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

fn from_table(
    mut table: toml::Table,
    origin: &str,
    base_dir: PathBuf,
    overrides: &[String],
) -> Result<LoadedScenario, ScenarioError> {
    // The file alone must be well-formed, so that an error after an override is that override's.
    let file: Scenario =
        table
            .clone()
            .try_into()
            .map_err(|e: toml::de::Error| ScenarioError::Parse {
                path: origin.to_owned(),
                message: e.message().to_owned(),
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
