//! A sweep directory: `sweep.json` (the manifest: what decides the episodes,
//! and the `servo` version) and `episodes.jsonl` (one line per finished
//! episode, written whole and flushed when the episode finishes).
//!
//! A killed sweep loses at most the episodes in flight; a line cut short by
//! the kill is dropped when the directory is opened again. Opening with a
//! different manifest is refused, naming each difference.

use std::collections::BTreeSet;
use std::fs::{File, OpenOptions};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::Mutex;

use serde::{Deserialize, Serialize};

use crate::plan::Episode;
use crate::SweepError;

/// The manifest's schema tag.
pub const MANIFEST_SCHEMA: &str = "servo.sweep/1";
/// The manifest's file name.
pub const MANIFEST: &str = "sweep.json";
/// The episode store's file name.
pub const EPISODES: &str = "episodes.jsonl";

/// What decides a sweep's episodes, as given on the command line.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Manifest {
    /// [`MANIFEST_SCHEMA`].
    pub schema: String,
    /// The `servo` version that ran it.
    pub servo_version: String,
    /// `SCENARIO` as given (a shipped name or a path).
    pub scenario: String,
    /// `--runs`.
    pub runs: u64,
    /// `--seed`.
    pub seed: u64,
    /// `--set`, in order.
    pub set: Vec<String>,
    /// `--vary`, in order.
    pub vary: Vec<String>,
    /// `--controller`, in order (empty: the scenario's own).
    pub controllers: Vec<String>,
    /// The shard this directory holds (`I/N`); `None` for a whole sweep.
    pub shard: Option<String>,
}

impl Manifest {
    /// Each difference from `other` (this one's value first), in words.
    pub fn differences(&self, other: &Manifest, ignore_shard: bool) -> Vec<String> {
        let mut out = Vec::new();
        let mut field = |name: &str, a: String, b: String| {
            if a != b {
                out.push(format!("{name}: {a} vs {b}"));
            }
        };
        field(
            "servo version",
            self.servo_version.clone(),
            other.servo_version.clone(),
        );
        field("SCENARIO", self.scenario.clone(), other.scenario.clone());
        field("--runs", self.runs.to_string(), other.runs.to_string());
        field("--seed", self.seed.to_string(), other.seed.to_string());
        field(
            "--set",
            format!("{:?}", self.set),
            format!("{:?}", other.set),
        );
        field(
            "--vary",
            format!("{:?}", self.vary),
            format!("{:?}", other.vary),
        );
        field(
            "--controller",
            format!("{:?}", self.controllers),
            format!("{:?}", other.controllers),
        );
        if !ignore_shard {
            let shard = |s: &Option<String>| s.clone().unwrap_or_else(|| "none".into());
            field("--shard", shard(&self.shard), shard(&other.shard));
        }
        out
    }
}

/// One finished episode, one line of `episodes.jsonl`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Record {
    /// The episode: id, case, controller, its parameters and overrides.
    #[serde(flatten)]
    pub episode: Episode,
    /// Its `servo run --json` summary (`servo.run/3`); `None` when its scenario was refused.
    pub summary: Option<serde_json::Value>,
    /// Why its scenario was refused (a sampled value out of range, gains the check refuses).
    pub error: Option<String>,
}

/// An open sweep directory, appending finished episodes.
pub struct Store {
    path: PathBuf,
    file: Mutex<File>,
}

impl Store {
    /// Opens `dir` for `manifest`: creates it, or resumes it when its manifest
    /// matches. Returns the store and the ids already finished.
    pub fn open(dir: &Path, manifest: &Manifest) -> Result<(Store, BTreeSet<u64>), SweepError> {
        std::fs::create_dir_all(dir).map_err(|e| io(dir, e))?;
        let manifest_path = dir.join(MANIFEST);
        if manifest_path.exists() {
            let found = read_manifest(dir)?;
            let differences = manifest.differences(&found, false);
            if !differences.is_empty() {
                return Err(SweepError::Mismatch {
                    dir: dir.to_path_buf(),
                    differences: differences.join("; "),
                });
            }
        } else {
            let text = serde_json::to_string_pretty(manifest).expect("a manifest serializes");
            std::fs::write(&manifest_path, text + "\n").map_err(|e| io(&manifest_path, e))?;
        }
        let path = dir.join(EPISODES);
        let done = if path.exists() {
            drop_torn_line(&path)?;
            read_records(&path)?
                .into_iter()
                .map(|r| r.episode.id)
                .collect()
        } else {
            BTreeSet::new()
        };
        let file = OpenOptions::new()
            .create(true)
            .append(true)
            .open(&path)
            .map_err(|e| io(&path, e))?;
        Ok((
            Store {
                path,
                file: Mutex::new(file),
            },
            done,
        ))
    }

    /// Appends one finished episode as one line, in one write, and flushes it.
    pub fn append(&self, record: &Record) -> Result<(), SweepError> {
        let mut line = serde_json::to_string(record).expect("a record serializes");
        line.push('\n');
        let mut file = self.file.lock().unwrap_or_else(|e| e.into_inner());
        file.write_all(line.as_bytes())
            .and_then(|()| file.flush())
            .map_err(|e| io(&self.path, e))
    }
}

fn io(path: &Path, source: std::io::Error) -> SweepError {
    SweepError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// Cuts a last line that a kill left without its newline.
fn drop_torn_line(path: &Path) -> Result<(), SweepError> {
    let bytes = std::fs::read(path).map_err(|e| io(path, e))?;
    if bytes.last().is_some_and(|&b| b != b'\n') {
        let keep = bytes.iter().rposition(|&b| b == b'\n').map_or(0, |i| i + 1);
        let file = OpenOptions::new()
            .write(true)
            .open(path)
            .map_err(|e| io(path, e))?;
        file.set_len(keep as u64).map_err(|e| io(path, e))?;
    }
    Ok(())
}

/// The manifest of a sweep directory.
pub fn read_manifest(dir: &Path) -> Result<Manifest, SweepError> {
    let path = dir.join(MANIFEST);
    let text = std::fs::read_to_string(&path).map_err(|e| io(&path, e))?;
    serde_json::from_str(&text).map_err(|e| SweepError::Format {
        path: path.clone(),
        message: e.to_string(),
    })
}

/// The finished episodes of an `episodes.jsonl`, in file order; a torn last line
/// (a kill mid-write) is skipped.
pub fn read_records(path: &Path) -> Result<Vec<Record>, SweepError> {
    let text = std::fs::read_to_string(path).map_err(|e| io(path, e))?;
    let complete = match text.rfind('\n') {
        Some(i) => &text[..=i],
        None => "",
    };
    complete
        .lines()
        .enumerate()
        .filter(|(_, line)| !line.trim().is_empty())
        .map(|(n, line)| {
            serde_json::from_str(line).map_err(|e| SweepError::Format {
                path: path.to_path_buf(),
                message: format!("line {}: {e}", n + 1),
            })
        })
        .collect()
}

/// Reads several sweep directories (the shards of one sweep) together: their
/// manifests must agree apart from the shard. Returns the manifest of the whole
/// sweep (no shard) and the records sorted by id, each id once.
pub fn read_sweep(dirs: &[PathBuf]) -> Result<(Manifest, Vec<Record>), SweepError> {
    let mut manifest: Option<(PathBuf, Manifest)> = None;
    let mut records = std::collections::BTreeMap::new();
    for dir in dirs {
        let found = read_manifest(dir)?;
        if let Some((first_dir, first)) = &manifest {
            let differences = found.differences(first, true);
            if !differences.is_empty() {
                return Err(SweepError::Mismatch {
                    dir: dir.clone(),
                    differences: format!(
                        "{} (this directory vs {})",
                        differences.join("; "),
                        first_dir.display()
                    ),
                });
            }
        } else {
            manifest = Some((dir.clone(), found));
        }
        let path = dir.join(EPISODES);
        if path.exists() {
            for record in read_records(&path)? {
                records.entry(record.episode.id).or_insert(record);
            }
        }
    }
    let (_, mut manifest) =
        manifest.ok_or_else(|| SweepError::Shard("no sweep directory given".into()))?;
    manifest.shard = None;
    Ok((manifest, records.into_values().collect()))
}

/// Writes `records` (sorted by id) as a whole sweep's directory: `sweep.json`
/// without a shard, and `episodes.jsonl`. Refuses a directory that holds a sweep.
pub fn write_merged(dir: &Path, manifest: &Manifest, records: &[Record]) -> Result<(), SweepError> {
    if dir.join(MANIFEST).exists() {
        return Err(SweepError::Mismatch {
            dir: dir.to_path_buf(),
            differences: "the directory already holds a sweep; merge into a new directory".into(),
        });
    }
    std::fs::create_dir_all(dir).map_err(|e| io(dir, e))?;
    let text = serde_json::to_string_pretty(manifest).expect("a manifest serializes");
    std::fs::write(dir.join(MANIFEST), text + "\n").map_err(|e| io(&dir.join(MANIFEST), e))?;
    let mut lines = String::new();
    for record in records {
        lines.push_str(&serde_json::to_string(record).expect("a record serializes"));
        lines.push('\n');
    }
    std::fs::write(dir.join(EPISODES), lines).map_err(|e| io(&dir.join(EPISODES), e))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn manifest() -> Manifest {
        Manifest {
            schema: MANIFEST_SCHEMA.into(),
            servo_version: "0.1.0".into(),
            scenario: "default".into(),
            runs: 4,
            seed: 1,
            set: vec![],
            vary: vec!["camera.noise_px=uniform(0,1)".into()],
            controllers: vec![],
            shard: None,
        }
    }

    fn record(id: u64) -> Record {
        Record {
            episode: Episode {
                id,
                case: id,
                controller: "robust".into(),
                params: Default::default(),
                overrides: vec![],
            },
            summary: None,
            error: Some("refused".into()),
        }
    }

    fn temp(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("servo-sweep-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        dir
    }

    #[test]
    fn reopening_resumes_and_drops_a_torn_last_line() {
        let dir = temp("resume");
        let (store, done) = Store::open(&dir, &manifest()).unwrap();
        assert!(done.is_empty());
        store.append(&record(0)).unwrap();
        store.append(&record(2)).unwrap();
        drop(store);
        // A kill mid-write leaves half a line.
        let mut file = OpenOptions::new()
            .append(true)
            .open(dir.join(EPISODES))
            .unwrap();
        file.write_all(b"{\"id\":3,\"ca").unwrap();
        drop(file);
        let (store, done) = Store::open(&dir, &manifest()).unwrap();
        assert_eq!(done.into_iter().collect::<Vec<_>>(), [0, 2]);
        store.append(&record(3)).unwrap();
        let ids: Vec<u64> = read_records(&dir.join(EPISODES))
            .unwrap()
            .iter()
            .map(|r| r.episode.id)
            .collect();
        assert_eq!(ids, [0, 2, 3]);
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_changed_command_or_version_is_refused_naming_what_differs() {
        let dir = temp("mismatch");
        Store::open(&dir, &manifest()).unwrap();
        let changed = Manifest {
            runs: 5,
            servo_version: "0.2.0".into(),
            ..manifest()
        };
        let error = Store::open(&dir, &changed).err().unwrap().to_string();
        assert!(error.contains("--runs: 5 vs 4"), "{error}");
        assert!(error.contains("servo version: 0.2.0 vs 0.1.0"), "{error}");
        assert!(!error.contains("--seed"), "{error}");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
