//! servo-sweep: Monte Carlo sweeps of the bench, without the simulator.
//!
//! - [`dist`]: `--vary KEY=DIST` (uniform, normal, choice, range, a rotation
//!   about a random axis) and ties of one key to another (`ref(KEY)*k+c`);
//! - [`plan`]: every episode's `--set` overrides from `(seed, id)` alone;
//! - [`shard`]: `--shard I/N` and `--shard auto` (Slurm arrays, Kubernetes
//!   Indexed Jobs);
//! - [`store`]: the sweep directory, `sweep.json` and the resumable
//!   `episodes.jsonl`, written by one process at a time ([`lock`]), whose
//!   lines are [`record`]s;
//! - [`ids`]: sets of episode ids, one bit an id;
//! - [`table`] and [`parquet`]: typed columns, one row an episode, the
//!   Parquet file written from `episodes.jsonl` read line by line;
//! - [`objective`] and [`comparison`]: the score every law is tuned by, and
//!   two controllers compared case by case (McNemar, paired differences);
//! - [`report`]: Markdown tables with Wilson intervals and PNG plots.
//!
//! Simulator-free: it runs nothing; `servo-batch` runs the episodes it plans.

#![warn(missing_docs)]

pub mod bins;
pub mod comparison;
pub mod dist;
pub mod ids;
pub mod lock;
pub mod objective;
pub mod paired;
pub mod parquet;
pub mod plan;
mod plots;
pub mod record;
pub mod report;
pub mod shard;
pub mod store;
pub mod table;

pub use dist::{Dist, Expr, Vary};
pub use ids::IdSet;
pub use lock::{DirLock, LockTimings};
pub use plan::{ControllerVariant, Episode, Plan, CALLER_CONTROLLER};
pub use record::Record;
pub use shard::Shard;
pub use store::{Manifest, Store};

use std::path::{Path, PathBuf};

/// Errors of planning, storing and reporting a sweep. Each names the argument
/// or the file and what is allowed.
#[derive(Debug, thiserror::Error)]
pub enum SweepError {
    /// A malformed `--vary`.
    #[error("--vary {arg}: {message}")]
    Vary {
        /// The argument as given.
        arg: String,
        /// What is wrong and what is allowed.
        message: String,
    },
    /// A malformed `--controller`.
    #[error("--controller {arg}: {message}")]
    Controller {
        /// The argument as given.
        arg: String,
        /// What is wrong and what is allowed.
        message: String,
    },
    /// A malformed `--shard`, or an environment `--shard auto` cannot read.
    #[error("--shard {0}")]
    Shard(String),
    /// An episode id outside the sweep.
    #[error("episode {id} is not in the sweep: its ids are 0 ..= {} (--runs times the controllers)", count.saturating_sub(1))]
    NoSuchEpisode {
        /// The id asked for.
        id: u64,
        /// How many episodes the sweep has.
        count: u64,
    },
    /// A directory that holds another sweep.
    #[error("{}: holds a different sweep ({differences}); run the command that made it, or use another directory", dir.display())]
    Mismatch {
        /// The directory.
        dir: PathBuf,
        /// Each difference, `this vs that`.
        differences: String,
    },
    /// A file that cannot be read or written.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// A report that cannot be made as asked (a `--cross` naming no parameter).
    #[error("{message}")]
    Report {
        /// What is wrong and what is allowed.
        message: String,
    },
    /// Another process holds the directory's lock.
    #[error("{}: another process writes this directory ({holder}, last heartbeat {heartbeat} ago); wait for it to finish or stop it, or write to another directory (a lock whose heartbeat is older than {stale_after} is stale and is taken over)", path.display())]
    Locked {
        /// The lock file.
        path: PathBuf,
        /// Who holds it: host, pid and start.
        holder: String,
        /// How long ago its heartbeat was.
        heartbeat: String,
        /// The age past which it would be stale.
        stale_after: String,
    },
    /// Another process took this process's lock over (its heartbeat stalled).
    #[error("{}: the lock was taken over by {holder} (this process's heartbeat went stale); stopped writing, so that the directory keeps one writer; the episodes not written are pending for the new holder", path.display())]
    LockLost {
        /// The lock file.
        path: PathBuf,
        /// The new holder.
        holder: String,
    },
    /// A file whose content is not what a sweep writes.
    #[error("{}: {message}", path.display())]
    Format {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
}

impl SweepError {
    /// A read or write of `path` that failed.
    pub(crate) fn io(path: &Path, source: std::io::Error) -> SweepError {
        SweepError::Io {
            path: path.to_path_buf(),
            source,
        }
    }
}
