//! servo-tune: one tuning procedure for every law, so that laws are compared
//! at equal tuning effort (`servo tune`).
//!
//! - [`TuneRange`]: `--tune KEY=LO..HI`, searched on a log scale;
//! - [`search`]: successive halving over a Latin hypercube of candidates, every
//!   candidate of a rung on the same cases (common random numbers);
//! - `servo_sweep::objective`: the score every law is tuned by, from the
//!   true-pose verdict (evaluation, never the loop's);
//! - [`Tuning`]: a tune directory opened (or resumed) and run: the training
//!   episodes are a sweep (`DIR/training/`, one controller variant a
//!   candidate), the chosen gains are written as a scenario layer
//!   (`DIR/tuned.toml`), then scored against the untuned gains on held-out
//!   cases (`DIR/holdout/`, a sweep of another seed) by paired tests.
//!
//! The result depends on the seed alone: every episode is deterministic and
//! single-threaded, and every choice is made from the scores in candidate
//! order, whatever the thread count.

#![warn(missing_docs)]

mod range;
mod report;
pub mod search;
mod spec;
mod tuning;

pub use range::TuneRange;
pub use spec::{TuneSpec, TUNE_SCHEMA};
pub use tuning::{TuneOutcome, Tuning};

use std::path::PathBuf;

use servo_batch::BatchError;
use servo_sim::SimError;
use servo_sweep::SweepError;

/// Errors of a tuning run; each names the argument or the file and what is
/// allowed.
#[derive(Debug, thiserror::Error)]
pub enum TuneError {
    /// A malformed or inadmissible `--tune`.
    #[error("--tune {arg}: {message}")]
    Tune {
        /// The argument as given.
        arg: String,
        /// What is wrong and what is allowed.
        message: String,
    },
    /// Search settings that cannot work (budget, candidates, seeds).
    #[error("{0}")]
    Search(String),
    /// The law's own check refuses every candidate of the ranges.
    #[error("the gain check refuses every candidate of the --tune ranges (first: {first}); widen or move the ranges to where the law's check passes")]
    RefusedEverywhere {
        /// The first candidate's refusal.
        first: String,
    },
    /// A directory that holds another tuning run.
    #[error("{}: holds a different tuning run ({differences}); run the command that made it, or use another directory", dir.display())]
    Mismatch {
        /// The directory.
        dir: PathBuf,
        /// Each difference.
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
    /// A file whose content is not what a tuning run writes.
    #[error("{}: {message}", path.display())]
    Format {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// Running the episodes.
    #[error(transparent)]
    Batch(#[from] BatchError),
    /// Planning or storing them.
    #[error(transparent)]
    Sweep(#[from] SweepError),
    /// The scenario.
    #[error(transparent)]
    Sim(#[from] SimError),
}
