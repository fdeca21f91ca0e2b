//! servo-batch: runs a sweep's episodes on the simulator, for any front end
//! (the `servo` command line; a Python package later).
//!
//! - [`plan_of`] and [`episode_of`]: the plan a sweep's manifest describes,
//!   and one episode of a sweep directory (`servo run --episode DIR:ID`);
//! - [`run_episode`]: one episode, single-threaded, to a [`Record`] (a
//!   scenario the bench refuses is a record with its error), the chosen ones
//!   recorded by the caller's [`EpisodeRecorder`];
//! - [`SweepRun`]: a sweep directory opened (or resumed) for one shard, its
//!   pending episodes run in parallel (rayon), reported to the caller's
//!   [`Progress`], stopped by the caller's [`StopFlag`], then its Parquet file.
//!
//! It knows no command line and no recorder: signal handling, the progress
//! display and the recording format are the front end's. `servo-sweep`
//! plans and stores; this crate runs what it plans.
//!
//! [`Record`]: servo_sweep::Record
//! [`StopFlag`]: servo_sim::StopFlag

#![warn(missing_docs)]

mod episode;
mod manifest;
mod runner;

pub use episode::{run_episode, CallerControllers, EpisodeRecorder, EpisodeRecording, Recording};
pub use manifest::{episode_of, plan_of};
pub use runner::{Progress, SweepOutcome, SweepRun};

use std::error::Error;
use std::path::PathBuf;

use servo_sim::SimError;
use servo_sweep::SweepError;

/// Errors of running a sweep. [`SweepRun::open`]'s are the caller's input
/// (the plan, the directory); [`SweepRun::run`]'s happen while the episodes
/// run (a recording, the files).
#[derive(Debug, thiserror::Error)]
pub enum BatchError {
    /// Planning or storing the sweep.
    #[error(transparent)]
    Sweep(#[from] SweepError),
    /// The scenario, loaded to name its own controller.
    #[error(transparent)]
    Sim(#[from] SimError),
    /// The directory of the recordings cannot be created.
    #[error("cannot create {}", path.display())]
    CreateDir {
        /// The directory.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// A `LABEL:python` variant, and no controller of the front end's for it.
    #[error(
        "--controller {label}:python names a controller the front end supplies, and none \
         is given for `{label}`: run this sweep from Python, \
         servo25d.sweep(..., controllers=[(\"{label}\", your_controller)])"
    )]
    NoCallerController {
        /// The variant's label.
        label: String,
    },
    /// The caller's recorder failed.
    #[error(transparent)]
    Record(Box<dyn Error + Send + Sync>),
}

/// An error and its causes on one line, `outer: inner`, each text once (a
/// cause that its outer error already quotes is not repeated): a record's
/// `error`, and every error the `servo` command line prints.
pub fn one_line(error: &(dyn Error + 'static)) -> String {
    let mut text = String::new();
    let mut cause = Some(error);
    while let Some(error) = cause {
        let part = error.to_string();
        if !text.contains(&part) {
            if !text.is_empty() {
                text.push_str(": ");
            }
            text.push_str(&part);
        }
        cause = error.source();
    }
    text
}

#[cfg(test)]
mod tests {
    use super::one_line;

    #[derive(Debug, thiserror::Error)]
    #[error("the cause")]
    struct Cause;

    #[derive(Debug, thiserror::Error)]
    #[error("robot.file: {0}")]
    struct Quoting(#[source] Cause);

    #[derive(Debug, thiserror::Error)]
    #[error("cannot load")]
    struct Wrapping(#[source] Quoting);

    #[test]
    fn each_text_once_outer_first() {
        assert_eq!(one_line(&Cause), "the cause");
        assert_eq!(one_line(&Quoting(Cause)), "robot.file: the cause");
        assert_eq!(
            one_line(&Wrapping(Quoting(Cause))),
            "cannot load: robot.file: the cause"
        );
    }
}
