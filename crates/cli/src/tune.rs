//! `servo tune SCENARIO --controller SPEC --tune KEY=LO..HI ... --budget N --out DIR`:
//! one tuning procedure for every law (the servo-tune crate), resumable.

use std::path::PathBuf;

use clap::Args;
use servo_tune::{TuneSpec, Tuning, TUNE_SCHEMA};

use crate::output::print_line;
use crate::sweep::{progress_bar, Bar};
use crate::{BadInput, Outcome};

/// Tune a law's gains by successive halving on shared random cases, then
/// check them against the untuned gains on held-out cases.
#[derive(Debug, Args)]
pub struct TuneArgs {
    /// A shipped scenario name or a path to a TOML file.
    scenario: String,
    /// The law: [LABEL:]NAME[,KEY=VALUE...], as `servo sweep --controller`.
    #[arg(long, value_name = "SPEC")]
    controller: String,
    /// A key of the law and its range, searched on a log scale (repeatable): e.g.
    /// `controller.k_v=0.05..2`.
    #[arg(long = "tune", value_name = "KEY=LO..HI", required = true)]
    tunes: Vec<String>,
    /// Override a key for every episode, before the draws (as `servo run --set`).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    overrides: Vec<String>,
    /// Vary a key over the cases, as `servo sweep --vary`.
    #[arg(long = "vary", value_name = "KEY=DIST")]
    varies: Vec<String>,
    /// Training episodes at most (the search's budget).
    #[arg(long)]
    budget: u64,
    /// Candidates of the first rung (halved each rung down to two).
    #[arg(long, default_value_t = 16)]
    candidates: usize,
    /// Seeds the training cases and the candidates.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Held-out cases the chosen and the untuned gains are compared on.
    #[arg(long, default_value_t = 200)]
    holdout: u64,
    /// The held-out cases' seed (default: the training seed + 1000003).
    #[arg(long)]
    holdout_seed: Option<u64>,
    /// The tune directory: tune.json, training/, candidates.jsonl, tuned.toml, holdout/, report.md.
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
}

pub fn run(args: TuneArgs) -> anyhow::Result<Outcome> {
    let spec = TuneSpec {
        schema: TUNE_SCHEMA.to_owned(),
        servo_version: env!("CARGO_PKG_VERSION").to_owned(),
        scenario: args.scenario,
        controller: args.controller,
        tune: args.tunes,
        set: args.overrides,
        vary: args.varies,
        budget: args.budget,
        candidates: args.candidates,
        seed: args.seed,
        holdout: args.holdout,
        holdout_seed: args
            .holdout_seed
            .unwrap_or_else(|| args.seed.wrapping_add(1_000_003)),
    };
    let tuning = Tuning::open(&args.out, spec).map_err(BadInput::new)?;
    let stop = crate::interrupt::flag();
    let bar = Bar(progress_bar(tuning.episodes(), 0));
    let outcome = tuning.run(&bar, &stop)?;
    bar.0.finish_and_clear();
    let Some(holdout) = outcome.holdout else {
        print_line(format!(
            "tune {}: stopped before the end; run the same command again to resume",
            args.out.display()
        ))?;
        return Ok(Outcome::Interrupted);
    };
    let gains = outcome
        .chosen
        .unwrap_or_default()
        .iter()
        .map(|(k, v)| format!("{k} = {v}"))
        .collect::<Vec<_>>()
        .join(", ");
    let d = holdout.score_difference;
    print_line(format!(
        "tune {}: chose {gains} (training score {:.3} s); held out ({} cases): successes {} tuned vs {} untuned (McNemar p = {:.4}), score difference {:.3} s [{:.3}, {:.3}]; wrote {} and {}",
        args.out.display(),
        outcome.training_score_s.unwrap_or(f64::NAN),
        holdout.second.runs,
        holdout.second.successes,
        holdout.first.successes,
        holdout.mcnemar_p,
        d.mean,
        d.low,
        d.high,
        outcome.tuned.map(|p| p.display().to_string()).unwrap_or_default(),
        outcome.report.map(|p| p.display().to_string()).unwrap_or_default(),
    ))?;
    Ok(Outcome::Success)
}
