//! One episode: its scenario loaded and run once, single-threaded, to the
//! record `episodes.jsonl` keeps; chosen episodes recorded by the caller.

use std::collections::BTreeSet;
use std::error::Error;
use std::path::{Path, PathBuf};

use servo_sim::simulation::Command;
use servo_sim::{Measurement, RunSummary, SharedTeach, Simulation, StopFlag, StopReason};
use servo_sweep::{Episode, Record};

use crate::{one_line, BatchError};

/// Runs an episode's simulation once, recorded: the front end's recorder (the
/// command line's writes a Rerun file). The library decides which episodes
/// and names the file.
pub trait EpisodeRecorder: Sync {
    /// Runs `simulation`'s own controller, recorded to `path`, and returns
    /// the summary (its `recording` saying where the recording went).
    fn record(
        &self,
        simulation: &Simulation,
        path: &Path,
        stop: &StopFlag,
    ) -> Result<RunSummary, Box<dyn Error + Send + Sync>>;
}

/// Controllers the front end supplies for a sweep's `LABEL:python` variants
/// (a Python callable each): the runner steps such an episode and asks this
/// for every measured frame's command.
pub trait CallerControllers: Sync {
    /// Whether a controller answers for `label`.
    fn has(&self, label: &str) -> bool;

    /// The command of the controller named `label` for this frame.
    fn answer(&self, label: &str, measurement: &Measurement) -> Command;
}

/// Which episodes are recorded, where, and by what.
pub struct Recording<'a> {
    /// The directory of the recordings, `episode-ID.rrd` each (created when
    /// the first is made).
    pub dir: PathBuf,
    /// These episodes are recorded.
    pub ids: BTreeSet<u64>,
    /// Every episode that does not converge is recorded too: run again,
    /// recorded (an episode is deterministic, so it is the same run).
    pub failures: bool,
    /// What records them.
    pub recorder: &'a dyn EpisodeRecorder,
}

impl Recording<'_> {
    /// Episode `id`'s run of `simulation`, recorded.
    fn record(
        &self,
        simulation: &Simulation,
        id: u64,
        stop: &StopFlag,
    ) -> Result<RunSummary, BatchError> {
        std::fs::create_dir_all(&self.dir).map_err(|source| BatchError::CreateDir {
            path: self.dir.clone(),
            source,
        })?;
        let path = self.dir.join(format!("episode-{id}.rrd"));
        self.recorder
            .record(simulation, &path, stop)
            .map_err(BatchError::Record)
    }
}

/// Runs one episode of `scenario` on the calling thread, from `teach`'s taught
/// state when it taught the episode's scene (the case's other laws). A
/// scenario the bench refuses (a sampled value out of range, gains the check
/// refuses) is a record with its error, not an error; a recording that fails
/// is one. With `caller`, the episode's controller is the front end's (a
/// `LABEL:python` variant; such an episode is not recorded).
pub fn run_episode(
    scenario: &str,
    episode: &Episode,
    recording: Option<&Recording>,
    caller: Option<&dyn CallerControllers>,
    stop: &StopFlag,
    teach: &mut SharedTeach,
) -> Result<Record, BatchError> {
    let refused = |error: &(dyn Error + 'static)| Record {
        episode: episode.clone(),
        summary: None,
        error: Some(one_line(error)),
    };
    let simulation = match Simulation::load(scenario, &episode.overrides) {
        Ok(simulation) => simulation,
        Err(error) => return Ok(refused(&error)),
    };
    let summary = match (caller, recording) {
        (Some(caller), _) => {
            let label = &episode.controller;
            let run = simulation
                .stepper_sharing(label, Vec::new(), stop, teach)
                .and_then(|stepper| stepper.drive(|m| caller.answer(label, m)));
            match run {
                Ok(summary) => summary,
                Err(error) => return Ok(refused(&error)),
            }
        }
        (None, Some(recording)) if recording.ids.contains(&episode.id) => {
            recording.record(&simulation, episode.id, stop)?
        }
        (None, _) => match simulation.run_default_sharing(teach, &mut [], stop) {
            Ok(summary) => match recording {
                Some(recording)
                    if recording.failures
                        && !summary.converged
                        && summary.stop_reason != StopReason::Interrupted =>
                {
                    recording.record(&simulation, episode.id, stop)?
                }
                _ => summary,
            },
            Err(error) => return Ok(refused(&error)),
        },
    };
    Ok(Record {
        episode: episode.clone(),
        // A summary is plain data: numbers (NaN becomes null), text, arrays, maps with text keys.
        summary: Some(serde_json::to_value(&summary).expect("a run summary serializes")),
        error: None,
    })
}
