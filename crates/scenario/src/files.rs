//! Scenario files: the shipped ones, resolving a name or a path, and `base`
//! chains (a variant states only what it changes; tables merge key by key,
//! `[desired]` and `[initial]` are replaced whole, a base's relative robot
//! paths stay the base's).

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use crate::schema::GAIN_KEYS;
use crate::ScenarioError;

/// How many `base` links a scenario may chain through.
pub(crate) const MAX_BASE_DEPTH: usize = 8;

/// One file compiled into the binary: its path in the repository and its text.
struct Embedded {
    path: &'static str,
    text: &'static str,
}

macro_rules! embed {
    ($path:literal) => {
        Embedded {
            path: $path,
            text: include_str!(concat!("../../../", $path)),
        }
    };
}

/// Where the shipped scenarios sit, relative to the materialized root (as in the repository).
const SCENARIO_DIR: &str = "assets/scenarios";

/// The shipped scenarios, sorted by name (a test checks this list against `assets/scenarios`).
const SCENARIOS: [Embedded; 17] = [
    embed!("assets/scenarios/apriltag.toml"),
    embed!("assets/scenarios/calibration-error.toml"),
    embed!("assets/scenarios/certified.toml"),
    embed!("assets/scenarios/default.toml"),
    embed!("assets/scenarios/large-rotation.toml"),
    embed!("assets/scenarios/latency-drops.toml"),
    embed!("assets/scenarios/mount-80.toml"),
    embed!("assets/scenarios/near-singularity.toml"),
    embed!("assets/scenarios/paper-ideal.toml"),
    embed!("assets/scenarios/rendered-realistic.toml"),
    embed!("assets/scenarios/rendered.toml"),
    embed!("assets/scenarios/soft-servos.toml"),
    embed!("assets/scenarios/target-lost.toml"),
    embed!("assets/scenarios/torque-backstepping.toml"),
    embed!("assets/scenarios/torque-computed.toml"),
    embed!("assets/scenarios/torque-inertia-error.toml"),
    embed!("assets/scenarios/torque-payload.toml"),
];

/// What the shipped scenarios refer to: the arm (its URDF references no mesh
/// or other file; a test checks that).
const REFERENCED: [Embedded; 1] = [embed!("urdf/servo_arm.urdf")];

fn embedded() -> impl Iterator<Item = &'static Embedded> {
    SCENARIOS.iter().chain(&REFERENCED)
}

fn scenario_name(file: &Embedded) -> &'static str {
    file.path
        .rsplit('/')
        .next()
        .and_then(|name| name.strip_suffix(".toml"))
        .expect("a shipped scenario is assets/scenarios/NAME.toml")
}

/// The text of a shipped scenario, as compiled into the binary.
pub fn shipped_text(name: &str) -> Option<&'static str> {
    SCENARIOS
        .iter()
        .find(|file| scenario_name(file) == name)
        .map(|file| file.text)
}

/// Names of the shipped scenarios, sorted.
pub fn shipped_names() -> Vec<String> {
    SCENARIOS
        .iter()
        .map(|file| scenario_name(file).to_owned())
        .collect()
}

/// The directory of the shipped scenarios on disk.
///
/// They are compiled into the binary and written out, on first use, under
/// `$XDG_CACHE_HOME/servo25d/` (else `~/.cache/servo25d/`, else the temporary
/// directory) in a directory named after this version and the files' contents,
/// with the repository's layout (`assets/scenarios/*.toml`, `urdf/servo_arm.urdf`).
/// So a binary that is installed or moved runs them; a file's relative paths
/// (`robot.file = "../../urdf/servo_arm.urdf"`) reach the embedded arm; and
/// errors and `servo scenario print` name real files a user can open. A file
/// found with other contents (edited by hand) is written again.
pub fn shipped_dir() -> Result<PathBuf, ScenarioError> {
    static DIR: OnceLock<Result<PathBuf, (PathBuf, String)>> = OnceLock::new();
    DIR.get_or_init(|| {
        let mut last = None;
        for root in cache_roots() {
            match materialize(&root) {
                Ok(()) => return Ok(root.join(SCENARIO_DIR)),
                Err(failure) => last = Some(failure),
            }
        }
        Err(last.expect("the temporary directory is always a candidate"))
    })
    .clone()
    .map_err(|(path, message)| ScenarioError::Shipped { path, message })
}

/// Candidate roots for the shipped files, best first.
fn cache_roots() -> Vec<PathBuf> {
    let env_dir = |name: &str| {
        std::env::var_os(name)
            .map(PathBuf::from)
            .filter(|dir| dir.is_absolute())
    };
    let leaf = format!(
        "shipped-{}-{:016x}",
        env!("CARGO_PKG_VERSION"),
        contents_hash()
    );
    let mut roots: Vec<PathBuf> = env_dir("XDG_CACHE_HOME")
        .into_iter()
        .chain(env_dir("HOME").map(|home| home.join(".cache")))
        .map(|cache| cache.join("servo25d").join(&leaf))
        .collect();
    roots.push(std::env::temp_dir().join("servo25d").join(leaf));
    roots
}

/// FNV-1a over the embedded paths and texts: stable across builds and
/// platforms, so two binaries share a directory exactly when their files agree.
fn contents_hash() -> u64 {
    let mut hash: u64 = 0xcbf2_9ce4_8422_2325;
    for file in embedded() {
        for byte in file
            .path
            .bytes()
            .chain([0])
            .chain(file.text.bytes())
            .chain([0])
        {
            hash = (hash ^ u64::from(byte)).wrapping_mul(0x0100_0000_01b3);
        }
    }
    hash
}

/// Writes every embedded file under `root` that is missing or differs. Each is
/// written to a temporary name and renamed, so runs in parallel only ever see
/// whole files.
fn materialize(root: &Path) -> Result<(), (PathBuf, String)> {
    for file in embedded() {
        let path = root.join(file.path);
        write_if_changed(&path, file.text).map_err(|e| (path, e.to_string()))?;
    }
    Ok(())
}

fn write_if_changed(path: &Path, text: &str) -> std::io::Result<()> {
    if std::fs::read_to_string(path).is_ok_and(|existing| existing == text) {
        return Ok(());
    }
    let dir = directory_of(path);
    std::fs::create_dir_all(&dir)?;
    static COUNTER: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
    let unique = COUNTER.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let temporary = dir.join(format!(".writing-{}-{unique}", std::process::id()));
    std::fs::write(&temporary, text)?;
    std::fs::rename(&temporary, path).inspect_err(|_| {
        let _ = std::fs::remove_file(&temporary);
    })
}

/// Resolves `SCENARIO` as the CLI takes it: a path to an existing file, or a shipped name.
pub fn resolve(name_or_path: &str) -> Result<PathBuf, ScenarioError> {
    let as_path = Path::new(name_or_path);
    if as_path.is_file() {
        return Ok(as_path.to_path_buf());
    }
    if shipped_text(name_or_path).is_some() {
        return Ok(shipped_dir()?.join(format!("{name_or_path}.toml")));
    }
    Err(ScenarioError::UnknownName {
        name: name_or_path.to_owned(),
        shipped: shipped_names().join(", "),
    })
}

/// Writes the shipped scenario `name`, the shipped scenarios of its `base`
/// chain and the files they refer to (the arm) into `dir` (created if needed),
/// as `dir/NAME.toml`, `dir/BASE.toml`, `dir/servo_arm.urdf`, for editing.
/// Paths in the copies are rewritten to point at each other (`base =
/// "./default.toml"`, `robot.file = "servo_arm.urdf"`), comments and layout
/// kept, so that running `dir/NAME.toml` runs what `NAME` runs. A file that
/// already exists with other contents is left alone and is an error. Returns
/// the files written, the scenario first.
pub fn export(name: &str, dir: &Path) -> Result<Vec<PathBuf>, ScenarioError> {
    let mut outputs: Vec<(PathBuf, String)> = Vec::new();
    let mut next = Some(name.to_owned());
    while let Some(name) = next.take() {
        let text = shipped_text(&name).ok_or_else(|| ScenarioError::UnknownName {
            name: name.clone(),
            shipped: shipped_names().join(", "),
        })?;
        let mut document: toml_edit::DocumentMut =
            text.parse().expect("a shipped scenario is valid TOML");
        if let Some(base) = document.get("base").and_then(|b| b.as_str()) {
            let base = base.to_owned();
            document["base"] = toml_edit::value(format!("./{base}.toml"));
            next = Some(base);
        }
        if let Some(file) = document
            .get_mut("robot")
            .and_then(|robot| robot.get_mut("file"))
        {
            let shipped = Path::new(SCENARIO_DIR).join(file.as_str().unwrap_or_default());
            let referenced = REFERENCED
                .iter()
                .find(|r| normalize(&shipped) == Path::new(r.path))
                .expect("a shipped scenario's robot file is shipped");
            let file_name = Path::new(referenced.path)
                .file_name()
                .expect("a file name")
                .to_string_lossy()
                .into_owned();
            *file = toml_edit::value(file_name.as_str());
            outputs.push((dir.join(&file_name), referenced.text.to_owned()));
        }
        outputs.push((dir.join(format!("{name}.toml")), document.to_string()));
    }
    // The scenario first, then its bases, then what they refer to.
    outputs.sort_by_key(|(path, _)| path.extension().is_none_or(|e| e != "toml"));
    for (path, text) in &outputs {
        match std::fs::read_to_string(path) {
            Ok(existing) if existing == *text => {}
            Ok(_) => {
                return Err(ScenarioError::Export {
                    path: path.clone(),
                    message: "exists with other contents (your edits?); remove it or export into another directory".to_owned(),
                })
            }
            Err(_) => {}
        }
    }
    std::fs::create_dir_all(dir).map_err(|e| ScenarioError::Export {
        path: dir.to_path_buf(),
        message: format!("cannot create the directory: {e}"),
    })?;
    for (path, text) in &outputs {
        std::fs::write(path, text).map_err(|e| ScenarioError::Export {
            path: path.clone(),
            message: format!("cannot write: {e}"),
        })?;
    }
    Ok(outputs.into_iter().map(|(path, _)| path).collect())
}

/// `a/b/../../c` -> `c`: the shipped paths are relative and stay inside the repository.
fn normalize(path: &Path) -> PathBuf {
    let mut out = PathBuf::new();
    for part in path.components() {
        match part {
            std::path::Component::ParentDir => {
                out.pop();
            }
            std::path::Component::CurDir => {}
            other => out.push(other),
        }
    }
    out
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
            max_depth: MAX_BASE_DEPTH,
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

#[cfg(test)]
mod tests {
    use super::*;

    /// The repository's files, read at test time only.
    fn repository(path: &str) -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../..")
            .join(path)
    }

    fn scratch(test: &str) -> PathBuf {
        let dir =
            std::env::temp_dir().join(format!("servo25d-files-{test}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        dir
    }

    #[test]
    fn every_file_of_assets_scenarios_is_embedded_and_nothing_else() {
        let mut on_disk: Vec<String> = std::fs::read_dir(repository(SCENARIO_DIR))
            .unwrap()
            .map(|entry| entry.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        on_disk.sort();
        let embedded: Vec<String> = shipped_names()
            .iter()
            .map(|n| format!("{n}.toml"))
            .collect();
        assert_eq!(embedded, on_disk);
    }

    #[test]
    fn the_embedded_arm_refers_to_no_other_file() {
        let arm = &REFERENCED[0].text;
        assert!(arm.contains("<robot"), "not the arm");
        assert!(
            !arm.contains("filename"),
            "the arm refers to a file: embed it too"
        );
    }

    #[test]
    fn materializing_writes_the_repository_layout_and_restores_an_edited_file() {
        let root = scratch("materialize");
        materialize(&root).unwrap();
        for file in embedded() {
            assert_eq!(
                std::fs::read_to_string(root.join(file.path)).unwrap(),
                file.text
            );
        }
        let default = root.join("assets/scenarios/default.toml");
        std::fs::write(&default, "edited").unwrap();
        materialize(&root).unwrap();
        assert_eq!(
            std::fs::read_to_string(&default).unwrap(),
            shipped_text("default").unwrap()
        );
        std::fs::remove_dir_all(root).unwrap();
    }

    #[test]
    fn a_shipped_name_resolves_to_the_written_out_copy_whose_robot_path_reaches_the_arm() {
        let path = resolve("default").unwrap();
        assert!(!path.starts_with(repository("")), "{}", path.display());
        let loaded = crate::load("default", &[]).unwrap();
        assert_eq!(
            std::fs::read_to_string(&loaded.config.robot.file).unwrap(),
            REFERENCED[0].text
        );
    }

    #[test]
    fn an_exported_scenario_and_its_base_load_as_the_shipped_one() {
        let dir = scratch("export");
        let written = export("latency-drops", &dir).unwrap();
        let names: Vec<_> = written
            .iter()
            .map(|p| p.file_name().unwrap().to_string_lossy().into_owned())
            .collect();
        assert_eq!(
            names,
            ["latency-drops.toml", "default.toml", "servo_arm.urdf"]
        );
        let exported = dir.join("latency-drops.toml");
        // Comments are kept for the reader.
        assert!(std::fs::read_to_string(&exported).unwrap().contains('#'));
        // The base is the exported copy: an edit there reaches the variant.
        let base = std::fs::read_to_string(dir.join("default.toml")).unwrap();
        let mine = crate::load(exported.to_str().unwrap(), &[]).unwrap();
        let shipped = crate::load("latency-drops", &[]).unwrap();
        assert_eq!(mine.config.robot.file, dir.join("servo_arm.urdf"));
        let mut same = mine.scenario.clone();
        same.robot.file = shipped.scenario.robot.file.clone();
        assert_eq!(same, shipped.scenario);
        std::fs::write(
            dir.join("default.toml"),
            base.replace("seed = 1", "seed = 77"),
        )
        .unwrap();
        let edited = crate::load(exported.to_str().unwrap(), &[]).unwrap();
        assert_ne!(
            edited.scenario, mine.scenario,
            "the variant ignored its exported base"
        );
        // Exporting again would overwrite that edit: refused.
        let err = export("latency-drops", &dir).unwrap_err().to_string();
        assert!(
            err.contains("default.toml") && err.contains("other contents"),
            "{err}"
        );
        std::fs::remove_dir_all(dir).unwrap();
    }

    #[test]
    fn exporting_an_unknown_name_lists_the_shipped_ones() {
        let err = export("nope", &scratch("unknown")).unwrap_err().to_string();
        assert!(err.contains("nope") && err.contains("default"), "{err}");
    }
}
