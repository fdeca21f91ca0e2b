//! `sweep(...)`: `servo sweep` over the library's episode runner, on all
//! cores, resumable, writing the same `episodes.jsonl` and Parquet file.

use std::collections::BTreeSet;
use std::error::Error;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;

use pyo3::prelude::*;
use servo_batch::{CallerControllers, EpisodeRecorder, EpisodeRecording, Recording, SweepRun};
use servo_record::{Destination, RecordOptions, Recorder};
use servo_sim::observe::Observer;
use servo_sim::simulation::Command;
use servo_sim::{Measurement, Simulation, StopFlag};
use servo_sweep::store::{Manifest, MANIFEST_SCHEMA};
use servo_sweep::{Record, Shard};

use crate::controller::PythonController;
use crate::convert::{from_json, value_error};
use crate::signals::Signals;

/// How often the waiting main thread asks Python for a signal.
const SIGNAL_POLL: Duration = Duration::from_millis(100);

/// Runs a sweep of `runs` sampled cases of `scenario` into `out`, with the
/// arguments of `servo sweep`; a directory that holds this sweep is
/// resumed. `progress(done, total, failures)` is called (the GIL taken) as
/// episodes finish. Returns the outcome: episodes, finished, fresh, earlier,
/// failed, parquet, complete. `callers` maps the labels of `LABEL:python`
/// controller variants to Python controllers.
#[pyfunction]
#[pyo3(signature = (
    scenario, runs, out, *, seed = 1, set = Vec::new(), vary = Vec::new(),
    controllers = Vec::new(), shard = None, record = Vec::new(), record_failures = false,
    progress = None, callers = None,
))]
#[allow(clippy::too_many_arguments)]
pub fn sweep<'py>(
    py: Python<'py>,
    scenario: String,
    runs: u64,
    out: PathBuf,
    seed: u64,
    set: Vec<String>,
    vary: Vec<String>,
    controllers: Vec<String>,
    shard: Option<String>,
    record: Vec<u64>,
    record_failures: bool,
    progress: Option<Py<PyAny>>,
    callers: Option<std::collections::BTreeMap<String, Py<PyAny>>>,
) -> PyResult<Bound<'py, PyAny>> {
    let shard_of = match &shard {
        Some(text) => {
            Shard::parse(text, |name| std::env::var(name).ok()).map_err(|e| value_error(&e))?
        }
        None => Shard::ALL,
    };
    let manifest = Manifest {
        schema: MANIFEST_SCHEMA.to_owned(),
        servo_version: env!("CARGO_PKG_VERSION").to_owned(),
        scenario,
        runs,
        seed,
        set,
        vary,
        controllers,
        shard: shard.map(|_| shard_of.to_string()),
    };
    let recording = Recording {
        dir: out.join("rrd"),
        ids: record.into_iter().collect::<BTreeSet<_>>(),
        failures: record_failures,
        recorder: &RerunFiles,
    };
    let stop = StopFlag::new();
    let signals = Signals::new(&stop);
    let callers = Callers {
        controllers: callers
            .unwrap_or_default()
            .into_iter()
            .map(|(label, callable)| Ok((label, PythonController::new(py, callable)?)))
            .collect::<PyResult<_>>()?,
        signals: &signals,
    };
    let sweep = py
        .detach(|| SweepRun::open(&out, &manifest, Some(recording)))
        .map_err(|e| value_error(&e))?
        .with_caller_controllers(&callers);
    let total = sweep.episodes();
    let done = AtomicU64::new(sweep.finished_before());
    let tell = |_: &Record, failures: u64| {
        let done = done.fetch_add(1, Ordering::Relaxed) + 1;
        if let Some(progress) = &progress {
            Python::attach(|py| {
                if let Err(error) = progress.bind(py).call1((done, total, failures)) {
                    error.write_unraisable(py, Some(progress.bind(py)));
                }
            });
        }
    };
    let outcome = py.detach(|| {
        std::thread::scope(|scope| {
            let worker = scope.spawn(|| sweep.run(&tell, &stop));
            // Signals reach the main thread only: it waits here, asking.
            while !worker.is_finished() {
                std::thread::sleep(SIGNAL_POLL);
                signals.check();
            }
            worker.join().expect("the sweep's thread does not panic")
        })
    });
    let outcome = outcome.map_err(|e| value_error(&e))?;
    if let Some(error) = signals.take() {
        return Err(error);
    }
    let text = serde_json::json!({
        "episodes": outcome.episodes,
        "finished": outcome.finished,
        "fresh": outcome.fresh,
        "earlier": outcome.earlier,
        "failed": outcome.failed,
        "parquet": outcome.parquet,
        "complete": outcome.complete(),
    });
    from_json(py, &text.to_string())
}

/// The sweep's Python controllers, by label: each call takes the GIL, so
/// episodes of these variants run one frame at a time across the pool.
struct Callers<'a> {
    controllers: std::collections::BTreeMap<String, PythonController>,
    signals: &'a Signals,
}

impl CallerControllers for Callers<'_> {
    fn has(&self, label: &str) -> bool {
        self.controllers.contains_key(label)
    }

    fn answer(&self, label: &str, measurement: &Measurement) -> Command {
        match self.controllers.get(label) {
            Some(controller) => controller.answer(measurement, self.signals),
            None => Command::Failed(format!("no Python controller for `{label}`")),
        }
    }
}

/// Chosen episodes recorded to Rerun files, as `servo sweep --record` does.
struct RerunFiles;

impl EpisodeRecorder for RerunFiles {
    fn open(
        &self,
        simulation: &Simulation,
        rrd: &Path,
    ) -> Result<Box<dyn EpisodeRecording>, Box<dyn Error + Send + Sync>> {
        let destination = Destination::File(rrd.to_path_buf());
        let recorder = Recorder::new(
            &destination,
            &simulation.config().name,
            RecordOptions::default(),
        )?;
        Ok(Box::new(RerunFile {
            recorder,
            destination,
        }))
    }
}

/// One episode's Rerun file, being written.
struct RerunFile {
    recorder: Recorder,
    destination: Destination,
}

impl EpisodeRecording for RerunFile {
    fn observer(&mut self) -> &mut dyn Observer {
        &mut self.recorder
    }

    fn finish(self: Box<Self>) -> Result<String, Box<dyn Error + Send + Sync>> {
        self.recorder.finish()?;
        Ok(self.destination.describe())
    }
}
