//! What a tuning run found, as numbers (`Comparison`, the trace) and as
//! `report.md`: the search trace, the chosen gains and their training score,
//! and the held-out check of the tuned against the untuned gains.

use std::collections::BTreeMap;
use std::fmt::Write as _;

use serde::Serialize;
use servo_geometry::statistics::quantile;
use servo_sweep::bins::rate_with_interval;
use servo_sweep::comparison::Comparison;
use servo_sweep::objective::episode_score;
use servo_sweep::Record;

use crate::search::Schedule;
use crate::spec::{command_line, TuneSpec};

/// One episode of a candidate, as `candidates.jsonl` lists it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub(crate) struct EpisodeScore {
    /// The training sweep's episode id.
    id: u64,
    /// The case.
    case: u64,
    /// Its score, s.
    score_s: f64,
    /// Declared converged.
    converged: bool,
    /// Truly converged.
    true_converged: bool,
}

impl EpisodeScore {
    pub(crate) fn of(record: &Record, duration_s: f64) -> EpisodeScore {
        let flag = |key: &str| {
            record
                .summary
                .as_ref()
                .is_some_and(|s| s.pointer(key) == Some(&serde_json::Value::Bool(true)))
        };
        EpisodeScore {
            id: record.episode.id,
            case: record.episode.case,
            score_s: episode_score(record, duration_s),
            converged: flag("/converged"),
            true_converged: flag("/true_check/converged"),
        }
    }
}

/// A candidate's score in one rung.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct CandidateScore {
    pub(crate) candidate: String,
    pub(crate) gains: BTreeMap<String, f64>,
    pub(crate) score_s: f64,
    pub(crate) episodes: Vec<EpisodeScore>,
    /// Whether it went on to the next rung (or won, in the last).
    pub(crate) kept: bool,
}

/// One rung of the search.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct RungTrace {
    pub(crate) rung: usize,
    pub(crate) cases: u64,
    pub(crate) scores: Vec<CandidateScore>,
}

/// What `report.md` is made of.
pub(crate) struct Inputs<'a> {
    pub(crate) spec: &'a TuneSpec,
    pub(crate) schedule: &'a Schedule,
    pub(crate) trace: &'a [RungTrace],
    pub(crate) chosen: &'a str,
    pub(crate) training_score_s: f64,
    pub(crate) holdout: &'a Comparison,
    pub(crate) duration_s: f64,
}

/// `report.md`.
pub(crate) fn markdown(inputs: &Inputs) -> String {
    let mut md = String::new();
    let spec = inputs.spec;
    let _ = writeln!(
        md,
        "# Tuning report\n\n`{}` (servo {}).\n",
        command_line(spec),
        spec.servo_version
    );
    let _ = writeln!(
        md,
        "Method: successive halving over {} candidates drawn as a Latin hypercube of the log-scaled ranges; each rung scores its candidates on the same first cases of the training set (common random numbers), keeps the better half, and doubles the cases. {} training episodes over {} cases. Objective (the same for every law): per episode, the time to converge when the run was declared converged and truly converged within the scenario's `[evaluation]` tolerance, else twice `duration_s` = {} s; the mean over the cases. A candidate the law's gain check refuses fails every case.\n",
        spec.candidates,
        inputs.schedule.episodes(),
        inputs.schedule.cases(),
        2.0 * inputs.duration_s,
    );
    let _ = writeln!(md, "## Search trace\n");
    for rung in inputs.trace {
        let _ = writeln!(
            md,
            "### Rung {} ({} cases)\n\ncandidate | {} | score (s) | declared / truly converged | kept\n--- | {}--- | --- | ---",
            rung.rung,
            rung.cases,
            rung.scores[0].gains.keys().map(|k| format!("`{k}`")).collect::<Vec<_>>().join(" | "),
            "--- | ".repeat(rung.scores[0].gains.len()),
        );
        let mut rows: Vec<&CandidateScore> = rung.scores.iter().collect();
        rows.sort_by(|a, b| a.score_s.total_cmp(&b.score_s));
        for s in rows {
            let _ = writeln!(
                md,
                "{} | {} | {:.3} | {} / {} | {}",
                s.candidate,
                s.gains
                    .values()
                    .map(|g| format!("{g}"))
                    .collect::<Vec<_>>()
                    .join(" | "),
                s.score_s,
                s.episodes.iter().filter(|e| e.converged).count(),
                s.episodes.iter().filter(|e| e.true_converged).count(),
                if s.kept { "yes" } else { "" },
            );
        }
        let _ = writeln!(md);
    }
    let _ = writeln!(
        md,
        "## Chosen\n\n`--controller '{}'`, training score {:.3} s; written as a scenario layer to `tuned.toml`.\n",
        inputs.chosen, inputs.training_score_s
    );
    let h = inputs.holdout;
    let _ = writeln!(
        md,
        "## Held-out check\n\n{} cases of seed {} (no training case). Rates with Wilson 95% intervals; times over the successes (declared and truly converged).\n\ngains | runs | converged | truly converged | declared but wrong | successes | time p50 / p90 (s) | mean score (s)\n--- | --- | --- | --- | --- | --- | --- | ---",
        h.second.runs, spec.holdout_seed
    );
    for arm in [&h.first, &h.second] {
        let rate = |k: u64| rate_with_interval(k, arm.runs, 1);
        let p = |q: f64| quantile(&arm.times_s, q).map_or("-".to_owned(), |t| format!("{t:.2}"));
        let _ = writeln!(
            md,
            "{} | {} | {} | {} | {} | {} | {} / {} | {:.3}",
            arm.label,
            arm.runs,
            rate(arm.converged),
            rate(arm.true_converged),
            arm.declared_but_wrong,
            rate(arm.successes),
            p(0.5),
            p(0.9),
            arm.mean_score_s
        );
    }
    let d = &h.score_difference;
    let _ = writeln!(
        md,
        "\nPaired, case by case: successes only with the tuned gains {}, only with the untuned {} (McNemar exact p = {:.4}). Score, tuned minus untuned: {:.3} s, 95% interval [{:.3}, {:.3}] over {} pairs (normal approximation){}.",
        h.only_second,
        h.only_first,
        h.mcnemar_p,
        d.mean,
        d.low,
        d.high,
        d.pairs,
        if d.resolved() { "" } else { "; the interval includes 0: no difference is resolved" }
    );
    md
}
