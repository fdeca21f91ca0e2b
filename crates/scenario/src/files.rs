//! Scenario files: the shipped ones, resolving a name or a path, and `base`
//! chains (a variant states only what it changes; tables merge key by key,
//! `[desired]` and `[initial]` are replaced whole, a base's relative robot
//! paths stay the base's).

use std::path::{Path, PathBuf};

use crate::schema::GAIN_KEYS;
use crate::ScenarioError;

/// How many `base` links a scenario may chain through.
pub(crate) const MAX_BASE_DEPTH: usize = 8;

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

pub(crate) fn directory_of(path: &Path) -> PathBuf {
    path.parent()
        .map(Path::to_path_buf)
        .unwrap_or_else(|| PathBuf::from("."))
}

pub(crate) fn parse_table(text: &str, origin: &str) -> Result<toml::Table, ScenarioError> {
    toml::from_str(text).map_err(|e| ScenarioError::Parse {
        path: origin.to_owned(),
        message: e.to_string().trim_end().to_owned(),
    })
}

/// The file's table with its `base` (if any) merged underneath.
pub(crate) fn read_with_base(path: &Path, depth: usize) -> Result<toml::Table, ScenarioError> {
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
    one_gain_choice(&table, &origin)?;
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

/// Refuses a layer (one file) that sets `controller.gains` and explicit gains
/// too, naming both.
pub(crate) fn one_gain_choice(table: &toml::Table, origin: &str) -> Result<(), ScenarioError> {
    let Some(toml::Value::Table(controller)) = table.get("controller") else {
        return Ok(());
    };
    if !controller.contains_key("gains") {
        return Ok(());
    }
    let explicit: Vec<String> = GAIN_KEYS
        .iter()
        .filter(|k| controller.contains_key(**k))
        .map(|k| format!("controller.{k}"))
        .collect();
    if explicit.is_empty() {
        return Ok(());
    }
    Err(ScenarioError::Parse {
        path: origin.to_owned(),
        message: format!(
            "controller.gains and {} are both set; `gains = \"certified\"` chooses the gains itself: remove {} or controller.gains",
            explicit.join(", "),
            explicit.join(", ")
        ),
    })
}

/// A layer's choice of gains replaces the layers' below: `controller.gains`
/// drops their `k_v`, `k_w`, `k_n1`, and explicit gains drop their `gains`.
pub(crate) fn replace_gain_choice(under: &mut toml::Table, over_controller: &toml::Table) {
    let Some(toml::Value::Table(below)) = under.get_mut("controller") else {
        return;
    };
    if over_controller.contains_key("gains") {
        for key in GAIN_KEYS {
            below.remove(key);
        }
    } else if GAIN_KEYS.iter().any(|k| over_controller.contains_key(*k)) {
        below.remove("gains");
    }
}

/// `over`'s keys replace `under`'s; tables present in both merge key by key,
/// except the [`WHOLE_TABLES`] at the top level.
fn merge_into(under: &mut toml::Table, over: toml::Table) {
    if let Some(toml::Value::Table(controller)) = over.get("controller") {
        replace_gain_choice(under, controller);
    }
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
