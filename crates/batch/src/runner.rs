//! A sweep directory opened for one shard, and its pending episodes run in
//! parallel.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

use rayon::prelude::*;
use servo_sim::StopFlag;
use servo_sweep::store::{self, Manifest};
use servo_sweep::{Episode, Record, Shard, Store};

use crate::episode::{run_episode, Recording};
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
/// episode of the shard derived, the finished ones known.
pub struct SweepRun<'a> {
    dir: PathBuf,
    scenario: String,
    /// The episodes of the shard, in id order.
    mine: Vec<Episode>,
    store: Store,
    /// The ids finished, before this run and by it.
    done: BTreeSet<u64>,
    /// How many were finished before this run.
    earlier: u64,
    /// How many this run finished.
    fresh: u64,
    recording: Option<Recording<'a>>,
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
    /// record, then opens the store (resuming it when its manifest matches).
    /// Every error is the caller's input: the manifest, the directory.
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
        let mine = (0..plan.episodes())
            .filter(|&id| shard.contains(id))
            .map(|id| plan.episode(id))
            .collect::<Result<Vec<_>, _>>()?;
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
            mine,
            store,
            earlier: done.len() as u64,
            fresh: 0,
            done,
            recording,
        })
    }

    /// The episodes of the shard.
    pub fn episodes(&self) -> u64 {
        self.mine.len() as u64
    }

    /// The episodes finished before this run.
    pub fn finished_before(&self) -> u64 {
        self.earlier
    }

    /// Runs the pending episodes on rayon's pool (each on one thread: the
    /// caller's `install` chooses the pool), appending each to
    /// `episodes.jsonl` as it finishes and telling `progress`. A raised
    /// `stop` ends the episodes in flight (they stay pending, for the next
    /// run) and starts no more. Then writes `episodes.parquet` from all the
    /// finished episodes.
    pub fn run(
        mut self,
        progress: &dyn Progress,
        stop: &StopFlag,
    ) -> Result<SweepOutcome, BatchError> {
        self.run_chosen(&|_| true, progress, stop)?;
        self.finish()
    }

    /// Runs the pending episodes that `chosen` picks, as [`SweepRun::run`]
    /// runs them all, and returns how many finished: a search that spends
    /// its budget on a part of a sweep's episodes at a time (`servo tune`)
    /// calls it once per step, then [`SweepRun::finish`].
    pub fn run_chosen(
        &mut self,
        chosen: &(dyn Fn(&Episode) -> bool + Sync),
        progress: &dyn Progress,
        stop: &StopFlag,
    ) -> Result<u64, BatchError> {
        let failures = AtomicU64::new(0);
        let pending: Vec<&Episode> = self
            .mine
            .iter()
            .filter(|e| !self.done.contains(&e.id) && chosen(e))
            .collect();
        let finished = std::sync::Mutex::new(Vec::new());
        pending
            .par_iter()
            .try_for_each(|episode| -> Result<(), BatchError> {
                if stop.is_requested() {
                    return Ok(());
                }
                let record = run_episode(&self.scenario, episode, self.recording.as_ref(), stop)?;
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
                finished
                    .lock()
                    .unwrap_or_else(|e| e.into_inner())
                    .push(episode.id);
                progress.finished(&record, failures);
                Ok(())
            })?;
        let finished = finished.into_inner().unwrap_or_else(|e| e.into_inner());
        let count = finished.len() as u64;
        self.fresh += count;
        self.done.extend(finished);
        Ok(count)
    }

    /// Every finished episode of the directory, in the order they finished.
    pub fn records(&self) -> Result<Vec<Record>, BatchError> {
        Ok(store::read_records(&self.dir.join(store::EPISODES))?)
    }

    /// Writes `episodes.parquet` from all the finished episodes and says what
    /// the runs came to.
    pub fn finish(self) -> Result<SweepOutcome, BatchError> {
        let records = self.records()?;
        drop(self.store);
        let parquet = self.dir.join(servo_sweep::parquet::PARQUET);
        servo_sweep::parquet::write(&parquet, &records)?;
        let finished: BTreeSet<u64> = records.iter().map(|r| r.episode.id).collect();
        Ok(SweepOutcome {
            episodes: self.mine.len() as u64,
            finished: self
                .mine
                .iter()
                .filter(|e| finished.contains(&e.id))
                .count() as u64,
            fresh: self.fresh,
            earlier: self.earlier,
            failed: records.iter().filter(|r| !converged(r)).count() as u64,
            parquet,
        })
    }
}

fn converged(record: &Record) -> bool {
    record
        .summary
        .as_ref()
        .is_some_and(|s| s["converged"] == true)
}
