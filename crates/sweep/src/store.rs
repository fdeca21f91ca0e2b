//! A sweep directory: `sweep.json` (the manifest: what decides the episodes,
//! and the `servo` version), `episodes.jsonl` (one line per finished
//! episode, written whole and flushed when the episode finishes) and
//! `episodes.parquet`, written by one process at a time (`writer.lock`, see
//! [`crate::lock`]).
//!
//! A killed sweep loses at most the episodes in flight; a line cut short by
//! the kill is dropped when the directory is opened again. Opening with a
//! different manifest is refused, naming each difference. The files are read
//! line by line and the finished ids kept one bit each, so that memory does
//! not grow with the episodes.

use std::fs::{File, OpenOptions};
use std::io::{Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};
use std::sync::Mutex;

use serde::{Deserialize, Serialize};

use crate::ids::IdSet;
use crate::lock::DirLock;
use crate::record::{records, Record};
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
    /// How many episodes the sweep has: `--runs` times the controllers (the
    /// scenario's own when none is given), as its plan derives them.
    pub fn episodes(&self) -> u64 {
        self.runs * self.controllers.len().max(1) as u64
    }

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

/// An open sweep directory, appending finished episodes; it holds the
/// directory's lock until dropped.
pub struct Store {
    dir: PathBuf,
    path: PathBuf,
    /// Ids of the sweep are below this.
    episodes: u64,
    file: Mutex<File>,
    lock: DirLock,
}

impl Store {
    /// Opens `dir` for `manifest`: takes its lock (refused while another
    /// process writes it), creates it, or resumes it when its manifest
    /// matches. Returns the store and the ids already finished.
    pub fn open(dir: &Path, manifest: &Manifest) -> Result<(Store, IdSet), SweepError> {
        std::fs::create_dir_all(dir).map_err(|e| SweepError::io(dir, e))?;
        let lock = DirLock::acquire(dir)?;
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
            std::fs::write(&manifest_path, text + "\n")
                .map_err(|e| SweepError::io(&manifest_path, e))?;
        }
        let path = dir.join(EPISODES);
        let episodes = manifest.episodes();
        let mut done = IdSet::new();
        if path.exists() {
            drop_torn_line(&path)?;
            for record in records(&path, episodes)? {
                done.insert(record?.episode.id);
            }
        }
        let file = OpenOptions::new()
            .create(true)
            .append(true)
            .open(&path)
            .map_err(|e| SweepError::io(&path, e))?;
        let store = Store {
            dir: dir.to_path_buf(),
            path,
            episodes,
            file: Mutex::new(file),
            lock,
        };
        Ok((store, done))
    }

    /// Appends one finished episode as one line, in one write, and flushes it;
    /// refused once another process has taken the directory's lock over.
    pub fn append(&self, record: &Record) -> Result<(), SweepError> {
        self.lock.check()?;
        let mut line = serde_json::to_string(record).expect("a record serializes");
        line.push('\n');
        let mut file = self.file.lock().unwrap_or_else(|e| e.into_inner());
        file.write_all(line.as_bytes())
            .and_then(|()| file.flush())
            .map_err(|e| SweepError::io(&self.path, e))
    }

    /// Writes `DIR/episodes.parquet` from `episodes.jsonl` (see
    /// [`crate::parquet::write`]: each id once, the first record of it),
    /// calling `each` on every row's record.
    pub fn write_parquet(&self, each: impl FnMut(&Record)) -> Result<(), SweepError> {
        self.lock.check()?;
        crate::parquet::write(
            &self.path,
            self.episodes,
            &self.dir.join(crate::parquet::PARQUET),
            each,
        )
    }
}

/// Cuts a last line that a kill left without its newline, reading the file
/// backwards from its end a block at a time (not the whole file).
fn drop_torn_line(path: &Path) -> Result<(), SweepError> {
    let mut file = OpenOptions::new()
        .read(true)
        .write(true)
        .open(path)
        .map_err(|e| SweepError::io(path, e))?;
    let len = file.metadata().map_err(|e| SweepError::io(path, e))?.len();
    let mut end = len;
    let mut block = vec![0u8; 64 * 1024];
    while end > 0 {
        let start = end.saturating_sub(block.len() as u64);
        let chunk = &mut block[..(end - start) as usize];
        file.seek(SeekFrom::Start(start))
            .and_then(|_| file.read_exact(chunk))
            .map_err(|e| SweepError::io(path, e))?;
        if let Some(i) = chunk.iter().rposition(|&b| b == b'\n') {
            end = start + i as u64 + 1;
            break;
        }
        end = start;
    }
    if end < len {
        file.set_len(end).map_err(|e| SweepError::io(path, e))?;
    }
    Ok(())
}

/// The manifest of a sweep directory.
pub fn read_manifest(dir: &Path) -> Result<Manifest, SweepError> {
    let path = dir.join(MANIFEST);
    let text = std::fs::read_to_string(&path).map_err(|e| SweepError::io(&path, e))?;
    serde_json::from_str(&text).map_err(|e| SweepError::Format {
        path: path.clone(),
        message: e.to_string(),
    })
}

/// Reads several sweep directories (the shards of one sweep) together: their
/// manifests must agree apart from the shard. Returns the manifest of the whole
/// sweep (no shard) and the records sorted by id, each id once (its first
/// record: the first directory's that holds it, the first line there).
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
        }
        let path = dir.join(EPISODES);
        if path.exists() {
            for record in self::records(&path, found.episodes())? {
                let record = record?;
                records.entry(record.episode.id).or_insert(record);
            }
        }
        if manifest.is_none() {
            manifest = Some((dir.clone(), found));
        }
    }
    let (_, mut manifest) =
        manifest.ok_or_else(|| SweepError::Shard("no sweep directory given".into()))?;
    manifest.shard = None;
    Ok((manifest, records.into_values().collect()))
}

/// Writes `records` (sorted by id, each id once: [`read_sweep`]'s) as a whole
/// sweep's directory under its lock: `sweep.json` without a shard,
/// `episodes.jsonl` and `episodes.parquet`. Refuses a directory that holds a
/// sweep, or that another process writes.
pub fn write_merged(dir: &Path, manifest: &Manifest, records: &[Record]) -> Result<(), SweepError> {
    let refuse = || SweepError::Mismatch {
        dir: dir.to_path_buf(),
        differences: "the directory already holds a sweep; merge into a new directory".into(),
    };
    if dir.join(MANIFEST).exists() {
        return Err(refuse());
    }
    std::fs::create_dir_all(dir).map_err(|e| SweepError::io(dir, e))?;
    let _lock = DirLock::acquire(dir)?;
    // Again under the lock: another merge may have written it since.
    if dir.join(MANIFEST).exists() {
        return Err(refuse());
    }
    let text = serde_json::to_string_pretty(manifest).expect("a manifest serializes");
    std::fs::write(dir.join(MANIFEST), text + "\n")
        .map_err(|e| SweepError::io(&dir.join(MANIFEST), e))?;
    let path = dir.join(EPISODES);
    let mut out =
        std::io::BufWriter::new(File::create(&path).map_err(|e| SweepError::io(&path, e))?);
    for record in records {
        serde_json::to_writer(&mut out, record).expect("a record serializes");
        out.write_all(b"\n").map_err(|e| SweepError::io(&path, e))?;
    }
    out.flush().map_err(|e| SweepError::io(&path, e))?;
    drop(out);
    crate::parquet::write(
        &path,
        manifest.episodes(),
        &dir.join(crate::parquet::PARQUET),
        |_| {},
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plan::Episode;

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

    fn ids(path: &Path) -> Vec<u64> {
        records(path, manifest().episodes())
            .unwrap()
            .map(|r| r.unwrap().episode.id)
            .collect()
    }

    #[test]
    fn reopening_resumes_and_drops_a_torn_last_line() {
        let dir = temp("resume");
        let (store, done) = Store::open(&dir, &manifest()).unwrap();
        assert!(done.is_empty());
        store.append(&record(0)).unwrap();
        store.append(&record(2)).unwrap();
        drop(store);
        // A kill mid-write leaves half a line; a long one spans several of
        // the blocks the cut reads backwards.
        for torn in [b"{\"id\":3,\"ca".to_vec(), vec![b'x'; 200_000]] {
            let mut file = OpenOptions::new()
                .append(true)
                .open(dir.join(EPISODES))
                .unwrap();
            file.write_all(&torn).unwrap();
            drop(file);
            let (_store, done) = Store::open(&dir, &manifest()).unwrap();
            assert_eq!(
                (done.len(), done.contains(0), done.contains(2)),
                (2, true, true)
            );
            assert_eq!(ids(&dir.join(EPISODES)), [0, 2]);
        }
        let (store, _) = Store::open(&dir, &manifest()).unwrap();
        store.append(&record(3)).unwrap();
        assert_eq!(ids(&dir.join(EPISODES)), [0, 2, 3]);
        drop(store);
        // Nothing but a torn line: nothing is left.
        std::fs::write(dir.join(EPISODES), b"{\"id\":1").unwrap();
        let (_store, done) = Store::open(&dir, &manifest()).unwrap();
        assert!(done.is_empty());
        assert_eq!(std::fs::read(dir.join(EPISODES)).unwrap(), b"");
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_second_writer_is_refused_while_the_first_holds_the_directory() {
        let dir = temp("two-writers");
        let (first, _) = Store::open(&dir, &manifest()).unwrap();
        let error = Store::open(&dir, &manifest()).err().unwrap().to_string();
        assert!(
            error.contains("writer.lock: another process writes this directory")
                && error.contains(&format!("pid {}", std::process::id())),
            "{error}"
        );
        // A merge into a directory another process writes is refused too,
        // and writes nothing.
        let merged = dir.join("merged");
        std::fs::create_dir_all(&merged).unwrap();
        let held = DirLock::acquire(&merged).unwrap();
        let error = write_merged(&merged, &manifest(), &[record(0)])
            .unwrap_err()
            .to_string();
        assert!(
            error.contains("another process writes this directory"),
            "{error}"
        );
        assert!(!merged.join(MANIFEST).exists());
        drop((first, held));
        write_merged(&merged, &manifest(), &[record(0)]).unwrap();
        assert_eq!(ids(&merged.join(EPISODES)), [0]);
        assert!(!merged.join(crate::lock::LOCK).exists());
        drop(Store::open(&dir, &manifest()).unwrap());
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn an_id_outside_the_sweep_is_refused_naming_the_line() {
        let dir = temp("outside");
        std::fs::create_dir_all(&dir).unwrap();
        let line = |id| serde_json::to_string(&record(id)).unwrap() + "\n";
        std::fs::write(dir.join(EPISODES), line(3) + &line(4)).unwrap();
        let error = records(&dir.join(EPISODES), 4)
            .unwrap()
            .find_map(Result::err)
            .unwrap()
            .to_string();
        assert!(
            error.contains(
                "episodes.jsonl: line 2: episode 4 is not in this sweep (its ids are 0 ..= 3)"
            ),
            "{error}"
        );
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
