//! `tune.json`: everything that decides a tuning run, and the command line
//! that makes (and resumes) it.

use serde::{Deserialize, Serialize};

/// Schema tag of `tune.json`.
pub const TUNE_SCHEMA: &str = "servo.tune/1";

/// Everything that decides a tuning run: what `tune.json` keeps and a resume
/// must match.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TuneSpec {
    /// [`TUNE_SCHEMA`].
    pub schema: String,
    /// The `servo` version that made it.
    pub servo_version: String,
    /// A shipped scenario name or a path.
    pub scenario: String,
    /// The law, as `--controller [LABEL:]NAME[,KEY=VALUE...]`.
    pub controller: String,
    /// `KEY=LO..HI`, one a searched key.
    pub tune: Vec<String>,
    /// `--set` overrides of every episode.
    pub set: Vec<String>,
    /// `--vary KEY=DIST`: the distribution of the cases.
    pub vary: Vec<String>,
    /// Training episodes at most.
    pub budget: u64,
    /// Candidates of the first rung.
    pub candidates: usize,
    /// The training cases' and the candidates' seed.
    pub seed: u64,
    /// Held-out cases.
    pub holdout: u64,
    /// The held-out cases' seed (not `seed`: no case is shared).
    pub holdout_seed: u64,
}

/// The command that makes (and resumes) this tuning run.
pub(crate) fn command_line(spec: &TuneSpec) -> String {
    let mut line = format!(
        "servo tune {} --controller '{}'",
        spec.scenario, spec.controller
    );
    for t in &spec.tune {
        line.push_str(&format!(" --tune {t}"));
    }
    for s in &spec.set {
        line.push_str(&format!(" --set '{s}'"));
    }
    for v in &spec.vary {
        line.push_str(&format!(" --vary '{v}'"));
    }
    line.push_str(&format!(
        " --budget {} --candidates {} --seed {} --holdout {} --holdout-seed {}",
        spec.budget, spec.candidates, spec.seed, spec.holdout, spec.holdout_seed
    ));
    line
}
