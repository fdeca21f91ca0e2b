//! The objective every law is tuned by, the same for all: per episode, the
//! time to converge when the run was declared converged and truly converged
//! (`true_check`), else twice `duration_s`; a candidate's score is the mean
//! over the shared cases. A refused scenario (the law's own gain check) is a
//! failure on that case. The truth judges here, after the run: scoring is
//! evaluation, and nothing of it reaches the loop.

use crate::{Record, Vary};

/// Whether a record is a success of the objective: declared converged and
/// truly converged.
pub fn succeeded(record: &Record) -> bool {
    record
        .summary
        .as_ref()
        .is_some_and(|s| s["converged"] == true && s["true_check"]["converged"] == true)
}

/// One episode's score, s: its time to converge on a success, else
/// `2 duration_s`.
pub fn episode_score(record: &Record, duration_s: f64) -> f64 {
    let time = record
        .summary
        .as_ref()
        .and_then(|s| s["time_to_converge_s"].as_f64());
    match time {
        Some(time) if succeeded(record) => time,
        _ => 2.0 * duration_s,
    }
}

/// The `--vary` that writes `duration_s`, if any: the score charges a
/// failure twice one duration, so every case of a sweep must share it.
pub fn varied_duration(varies: &[Vary]) -> Option<&Vary> {
    varies
        .iter()
        .find(|v| v.written_keys().iter().any(|k| k == "duration_s"))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn record(summary: Option<serde_json::Value>) -> Record {
        Record {
            episode: crate::Episode {
                id: 0,
                case: 0,
                controller: "c00".into(),
                params: Default::default(),
                overrides: vec![],
            },
            error: summary.is_none().then(|| "refused".to_owned()),
            summary,
        }
    }

    #[test]
    fn only_a_declared_and_true_convergence_scores_its_time() {
        let run = |declared: bool, truly: bool| {
            record(Some(serde_json::json!({
                "converged": declared,
                "time_to_converge_s": if declared { Some(12.5) } else { None },
                "true_check": { "converged": truly },
            })))
        };
        assert_eq!(episode_score(&run(true, true), 60.0), 12.5);
        assert_eq!(episode_score(&run(true, false), 60.0), 120.0);
        assert_eq!(episode_score(&run(false, true), 60.0), 120.0);
        assert_eq!(episode_score(&record(None), 60.0), 120.0);
        assert!(succeeded(&run(true, true)) && !succeeded(&run(true, false)));
    }
}
