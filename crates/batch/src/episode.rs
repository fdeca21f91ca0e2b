//! One episode: its scenario loaded and run once, single-threaded, to the
//! record `episodes.jsonl` keeps; chosen episodes recorded by the caller.

use std::collections::BTreeSet;
use std::error::Error;
use std::path::{Path, PathBuf};

use servo_sim::observe::Observer;
use servo_sim::simulation::Command;
use servo_sim::{Measurement, RunSummary, SharedTeach, SimError, Simulation, StopFlag, StopReason};
use servo_sweep::{Episode, Record};

use crate::{one_line, BatchError};

/// Opens an episode's recording: the front end's (the command line's and
/// Python's write a Rerun file). The library decides which episodes and
/// names the file; the episode runs with the recording watching.
pub trait EpisodeRecorder: Sync {
    /// The recording of `simulation`'s episode, to `path`.
    fn open(
        &self,
        simulation: &Simulation,
        path: &Path,
    ) -> Result<Box<dyn EpisodeRecording>, Box<dyn Error + Send + Sync>>;
}

/// One episode's recording: it observes the run, then is finished.
pub trait EpisodeRecording {
    /// What watches the run.
    fn observer(&mut self) -> &mut dyn Observer;

    /// Ends the recording (whatever stopped the run: a valid file) and says
    /// where it went, for the summary's `recording`.
    fn finish(self: Box<Self>) -> Result<String, Box<dyn Error + Send + Sync>>;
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
    /// `run` with episode `id`'s recording watching it; the summary says
    /// where the recording went.
    fn record(
        &self,
        simulation: &Simulation,
        id: u64,
        run: impl FnOnce(&mut [&mut dyn Observer]) -> Result<RunSummary, SimError>,
    ) -> Result<Result<RunSummary, SimError>, BatchError> {
        std::fs::create_dir_all(&self.dir).map_err(|source| BatchError::CreateDir {
            path: self.dir.clone(),
            source,
        })?;
        let path = self.dir.join(format!("episode-{id}.rrd"));
        let mut recording = self
            .recorder
            .open(simulation, &path)
            .map_err(BatchError::Record)?;
        let summary = run(&mut [recording.observer()]);
        let place = recording.finish().map_err(BatchError::Record)?;
        Ok(summary.map(|summary| RunSummary {
            recording: Some(place),
            ..summary
        }))
    }
}

/// Runs one episode of `scenario` on the calling thread, from `teach`'s taught
/// state when it taught the episode's scene (the case's other laws). A
/// scenario the bench refuses (a sampled value out of range, gains the check
/// refuses) is a record with its error, not an error; a recording that fails
/// is one. With `caller`, the episode's controller is the front end's (a
/// `LABEL:python` variant), recorded as any other.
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
    let run = |observers: &mut [&mut dyn Observer], teach: &mut SharedTeach| match caller {
        Some(caller) => {
            let label = &episode.controller;
            let observers = observers
                .iter_mut()
                .map(|o| Box::new(o) as Box<dyn Observer + '_>)
                .collect();
            simulation
                .stepper_sharing(label, observers, stop, teach)?
                .drive(|m| caller.answer(label, m))
        }
        None => simulation.run_default_sharing(teach, observers, stop),
    };
    let summary = match recording {
        Some(recording) if recording.ids.contains(&episode.id) => {
            recording.record(&simulation, episode.id, |o| run(o, teach))?
        }
        _ => run(&mut [], teach),
    };
    let summary = match (summary, recording) {
        (Ok(summary), Some(recording))
            if recording.failures
                && summary.recording.is_none()
                && !summary.converged
                && summary.stop_reason != StopReason::Interrupted =>
        {
            // Again, from the kept teach: the same run, recorded.
            recording.record(&simulation, episode.id, |o| run(o, teach))?
        }
        (summary, _) => summary,
    };
    let summary = match summary {
        Ok(summary) => summary,
        Err(error) => return Ok(refused(&error)),
    };
    Ok(Record {
        episode: episode.clone(),
        // A summary is plain data: numbers (NaN becomes null), text, arrays, maps with text keys.
        summary: Some(serde_json::to_value(&summary).expect("a run summary serializes")),
        error: None,
    })
}
