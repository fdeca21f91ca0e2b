//! A sweep directory opened for one shard, and its pending episodes run in
//! parallel.
//!
//! Memory stays flat in the episode count: an episode is derived from the
//! plan when it runs (not held from the start), the finished ids are a bit
//! each ([`IdSet`]), and the Parquet file is written in a streaming pass over
//! `episodes.jsonl`.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Mutex;

use rayon::prelude::*;
use servo_sim::{SharedTeach, StopFlag};
use servo_sweep::store::{self, Manifest};
use servo_sweep::{IdSet, Plan, Record, Shard, Store};

use crate::episode::{run_episode, CallerControllers, Recording};
use crate::manifest::plan_of;
use crate::BatchError;

/// Told of each episode as it finishes (the command line's progress bar).
pub trait Progress: Sync {
    /// `record` was stored; `failures` counts the episodes of this run that
    /// did not converge so far, this one included.
    fn finished(&self, record: &Record, failures: u64);
}

impl<F: Fn(&Record, u64) + Sync> Progress for F {
    fn finished(&self, record: &Record, failures: u64) {
        self(record, failures)
    }
}

/// A sweep directory opened for one shard of a sweep: the plan checked, every
/// episode of the shard derivable, the finished ones known, the directory's
/// lock held (until the run ends or this is dropped).
pub struct SweepRun<'a> {
    dir: PathBuf,
    scenario: String,
    plan: Plan,
    shard: Shard,
    store: Store,
    /// The ids finished, before this run and by it.
    done: IdSet,
    /// How many were finished before this run.
    earlier: u64,
    /// How many this run finished.
    fresh: u64,
    recording: Option<Recording<'a>>,
    /// The front end's controllers of the plan's `LABEL:python` variants.
    caller: Option<&'a dyn CallerControllers>,
}

/// What a sweep run came to.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SweepOutcome {
    /// The episodes of the shard.
    pub episodes: u64,
    /// Those finished now, this run's and earlier runs'.
    pub finished: u64,
    /// Finished by this run.
    pub fresh: u64,
    /// Finished before this run.
    pub earlier: u64,
    /// Finished episodes that did not converge (refused scenarios included).
    pub failed: u64,
    /// The Parquet file written.
    pub parquet: PathBuf,
}

impl SweepOutcome {
    /// Whether every episode of the shard is finished (else the run was stopped).
    pub fn complete(&self) -> bool {
        self.finished == self.episodes
    }
}

impl<'a> SweepRun<'a> {
    /// Opens `dir` for `manifest` (whose `shard` is `I/N` or none; `auto`
    /// reads the environment, which is the front end's to do): checks
    /// the plan, derives every episode of the shard, so that a tie that
    /// cannot be resolved is refused before anything runs, checks the ids to
    /// record, then opens the store (resuming it when its manifest matches),
    /// which takes the directory's lock: a directory that another process
    /// writes is refused, naming it. Every error is the caller's input: the
    /// manifest, the directory.
    pub fn open(
        dir: &Path,
        manifest: &Manifest,
        recording: Option<Recording<'a>>,
    ) -> Result<SweepRun<'a>, BatchError> {
        let shard = match &manifest.shard {
            Some(text) => Shard::parse(text, |_| None)?,
            None => Shard::ALL,
        };
        let plan = plan_of(manifest)?;
        for id in (0..plan.episodes()).filter(|&id| shard.contains(id)) {
            plan.episode(id)?;
        }
        let ids = recording.iter().flat_map(|r| &r.ids);
        if let Some(&id) = ids.into_iter().find(|&&id| id >= plan.episodes()) {
            return Err(servo_sweep::SweepError::NoSuchEpisode {
                id,
                count: plan.episodes(),
            }
            .into());
        }
        let (store, done) = Store::open(dir, manifest)?;
        Ok(SweepRun {
            dir: dir.to_path_buf(),
            scenario: manifest.scenario.clone(),
            plan,
            shard,
            store,
            earlier: done.len(),
            fresh: 0,
            done,
            recording,
            caller: None,
        })
    }

    /// Hands the runner the front end's controllers for the plan's
    /// `LABEL:python` variants (a Python front end's callables).
    pub fn with_caller_controllers(mut self, caller: &'a dyn CallerControllers) -> Self {
        self.caller = Some(caller);
        self
    }

    /// The episodes of the shard.
    pub fn episodes(&self) -> u64 {
        self.shard.len_of(self.plan.episodes())
    }

    /// The episodes finished before this run.
    pub fn finished_before(&self) -> u64 {
        self.earlier
    }

    /// Runs the pending episodes on rayon's pool (a case's episodes on one
    /// thread, in order, sharing one teach: the caller's `install` chooses
    /// the pool), appending each to
    /// `episodes.jsonl` as it finishes and telling `progress`. A raised
    /// `stop` ends the episodes in flight (they stay pending, for the next
    /// run) and starts no more. Then writes `episodes.parquet` from all the
    /// finished episodes (each id once), and releases the directory's lock,
    /// on an error too.
    pub fn run(
        mut self,
        progress: &dyn Progress,
        stop: &StopFlag,
    ) -> Result<SweepOutcome, BatchError> {
        self.run_chosen(&|_| true, progress, stop)?;
        self.finish()
    }

    /// Runs the pending episodes whose ids `chosen` picks, as
    /// [`SweepRun::run`] runs them all, and returns how many finished: a
    /// search that spends its budget on a part of a sweep's episodes at a
    /// time (`servo tune`) calls it once per step, then
    /// [`SweepRun::finish`].
    pub fn run_chosen(
        &mut self,
        chosen: &(dyn Fn(u64) -> bool + Sync),
        progress: &dyn Progress,
        stop: &StopFlag,
    ) -> Result<u64, BatchError> {
        for variant in self.plan.controllers.iter().filter(|v| v.caller) {
            if !self.caller.is_some_and(|c| c.has(&variant.label)) {
                return Err(BatchError::NoCallerController {
                    label: variant.label.clone(),
                });
            }
        }
        let failures = AtomicU64::new(0);
        let finished = Mutex::new(Vec::new());
        let per_case = self.plan.per_case();
        (0..self.plan.cases())
            .into_par_iter()
            .try_for_each(|case| -> Result<(), BatchError> {
                // The laws of a case see one scene: the first to run teaches it.
                let mut teach = SharedTeach::new();
                let pending = (case * per_case..(case + 1) * per_case)
                    .filter(|&id| self.shard.contains(id) && !self.done.contains(id) && chosen(id));
                for id in pending {
                    if stop.is_requested() {
                        return Ok(());
                    }
                    let episode = self.plan.episode(id)?;
                    let record = run_episode(
                        &self.scenario,
                        &episode,
                        self.recording.as_ref(),
                        self.caller.filter(|_| self.plan.variant_of(id).caller),
                        stop,
                        &mut teach,
                    )?;
                    // An interrupted episode is in flight, not finished: the next run does it again.
                    if record
                        .summary
                        .as_ref()
                        .and_then(|s| s["stop_reason"].as_str())
                        == Some("interrupted")
                    {
                        return Ok(());
                    }
                    let failed = u64::from(!converged(&record));
                    let failures = failures.fetch_add(failed, Ordering::Relaxed) + failed;
                    self.store.append(&record)?;
                    finished.lock().unwrap_or_else(|e| e.into_inner()).push(id);
                    progress.finished(&record, failures);
                }
                Ok(())
            })?;
        let finished = finished.into_inner().unwrap_or_else(|e| e.into_inner());
        for &id in &finished {
            self.done.insert(id);
        }
        self.fresh += finished.len() as u64;
        Ok(finished.len() as u64)
    }

    /// Every finished episode of the directory, in the order they finished,
    /// each id once (its first record).
    pub fn records(&self) -> Result<Vec<Record>, BatchError> {
        let mut seen = IdSet::new();
        let mut out = Vec::new();
        for record in
            servo_sweep::record::records(&self.dir.join(store::EPISODES), self.plan.episodes())?
        {
            let record = record?;
            if seen.insert(record.episode.id) {
                out.push(record);
            }
        }
        Ok(out)
    }

    /// Writes `episodes.parquet` from all the finished episodes (each id
    /// once), releases the directory's lock, and says what the runs came to.
    pub fn finish(self) -> Result<SweepOutcome, BatchError> {
        let (mut finished, mut failed) = (0, 0);
        self.store.write_parquet(|record| {
            finished += u64::from(self.shard.contains(record.episode.id));
            failed += u64::from(!converged(record));
        })?;
        Ok(SweepOutcome {
            episodes: self.episodes(),
            finished,
            fresh: self.fresh,
            earlier: self.earlier,
            failed,
            parquet: self.dir.join(servo_sweep::parquet::PARQUET),
        })
    }
}

fn converged(record: &Record) -> bool {
    record
        .summary
        .as_ref()
        .is_some_and(|s| s["converged"] == true)
}
