//! `servo sweep SCENARIO --runs N [--seed S] [--vary KEY=DIST ...] [--controller SPEC ...] --out DIR`
//! and `servo sweep merge DIR... --out DIR`: Monte Carlo sweeps on all cores,
//! resumable, sharded over a cluster with no coordinator.

use std::io::IsTerminal;
use std::path::{Path, PathBuf};

use anyhow::Context;
use clap::{Args, Subcommand};
use servo_batch::{plan_of, EpisodeRecorder, EpisodeRecording, Progress, Recording, SweepRun};
use servo_sim::observe::Observer;
use servo_sim::Simulation;
use servo_sweep::store::{self, Manifest, MANIFEST_SCHEMA};
use servo_sweep::{Record, Shard};

use crate::output::print_line;
use crate::recording::{Destination, RecordOptions, Recorder};
use crate::{BadInput, Outcome};

/// Run a sweep of randomized episodes, or merge the directories of its shards.
#[derive(Debug, Args)]
#[command(args_conflicts_with_subcommands = true, subcommand_negates_reqs = true)]
pub struct SweepArgs {
    #[command(subcommand)]
    command: Option<SweepCommand>,
    /// A shipped scenario name or a path to a TOML file.
    #[arg(required = true)]
    scenario: Option<String>,
    /// Sampled cases; each runs once per --controller (episode id = case * controllers + index).
    #[arg(long, required = true)]
    runs: Option<u64>,
    /// The sweep's seed: every episode derives from (seed, episode id) alone.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Override a key for every episode, before the draws (as `servo run --set`).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    overrides: Vec<String>,
    /// Vary a key: uniform(a,b), normal(mu,sigma), choice(v1,v2,...), range(a,b,step),
    /// rotation(lo_deg,hi_deg) on a pose table (`mount`, `initial.camera`: a random axis), or
    /// ref(OTHER.KEY)[*k][+c|-c] to tie it to an earlier --vary.
    #[arg(long = "vary", value_name = "KEY=DIST")]
    varies: Vec<String>,
    /// A law each case runs with: [LABEL:]NAME[,KEY=VALUE...] (VALUE a TOML value or a ref(...) tie);
    /// default: the scenario's own controller.
    #[arg(long = "controller", value_name = "SPEC")]
    controllers: Vec<String>,
    /// The sweep directory: sweep.json, episodes.jsonl, episodes.parquet, rrd/.
    #[arg(long, value_name = "DIR", required = true)]
    out: Option<PathBuf>,
    /// Run only shard I of N (ids with id % N == I), or `auto` from SLURM_ARRAY_TASK_ID /
    /// SLURM_ARRAY_TASK_MIN / SLURM_ARRAY_TASK_STEP / SLURM_ARRAY_TASK_COUNT, or from
    /// JOB_COMPLETION_INDEX with SERVO_SHARD_COUNT (Kubernetes Indexed Job).
    #[arg(long, value_name = "I/N|auto")]
    shard: Option<String>,
    /// Record every episode that does not converge to DIR/rrd/episode-ID.rrd (it is run again, recorded).
    #[arg(long)]
    record_failures: bool,
    /// Record this episode to DIR/rrd/episode-ID.rrd (repeatable).
    #[arg(long = "record", value_name = "ID")]
    record: Vec<u64>,
}

#[derive(Debug, Subcommand)]
enum SweepCommand {
    /// Merge the directories of a sweep's shards into one sweep directory.
    Merge(MergeArgs),
}

#[derive(Debug, Args)]
struct MergeArgs {
    /// Shard directories of one sweep.
    #[arg(required = true)]
    dirs: Vec<PathBuf>,
    /// The merged directory (must not hold a sweep).
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
}

/// The `servo` version a sweep directory records and checks.
const VERSION: &str = env!("CARGO_PKG_VERSION");

pub fn run(args: SweepArgs) -> anyhow::Result<Outcome> {
    if let Some(SweepCommand::Merge(merge)) = args.command {
        return self::merge(merge);
    }
    let (scenario, runs, out) = match (args.scenario, args.runs, args.out) {
        (Some(s), Some(r), Some(o)) => (s, r, o),
        _ => unreachable!("clap requires SCENARIO, --runs and --out without a subcommand"),
    };
    let manifest = Manifest {
        schema: MANIFEST_SCHEMA.to_owned(),
        servo_version: VERSION.to_owned(),
        scenario,
        runs,
        seed: args.seed,
        set: args.overrides,
        vary: args.varies,
        controllers: args.controllers,
        shard: None,
    };
    let shard = match &args.shard {
        Some(text) => Shard::parse(text, |name| std::env::var(name).ok()).map_err(BadInput::new)?,
        None => Shard::ALL,
    };
    let manifest = Manifest {
        shard: args.shard.as_ref().map(|_| shard.to_string()),
        ..manifest
    };
    let recording = Recording {
        dir: out.join("rrd"),
        ids: args.record.iter().copied().collect(),
        failures: args.record_failures,
        recorder: &RerunEpisodes,
    };
    let sweep = SweepRun::open(&out, &manifest, Some(recording)).map_err(BadInput::new)?;
    let stop = crate::interrupt::flag();
    let bar = Bar(progress_bar(sweep.episodes(), sweep.finished_before()));
    // A `LABEL:python` variant needs the Python front end: the user's input.
    let outcome = sweep.run(&bar, &stop).map_err(|e| match e {
        servo_batch::BatchError::NoCallerController { .. } => BadInput::new(e),
        other => anyhow::Error::from(other),
    })?;
    bar.0.finish_and_clear();
    print_line(format!(
        "sweep {}: {} of {} episodes of shard {shard} finished ({} now, {} earlier), {} did not converge; wrote {}",
        out.display(),
        outcome.finished,
        outcome.episodes,
        outcome.fresh,
        outcome.earlier,
        outcome.failed,
        outcome.parquet.display()
    ))?;
    Ok(if outcome.complete() {
        Outcome::Success
    } else {
        Outcome::Interrupted
    })
}

/// The one place a sweep records: a Rerun file of the episode (in a build
/// without the recorder, the refusal that says how to get one).
struct RerunEpisodes;

impl EpisodeRecorder for RerunEpisodes {
    fn open(
        &self,
        simulation: &Simulation,
        rrd: &Path,
    ) -> Result<Box<dyn EpisodeRecording>, Box<dyn std::error::Error + Send + Sync>> {
        let destination = Destination::File(rrd.to_path_buf());
        let recorder = Recorder::new(
            &destination,
            &simulation.config().name,
            RecordOptions::default(),
        )
        .with_context(|| format!("cannot record to {}", rrd.display()))?;
        Ok(Box::new(RerunEpisode {
            recorder,
            destination,
        }))
    }
}

/// One episode's Rerun file, being written.
struct RerunEpisode {
    recorder: Recorder,
    destination: Destination,
}

impl EpisodeRecording for RerunEpisode {
    fn observer(&mut self) -> &mut dyn Observer {
        &mut self.recorder
    }

    fn finish(self: Box<Self>) -> Result<String, Box<dyn std::error::Error + Send + Sync>> {
        self.recorder.finish().context("the Rerun recording")?;
        Ok(self.destination.describe())
    }
}

/// The progress bar, told of each finished episode.
pub(crate) struct Bar(pub(crate) indicatif::ProgressBar);

impl Progress for Bar {
    fn finished(&self, _: &Record, failures: u64) {
        self.0.set_message(format!("failures {failures}"));
        self.0.inc(1);
    }
}

/// done/total, the rate, the ETA and the failures so far, on a terminal only.
pub(crate) fn progress_bar(total: u64, done: u64) -> indicatif::ProgressBar {
    if !std::io::stderr().is_terminal() {
        return indicatif::ProgressBar::hidden();
    }
    let bar = indicatif::ProgressBar::new(total);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "[{bar:30}] {pos}/{len} episodes  {per_sec}  ETA {eta}  {msg}",
        )
        .expect("a valid template")
        .progress_chars("=> "),
    );
    bar.set_position(done);
    bar.reset_eta();
    bar.set_message("failures 0");
    bar
}

fn merge(args: MergeArgs) -> anyhow::Result<Outcome> {
    let (manifest, records) = store::read_sweep(&args.dirs).map_err(BadInput::new)?;
    store::write_merged(&args.out, &manifest, &records).map_err(BadInput::new)?;
    let total = plan_of(&manifest).map_err(BadInput::new)?.episodes();
    print_line(format!(
        "merged {} directories into {}: {} of {total} episodes{}",
        args.dirs.len(),
        args.out.display(),
        records.len(),
        if (records.len() as u64) < total {
            " (some shards are not finished)"
        } else {
            ""
        }
    ))?;
    Ok(Outcome::Success)
}
