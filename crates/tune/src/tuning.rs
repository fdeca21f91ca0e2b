//! A tune directory: `tune.json` (the command, checked on resume),
//! `training/` (the search's episodes, a sweep with one controller variant
//! a candidate), `candidates.jsonl` (every candidate, its episodes and its
//! score in each rung it reached), `tuned.toml` (the chosen gains as a
//! scenario layer), `holdout/` (the untuned and the tuned gains on held-out
//! cases, a sweep of its own seed) and `report.md`.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use servo_batch::{plan_of, Progress, SweepRun};
use servo_scenario::{LawName, TorqueLaw};
use servo_sim::{SimError, StopFlag};
use servo_sweep::comparison::Comparison;
use servo_sweep::objective::{episode_score, varied_duration};
use servo_sweep::store::{Manifest, MANIFEST_SCHEMA};
use servo_sweep::{ControllerVariant, Expr, Record, Vary};

use crate::report::{self, RungTrace};
use crate::search::{best, latin_hypercube, Schedule};
use crate::spec::{command_line, TuneSpec};
use crate::{TuneError, TuneRange};

/// The file names of a tune directory.
const SPEC: &str = "tune.json";
const CANDIDATES: &str = "candidates.jsonl";
const TUNED: &str = "tuned.toml";
const REPORT: &str = "report.md";

/// The ChaCha8 seed of the candidates: the tune's seed on a stream of its own,
/// apart from the cases' (which the sweep plan draws from the seed itself).
const CANDIDATE_STREAM: u64 = 0x7475_6e65; // "tune"

/// What a tuning run came to.
#[derive(Debug, Clone, PartialEq)]
pub struct TuneOutcome {
    /// Whether the search and the held-out check are complete (else a stop
    /// request ended the run; running it again resumes).
    pub complete: bool,
    /// The chosen candidate's gains, key by key, once the search is complete.
    pub chosen: Option<BTreeMap<String, f64>>,
    /// Its training score, s.
    pub training_score_s: Option<f64>,
    /// The held-out comparison (`first` the untuned gains, `second` the
    /// tuned), once complete.
    pub holdout: Option<Comparison>,
    /// `tuned.toml`, once written.
    pub tuned: Option<PathBuf>,
    /// `report.md`, once written.
    pub report: Option<PathBuf>,
}

/// A tune directory opened for a [`TuneSpec`]: the spec checked, the
/// candidates drawn, the training sweep opened (resumed when it exists).
pub struct Tuning {
    dir: PathBuf,
    spec: TuneSpec,
    ranges: Vec<TuneRange>,
    duration_s: f64,
    /// `(label, spec text, gains)` of every candidate, in index order.
    candidates: Vec<Candidate>,
    schedule: Schedule,
    training: SweepRun<'static>,
    /// The untuned law as a controller variant: its name and its own settings.
    law: (String, String),
}

#[derive(Debug, Clone)]
struct Candidate {
    label: String,
    spec: String,
    gains: Vec<f64>,
}

impl Tuning {
    /// Opens `dir` for `spec`: checks the ranges against the law, the search
    /// settings against the budget, and that the law's gain check admits at
    /// least one candidate; creates the directory or resumes it when its
    /// `tune.json` matches.
    pub fn open(dir: &Path, spec: TuneSpec) -> Result<Tuning, TuneError> {
        let variant = ControllerVariant::parse(&spec.controller)?;
        let name = variant
            .name
            .clone()
            .expect("a parsed --controller names its law");
        let law = LawName::all()
            .iter()
            .copied()
            .find(|law| law.as_str() == name)
            .ok_or_else(|| {
                TuneError::Search(format!(
                    "--controller {}: `{name}` is not a law; allowed: {}",
                    spec.controller,
                    LawName::names().join(", ")
                ))
            })?;
        let ranges = ranges(&spec.tune, law, torque_law(&spec, &variant), &variant)?;
        let varies = spec
            .vary
            .iter()
            .map(|v| Vary::parse(v))
            .collect::<Result<Vec<_>, _>>()?;
        if let Some(vary) = varied_duration(&varies) {
            return Err(TuneError::Search(format!(
                "--vary {}: the objective charges a failure twice duration_s, so every case must share one duration; set it with --set duration_s=...",
                vary.text
            )));
        }
        if spec.holdout == 0 {
            return Err(TuneError::Search(
                "--holdout 0: the chosen gains are checked on held-out cases; allowed: --holdout >= 1".into(),
            ));
        }
        if spec.holdout_seed == spec.seed {
            return Err(TuneError::Search(format!(
                "--holdout-seed {} is the training seed: the held-out cases would be the training cases; allowed: another seed",
                spec.holdout_seed
            )));
        }
        let duration_s = servo_scenario::load(&spec.scenario, &spec.set)
            .map_err(SimError::from)?
            .config
            .duration_s;
        let schedule = Schedule::new(spec.candidates, spec.budget)?;
        let own_settings = spec
            .controller
            .find(',')
            .map_or(String::new(), |comma| spec.controller[comma..].to_owned());
        let candidates: Vec<Candidate> =
            latin_hypercube(spec.candidates, ranges.len(), spec.seed ^ CANDIDATE_STREAM)
                .into_iter()
                .enumerate()
                .map(|(index, point)| {
                    let gains: Vec<f64> =
                        ranges.iter().zip(&point).map(|(r, &u)| r.at(u)).collect();
                    let label = format!("c{index:02}");
                    let spec = format!(
                        "{label}:{name}{own_settings}{}",
                        settings_text(&ranges, &gains)
                    );
                    Candidate { label, spec, gains }
                })
                .collect();
        std::fs::create_dir_all(dir).map_err(|e| io(dir, e))?;
        check_or_write_spec(dir, &spec)?;
        let manifest = Manifest {
            schema: MANIFEST_SCHEMA.to_owned(),
            servo_version: spec.servo_version.clone(),
            scenario: spec.scenario.clone(),
            runs: schedule.cases(),
            seed: spec.seed,
            set: spec.set.clone(),
            vary: spec.vary.clone(),
            controllers: candidates.iter().map(|c| c.spec.clone()).collect(),
            shard: None,
        };
        refuse_if_no_candidate_validates(&manifest)?;
        let training = SweepRun::open(&dir.join("training"), &manifest, None)?;
        Ok(Tuning {
            dir: dir.to_path_buf(),
            spec,
            ranges,
            duration_s,
            candidates,
            schedule,
            training,
            law: (name, own_settings),
        })
    }

    /// The episodes of the whole run: the search's and the held-out ones.
    pub fn episodes(&self) -> u64 {
        self.schedule.episodes() + 2 * self.spec.holdout
    }

    /// The search's schedule.
    pub fn schedule(&self) -> &Schedule {
        &self.schedule
    }

    /// Runs the search, then the held-out check, telling `progress` of each
    /// episode; a raised `stop` ends the episodes in flight and returns an
    /// incomplete outcome (running again resumes).
    pub fn run(
        mut self,
        progress: &dyn Progress,
        stop: &StopFlag,
    ) -> Result<TuneOutcome, TuneError> {
        let incomplete = TuneOutcome {
            complete: false,
            chosen: None,
            training_score_s: None,
            holdout: None,
            tuned: None,
            report: None,
        };
        let count = self.candidates.len() as u64;
        let mut alive: Vec<usize> = (0..self.candidates.len()).collect();
        let mut trace: Vec<RungTrace> = Vec::new();
        for (r, rung) in self.schedule.rungs.clone().iter().enumerate() {
            let wanted =
                |candidate: usize| (0..rung.cases).map(move |case| case * count + candidate as u64);
            let ids: std::collections::BTreeSet<u64> =
                alive.iter().flat_map(|&c| wanted(c)).collect();
            self.training
                .run_chosen(&|id| ids.contains(&id), progress, stop)?;
            let records: BTreeMap<u64, Record> = self
                .training
                .records()?
                .into_iter()
                .map(|r| (r.episode.id, r))
                .collect();
            if ids.iter().any(|id| !records.contains_key(id)) {
                self.write_candidates(&trace)?;
                return Ok(incomplete);
            }
            let scores: Vec<(usize, f64, Vec<u64>)> = alive
                .iter()
                .map(|&c| {
                    let episodes: Vec<u64> = wanted(c).collect();
                    let total: f64 = episodes
                        .iter()
                        .map(|id| episode_score(&records[id], self.duration_s))
                        .sum();
                    (c, total / rung.cases as f64, episodes)
                })
                .collect();
            let keep = self
                .schedule
                .rungs
                .get(r + 1)
                .map_or(1, |next| next.candidates);
            let pairs: Vec<(usize, f64)> = scores.iter().map(|(c, s, _)| (*c, *s)).collect();
            alive = best(&pairs, keep);
            trace.push(RungTrace {
                rung: r,
                cases: rung.cases,
                scores: scores
                    .into_iter()
                    .map(|(c, score, episodes)| report::CandidateScore {
                        candidate: self.candidates[c].label.clone(),
                        gains: self.gains_of(c),
                        score_s: score,
                        episodes: episodes
                            .iter()
                            .map(|id| report::EpisodeScore::of(&records[id], self.duration_s))
                            .collect(),
                        kept: alive.contains(&c),
                    })
                    .collect(),
            });
        }
        self.write_candidates(&trace)?;
        let winner = alive[0];
        let training_score_s = trace
            .last()
            .and_then(|t| {
                t.scores
                    .iter()
                    .find(|s| s.candidate == self.candidates[winner].label)
            })
            .map(|s| s.score_s)
            .expect("the last rung scored the winner");
        let tuned = self.write_tuned(winner, training_score_s)?;
        let holdout = self.holdout(winner, progress, stop)?;
        let chosen = self.candidates[winner].spec.clone();
        let gains = self.gains_of(winner);
        let (spec, schedule, duration_s, dir) = (
            self.spec.clone(),
            self.schedule.clone(),
            self.duration_s,
            self.dir.clone(),
        );
        self.training.finish()?;
        let Some(holdout) = holdout else {
            return Ok(TuneOutcome {
                chosen: Some(gains),
                training_score_s: Some(training_score_s),
                tuned: Some(tuned),
                ..incomplete
            });
        };
        let report = dir.join(REPORT);
        let text = report::markdown(&report::Inputs {
            spec: &spec,
            schedule: &schedule,
            trace: &trace,
            chosen: &chosen,
            training_score_s,
            holdout: &holdout,
            duration_s,
        });
        write_atomically(&report, &text)?;
        Ok(TuneOutcome {
            complete: true,
            chosen: Some(gains),
            training_score_s: Some(training_score_s),
            holdout: Some(holdout),
            tuned: Some(tuned),
            report: Some(report),
        })
    }

    fn gains_of(&self, candidate: usize) -> BTreeMap<String, f64> {
        self.ranges
            .iter()
            .zip(&self.candidates[candidate].gains)
            .map(|(r, &g)| (r.key.clone(), g))
            .collect()
    }

    /// The untuned and the tuned law on the held-out cases, compared case by
    /// case; `None` when stopped before every case ran.
    fn holdout(
        &self,
        winner: usize,
        progress: &dyn Progress,
        stop: &StopFlag,
    ) -> Result<Option<Comparison>, TuneError> {
        let (name, own) = &self.law;
        let manifest = Manifest {
            schema: MANIFEST_SCHEMA.to_owned(),
            servo_version: self.spec.servo_version.clone(),
            scenario: self.spec.scenario.clone(),
            runs: self.spec.holdout,
            seed: self.spec.holdout_seed,
            set: self.spec.set.clone(),
            vary: self.spec.vary.clone(),
            controllers: vec![
                format!("untuned:{name}{own}"),
                format!(
                    "tuned:{name}{own}{}",
                    settings_text(&self.ranges, &self.candidates[winner].gains)
                ),
            ],
            shard: None,
        };
        let outcome =
            SweepRun::open(&self.dir.join("holdout"), &manifest, None)?.run(progress, stop)?;
        if !outcome.complete() {
            return Ok(None);
        }
        let records: Vec<Record> = servo_sweep::record::records(
            &self.dir.join("holdout").join(servo_sweep::store::EPISODES),
            manifest.episodes(),
        )?
        .collect::<Result<_, _>>()?;
        Ok(Some(Comparison::of(
            &records,
            "untuned",
            "tuned",
            self.duration_s,
        )))
    }

    /// `candidates.jsonl`: one line a candidate and rung, rewritten whole
    /// (through a temporary file) after each rung; `training/episodes.jsonl`
    /// is what a resume reads.
    fn write_candidates(&self, trace: &[RungTrace]) -> Result<(), TuneError> {
        let mut text = String::new();
        for rung in trace {
            for score in &rung.scores {
                let line = serde_json::json!({
                    "rung": rung.rung,
                    "cases": rung.cases,
                    "candidate": score.candidate,
                    "gains": score.gains,
                    "score_s": score.score_s,
                    "kept": score.kept,
                    "episodes": score.episodes,
                });
                text.push_str(&line.to_string());
                text.push('\n');
            }
        }
        write_atomically(&self.dir.join(CANDIDATES), &text)
    }

    /// `tuned.toml`: a layer on the tuned scenario that sets the chosen gains.
    fn write_tuned(&self, winner: usize, training_score_s: f64) -> Result<PathBuf, TuneError> {
        let spec = &self.spec;
        let base = if Path::new(&spec.scenario).exists() {
            std::fs::canonicalize(&spec.scenario)
                .map_err(|e| io(Path::new(&spec.scenario), e))?
                .display()
                .to_string()
        } else {
            spec.scenario.clone()
        };
        let mut text = format!(
            "# The gains `servo tune` chose (servo {}): successive halving over {} candidates, \
             {} training episodes (seed {}), training score {:.3} s over {} cases.\n\
             # {}\n\
             # The held-out check is in report.md. Name this file as a scenario or as a `base`.\n\
             base = {}\n",
            spec.servo_version,
            spec.candidates,
            self.schedule.episodes(),
            spec.seed,
            training_score_s,
            self.schedule.cases(),
            command_line(spec),
            toml::Value::String(base),
        );
        // The law as the spec gives it, then the chosen gains: the layer runs
        // that law, not the scenario's own.
        let variant = ControllerVariant::parse(&spec.controller)?;
        let (mut controller, mut elsewhere) = (Vec::new(), Vec::new());
        if let Some(name) = &variant.name {
            controller.push(format!("name = {}", toml::Value::String(name.clone())));
        }
        for (key, expr) in &variant.settings {
            let line = match expr {
                Expr::Literal(value) => format!("{} = {value}", key),
                // A tie is drawn per case: a layer cannot hold it.
                Expr::Ref { .. } => format!(
                    "# {key}: tied per case by the spec (`{}`), not set here",
                    variant.text
                ),
            };
            match key.strip_prefix("controller.") {
                Some(own) => controller.push(line.replacen(key.as_str(), own, 1)),
                None => elsewhere.push(line),
            }
        }
        for (key, value) in self.gains_of(winner) {
            match key.strip_prefix("controller.") {
                Some(own) => controller.push(format!("{own} = {value:?}")),
                // A dotted key before the first table: `torque.k = 1.0`.
                None => elsewhere.push(format!("{key} = {value:?}")),
            }
        }
        for line in elsewhere {
            text.push_str(&line);
            text.push('\n');
        }
        text.push_str("\n[controller]\n");
        for line in controller {
            text.push_str(&line);
            text.push('\n');
        }
        let path = self.dir.join(TUNED);
        write_atomically(&path, &text)?;
        Ok(path)
    }
}

/// The torque law the episodes run under, if any: the `--controller` spec's
/// `torque.law`, else the scenario's (with the `--set` overrides).
fn torque_law(spec: &TuneSpec, variant: &ControllerVariant) -> Option<TorqueLaw> {
    let set = variant.settings.iter().find(|(key, _)| key == "torque.law");
    match set {
        Some((_, Expr::Literal(toml::Value::String(name)))) => TorqueLaw::from_name(name),
        Some(_) => None,
        None => servo_scenario::load(&spec.scenario, &spec.set)
            .ok()
            .and_then(|loaded| loaded.config.torque.map(|t| t.law)),
    }
}

/// The `--tune` ranges, each a numeric setting of `law` (or of the
/// `torque_law` the episodes run under), none given twice and none the
/// `--controller` spec already sets.
fn ranges(
    texts: &[String],
    law: LawName,
    torque_law: Option<TorqueLaw>,
    variant: &ControllerVariant,
) -> Result<Vec<TuneRange>, TuneError> {
    let settings: Vec<&str> = law
        .numeric_settings()
        .iter()
        .chain(torque_law.map_or(&[][..], TorqueLaw::numeric_settings))
        .copied()
        .collect();
    if texts.is_empty() {
        return Err(TuneError::Search(
            "nothing to tune: give at least one --tune KEY=LO..HI (e.g. controller.k_v=0.05..2)"
                .into(),
        ));
    }
    let mut ranges: Vec<TuneRange> = Vec::new();
    for text in texts {
        let range = TuneRange::parse(text)?;
        let fail = |message: String| TuneError::Tune {
            arg: text.clone(),
            message,
        };
        if !settings.contains(&range.key.as_str()) {
            return Err(fail(format!(
                "`{}` is not a setting of the `{law}` law{}, which reads {}",
                range.key,
                torque_law.map_or(String::new(), |t| format!(
                    " under the torque law `{}`",
                    t.as_str()
                )),
                settings.join(", ")
            )));
        }
        if ranges.iter().any(|r| r.key == range.key) {
            return Err(fail(format!("`{}` is tuned twice", range.key)));
        }
        if variant.settings.iter().any(|(key, _)| *key == range.key) {
            return Err(fail(format!(
                "`{}` is set by --controller {} and cannot be tuned as well",
                range.key, variant.text
            )));
        }
        ranges.push(range);
    }
    Ok(ranges)
}

/// `,KEY=VALUE` for each tuned key.
fn settings_text(ranges: &[TuneRange], gains: &[f64]) -> String {
    ranges
        .iter()
        .zip(gains)
        .map(|(r, g)| format!(",{}={g:?}", r.key))
        .collect()
}

/// Refuses the run when the law's check (scenario validation, which runs
/// the gain check) refuses every candidate on the first case.
fn refuse_if_no_candidate_validates(manifest: &Manifest) -> Result<(), TuneError> {
    let plan = plan_of(manifest)?;
    let mut first = None;
    for id in 0..manifest.controllers.len() as u64 {
        let episode = plan.episode(id)?;
        match servo_scenario::load(&manifest.scenario, &episode.overrides) {
            Ok(_) => return Ok(()),
            Err(error) => {
                first.get_or_insert_with(|| {
                    format!("{}: {}", episode.controller, servo_batch::one_line(&error))
                });
            }
        }
    }
    Err(TuneError::RefusedEverywhere {
        first: first.unwrap_or_default(),
    })
}

fn check_or_write_spec(dir: &Path, spec: &TuneSpec) -> Result<(), TuneError> {
    let path = dir.join(SPEC);
    if path.exists() {
        let text = std::fs::read_to_string(&path).map_err(|e| io(&path, e))?;
        let found: TuneSpec = serde_json::from_str(&text).map_err(|e| TuneError::Format {
            path: path.clone(),
            message: e.to_string(),
        })?;
        let (a, b) = (
            serde_json::to_value(spec).expect("a spec serializes"),
            serde_json::to_value(&found).expect("a spec serializes"),
        );
        let differences: Vec<String> = a
            .as_object()
            .expect("a spec is an object")
            .iter()
            .filter(|(key, value)| b.get(key.as_str()) != Some(value))
            .map(|(key, value)| format!("{key}: {value} vs {}", b[key.as_str()]))
            .collect();
        if !differences.is_empty() {
            return Err(TuneError::Mismatch {
                dir: dir.to_path_buf(),
                differences: differences.join("; "),
            });
        }
        Ok(())
    } else {
        let text = serde_json::to_string_pretty(spec).expect("a spec serializes") + "\n";
        write_atomically(&path, &text)
    }
}

fn write_atomically(path: &Path, text: &str) -> Result<(), TuneError> {
    let partial = path.with_extension("partial");
    std::fs::write(&partial, text).map_err(|e| io(&partial, e))?;
    std::fs::rename(&partial, path).map_err(|e| io(path, e))
}

fn io(path: &Path, source: std::io::Error) -> TuneError {
    TuneError::Io {
        path: path.to_path_buf(),
        source,
    }
}
