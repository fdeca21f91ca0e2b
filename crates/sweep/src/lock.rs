//! One writer per results directory: `DIR/writer.lock`.
//!
//! Two `servo sweep` processes on one `--out` (a Slurm requeue of a task that
//! still runs on another node) would both run every episode and write each id
//! twice. So a writer creates the lock exclusively (`create_new`, O_EXCL, which
//! NFS v3 and later honour too), writes its host, pid and start time into it,
//! and touches the file's modified time every [`LockTimings::heartbeat`]
//! (10 s) from a thread of its own. Dropping the [`DirLock`] (the writer
//! finished, failed or unwound) stops the heartbeat and removes the file.
//!
//! A second writer is refused with [`SweepError::Locked`], naming the holder
//! and its heartbeat's age. A lock is stale, and is taken over with a
//! `tracing` warning, when its heartbeat is older than
//! [`LockTimings::stale_after`] (60 s: six missed beats), or at once when its
//! holder ran on this host and that process is gone (a `kill -9`, so that the
//! rerun that resumes a killed sweep need not wait a minute).
//!
//! The heartbeat also watches the file: when another process took the lock
//! over (this one stalled for a minute, or two takers raced), the holder's
//! [`DirLock::check`] fails and it stops writing rather than write beside the
//! new holder. Dropping a lock that was taken over leaves the new holder's
//! file in place.
//!
//! Any directory that one process at a time may write holds one: a sweep's
//! ([`crate::Store`]), a merged sweep's, a future `servo tune` directory.

use std::fs::{File, OpenOptions};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc;
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, SystemTime, UNIX_EPOCH};

use serde::{Deserialize, Serialize};

use crate::SweepError;

/// The lock's file name inside the directory it guards.
pub const LOCK: &str = "writer.lock";

/// The lock file's schema tag.
pub const LOCK_SCHEMA: &str = "servo.lock/1";

/// How often the holder shows it is alive, and how old a heartbeat may get
/// before the lock is stale. Tests shorten both.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LockTimings {
    /// Between two touches of the lock file.
    pub heartbeat: Duration,
    /// A lock whose file was last touched longer ago than this is stale.
    pub stale_after: Duration,
}

impl Default for LockTimings {
    /// A heartbeat every 10 s; stale after 60 s (six missed heartbeats, so a
    /// loaded machine or a slow network file system is not taken for dead).
    fn default() -> Self {
        LockTimings {
            heartbeat: Duration::from_secs(10),
            stale_after: Duration::from_secs(60),
        }
    }
}

/// Who holds a lock: what the lock file says.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
struct Holder {
    /// [`LOCK_SCHEMA`].
    schema: String,
    /// The host name of the writer's machine.
    host: String,
    /// The writer's process id on that host.
    pid: u32,
    /// When it took the lock, ms since the Unix epoch.
    started_unix_ms: u64,
}

impl Holder {
    /// This process, now.
    fn this_process() -> Holder {
        Holder {
            schema: LOCK_SCHEMA.to_owned(),
            host: host_name(),
            pid: std::process::id(),
            started_unix_ms: SystemTime::now()
                .duration_since(UNIX_EPOCH)
                .map_or(0, |d| d.as_millis() as u64),
        }
    }

    /// `host H, pid P, started N s ago`, for messages.
    fn describe(&self) -> String {
        let started = UNIX_EPOCH + Duration::from_millis(self.started_unix_ms);
        let ago = SystemTime::now()
            .duration_since(started)
            .unwrap_or_default();
        format!(
            "host {}, pid {}, started {} ago",
            self.host,
            self.pid,
            seconds(ago)
        )
    }
}

/// `Holder::describe` of a lock file that may name nobody (its writer died
/// between creating and filling it, or another program wrote it).
fn describe(holder: Option<&Holder>) -> String {
    holder.map_or_else(|| "a writer that left no name".to_owned(), Holder::describe)
}

/// Why a lock that was found may be taken over.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Stale {
    /// Its heartbeat is older than [`LockTimings::stale_after`].
    Heartbeat,
    /// Its holder ran on this host, and no such process runs now.
    Gone,
}

/// The lock of one directory, held until dropped.
#[derive(Debug)]
pub struct DirLock {
    path: PathBuf,
    /// The file's content: what makes it ours.
    content: String,
    /// Set by the heartbeat when the file is no longer ours.
    lost: Arc<AtomicBool>,
    /// Dropping it wakes and ends the heartbeat.
    stop: Option<mpsc::Sender<()>>,
    heartbeat: Option<JoinHandle<()>>,
}

impl DirLock {
    /// Takes `dir`'s lock (the directory must exist) with the default
    /// timings, or refuses naming its holder.
    pub fn acquire(dir: &Path) -> Result<DirLock, SweepError> {
        DirLock::acquire_with(dir, LockTimings::default())
    }

    /// [`DirLock::acquire`] with other timings. A stale lock is taken over,
    /// and a `tracing` warning says whose it was and why it was stale.
    pub fn acquire_with(dir: &Path, timings: LockTimings) -> Result<DirLock, SweepError> {
        let path = dir.join(LOCK);
        let holder = Holder::this_process();
        let content = serde_json::to_string(&holder).expect("a holder serializes") + "\n";
        // Twice at most: once, and once more after removing a stale lock (if
        // another process got in between, the second attempt names it).
        for _ in 0..2 {
            match OpenOptions::new().write(true).create_new(true).open(&path) {
                Ok(mut file) => {
                    file.write_all(content.as_bytes())
                        .and_then(|()| file.flush())
                        .map_err(|e| SweepError::io(&path, e))?;
                    return DirLock::hold(path, content, file, timings);
                }
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {}
                Err(e) => return Err(SweepError::io(&path, e)),
            }
            let Some(found) = Found::read(&path)? else {
                continue; // removed since: try again
            };
            let Some(stale) = found.stale(&holder.host, timings) else {
                return Err(found.refusal(path, timings));
            };
            // Remove only the lock that was judged: read again just before.
            if Found::read(&path)?.is_some_and(|again| again.content == found.content) {
                match std::fs::remove_file(&path) {
                    Ok(()) => {}
                    Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
                    Err(e) => return Err(SweepError::io(&path, e)),
                }
            }
            let why = match stale {
                Stale::Heartbeat => "its heartbeat stopped",
                Stale::Gone => "that process no longer runs on this host",
            };
            tracing::warn!(
                "{}: took over a stale lock ({}, last heartbeat {} ago): {why}; \
                 if that writer still runs, stop it: two writers on one directory run every episode twice",
                path.display(),
                describe(found.holder.as_ref()),
                seconds(found.age),
            );
        }
        match Found::read(&path)? {
            Some(found) => Err(found.refusal(path, timings)),
            // Taken and released again between our attempts: a busy directory.
            None => Err(SweepError::Locked {
                path,
                holder: "another writer".to_owned(),
                heartbeat: "0 s".to_owned(),
                stale_after: seconds(timings.stale_after),
            }),
        }
    }

    /// Starts the heartbeat on the lock just created.
    fn hold(
        path: PathBuf,
        content: String,
        file: File,
        timings: LockTimings,
    ) -> Result<DirLock, SweepError> {
        let lost = Arc::new(AtomicBool::new(false));
        let (stop, wake) = mpsc::channel::<()>();
        let heartbeat = {
            let (watched, content, lost) = (path.clone(), content.clone(), lost.clone());
            std::thread::Builder::new()
                .name("writer.lock heartbeat".into())
                .spawn(move || loop {
                    match wake.recv_timeout(timings.heartbeat) {
                        Err(mpsc::RecvTimeoutError::Timeout) => {}
                        // The sender dropped: the lock is released.
                        _ => return,
                    }
                    let ours = std::fs::read_to_string(&watched).is_ok_and(|c| c == content);
                    if !ours {
                        lost.store(true, Ordering::SeqCst);
                        return;
                    }
                    // A failed touch is retried at the next beat; six in a row make the lock stale.
                    let _ = file.set_modified(SystemTime::now());
                })
                .map_err(|e| SweepError::io(&path, e))?
        };
        Ok(DirLock {
            path,
            content,
            lost,
            stop: Some(stop),
            heartbeat: Some(heartbeat),
        })
    }

    /// Fails when another process has taken the lock over since (this one's
    /// heartbeat stalled past the stale age): the caller must stop writing.
    pub fn check(&self) -> Result<(), SweepError> {
        if !self.lost.load(Ordering::SeqCst) {
            return Ok(());
        }
        let found = Found::read(&self.path).ok().flatten();
        Err(SweepError::LockLost {
            path: self.path.clone(),
            holder: describe(found.as_ref().and_then(|f| f.holder.as_ref())),
        })
    }
}

impl Drop for DirLock {
    fn drop(&mut self) {
        drop(self.stop.take());
        if let Some(heartbeat) = self.heartbeat.take() {
            let _ = heartbeat.join();
        }
        // Only our own file: a lock taken over belongs to its new holder.
        if std::fs::read_to_string(&self.path).is_ok_and(|c| c == self.content) {
            let _ = std::fs::remove_file(&self.path);
        }
    }
}

/// A lock file as found.
struct Found {
    content: String,
    holder: Option<Holder>,
    /// Since its last heartbeat (its modified time), by this host's clock.
    age: Duration,
}

impl Found {
    /// `None` when there is no lock file (any more).
    fn read(path: &Path) -> Result<Option<Found>, SweepError> {
        let (content, modified) = match std::fs::read_to_string(path)
            .and_then(|c| Ok((c, std::fs::metadata(path)?.modified()?)))
        {
            Ok(found) => found,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
            Err(e) => return Err(SweepError::io(path, e)),
        };
        Ok(Some(Found {
            holder: serde_json::from_str(&content).ok(),
            age: SystemTime::now()
                .duration_since(modified)
                .unwrap_or_default(),
            content,
        }))
    }

    /// Why this lock may be taken over by a process on `host`; `None`: it is held.
    fn stale(&self, host: &str, timings: LockTimings) -> Option<Stale> {
        match &self.holder {
            Some(holder) if holder.host == host && !process_runs(holder.pid) => Some(Stale::Gone),
            _ if self.age > timings.stale_after => Some(Stale::Heartbeat),
            _ => None,
        }
    }

    /// The error that refuses a second writer while this lock is held.
    fn refusal(self, path: PathBuf, timings: LockTimings) -> SweepError {
        SweepError::Locked {
            path,
            holder: describe(self.holder.as_ref()),
            heartbeat: seconds(self.age),
            stale_after: seconds(timings.stale_after),
        }
    }
}

/// This machine's name, as the lock file records it and a later taker
/// compares it (`unknown-host` where the system will not say).
fn host_name() -> String {
    hostname::get()
        .ok()
        .map(|name| name.to_string_lossy().trim().to_owned())
        .filter(|name| !name.is_empty())
        .unwrap_or_else(|| "unknown-host".to_owned())
}

/// Whether process `pid` runs on this host. Where `/proc` cannot tell (not
/// Linux), it is taken to run, and the heartbeat's age decides.
fn process_runs(pid: u32) -> bool {
    if !Path::new("/proc/self/stat").exists() {
        return true;
    }
    match std::fs::read_to_string(format!("/proc/{pid}/stat")) {
        // `pid (comm) S ...`: a zombie (`Z`) has ended; it waits for its parent only.
        Ok(stat) => stat
            .rsplit_once(')')
            .and_then(|(_, rest)| rest.trim_start().chars().next())
            .is_none_or(|state| state != 'Z'),
        Err(_) => false,
    }
}

/// `12 s`, `3.4 s`: a duration for messages.
fn seconds(d: Duration) -> String {
    let s = d.as_secs_f64();
    if s < 10.0 {
        format!("{s:.1} s")
    } else {
        format!("{s:.0} s")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn temp(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("servo-lock-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        dir
    }

    /// A lock file left by `holder`, its last heartbeat `age` ago (the
    /// holder's clock set back, so that no test waits a minute).
    fn left_behind(dir: &Path, holder: &Holder, age: Duration) {
        let path = dir.join(LOCK);
        std::fs::write(&path, serde_json::to_string(holder).unwrap() + "\n").unwrap();
        File::options()
            .write(true)
            .open(&path)
            .unwrap()
            .set_modified(SystemTime::now() - age)
            .unwrap();
    }

    fn holder_of(dir: &Path) -> Holder {
        serde_json::from_str(&std::fs::read_to_string(dir.join(LOCK)).unwrap()).unwrap()
    }

    /// A writer on another node of a cluster.
    fn elsewhere() -> Holder {
        Holder {
            schema: LOCK_SCHEMA.into(),
            host: "node-17.cluster".into(),
            pid: 4242,
            started_unix_ms: 1_700_000_000_000,
        }
    }

    #[test]
    fn a_second_writer_is_refused_naming_the_holder_until_the_first_drops() {
        let dir = temp("second");
        let lock = DirLock::acquire(&dir).unwrap();
        let written = holder_of(&dir);
        assert_eq!(
            (written.pid, written.host.as_str()),
            (std::process::id(), host_name().as_str())
        );
        let error = DirLock::acquire(&dir).unwrap_err().to_string();
        assert!(
            error.contains(&format!("host {}, pid {}", host_name(), std::process::id()))
                && error.contains("last heartbeat ")
                && error.contains("writer.lock: another process writes this directory")
                && error
                    .contains("wait for it to finish or stop it, or write to another directory"),
            "{error}"
        );
        drop(lock);
        assert!(!dir.join(LOCK).exists(), "dropping the lock removes it");
        drop(DirLock::acquire(&dir).unwrap());
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_lock_from_another_host_is_held_until_its_heartbeat_is_stale() {
        let dir = temp("other-host");
        left_behind(&dir, &elsewhere(), Duration::from_secs(59));
        let error = DirLock::acquire(&dir).unwrap_err().to_string();
        assert!(
            error.contains("host node-17.cluster, pid 4242")
                && error.contains("last heartbeat 59 s ago")
                && error.contains("older than 60 s is stale"),
            "{error}"
        );
        assert_eq!(
            holder_of(&dir),
            elsewhere(),
            "a refusal leaves the lock alone"
        );
        left_behind(&dir, &elsewhere(), Duration::from_secs(61));
        let lock = DirLock::acquire(&dir).unwrap();
        assert_eq!(holder_of(&dir).pid, std::process::id());
        lock.check().unwrap();
        drop(lock);
        // The threshold is the caller's: 2 s makes a 3 s old heartbeat stale.
        left_behind(&dir, &elsewhere(), Duration::from_secs(3));
        let short = LockTimings {
            heartbeat: Duration::from_millis(300),
            stale_after: Duration::from_secs(2),
        };
        drop(DirLock::acquire_with(&dir, short).unwrap());
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_lock_of_a_process_gone_from_this_host_is_taken_over_at_once() {
        let dir = temp("gone");
        // A child that has exited and been reaped: its pid runs nothing.
        let mut child = std::process::Command::new("true").spawn().unwrap();
        let pid = child.id();
        child.wait().unwrap();
        let gone = Holder {
            pid,
            ..Holder::this_process()
        };
        left_behind(&dir, &gone, Duration::ZERO);
        let _lock = DirLock::acquire(&dir).unwrap();
        assert_eq!(holder_of(&dir).pid, std::process::id());
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn the_heartbeat_keeps_a_lock_fresh_and_notices_a_takeover() {
        let dir = temp("heartbeat");
        let fast = LockTimings {
            heartbeat: Duration::from_millis(20),
            stale_after: Duration::from_millis(300),
        };
        let lock = DirLock::acquire_with(&dir, fast).unwrap();
        // Longer than the stale age: only the heartbeat keeps the lock.
        std::thread::sleep(Duration::from_millis(700));
        let modified = std::fs::metadata(dir.join(LOCK))
            .unwrap()
            .modified()
            .unwrap();
        let age = SystemTime::now()
            .duration_since(modified)
            .unwrap_or_default();
        assert!(age < fast.stale_after, "heartbeat {age:?} old");
        assert!(DirLock::acquire_with(&dir, fast).is_err());
        lock.check().unwrap();
        // Another writer takes the file over: the heartbeat notices, and the
        // drop leaves the new holder's file alone.
        left_behind(&dir, &elsewhere(), Duration::ZERO);
        std::thread::sleep(Duration::from_millis(200));
        let error = lock.check().unwrap_err().to_string();
        assert!(
            error.contains("taken over by host node-17.cluster, pid 4242"),
            "{error}"
        );
        drop(lock);
        assert_eq!(holder_of(&dir), elsewhere());
        let _ = std::fs::remove_dir_all(&dir);
    }
}
