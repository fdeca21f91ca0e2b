//! Two controllers of one sweep compared case by case: the rates of both
//! verdicts, the objective's successes by McNemar's test, and the objective's
//! score by its paired difference ([`crate::objective`]). `servo tune` judges
//! its tuned gains against the untuned ones with it, and `servo report --pair`
//! any two laws of a sweep.

use std::collections::BTreeMap;

use crate::objective::{episode_score, succeeded};
use crate::paired::{mcnemar_p, PairedDifference};
use crate::Record;

/// One controller on the cases of a [`Comparison`].
#[derive(Debug, Clone, PartialEq)]
pub struct Arm {
    /// The controller's label.
    pub label: String,
    /// Cases.
    pub runs: u64,
    /// Declared converged (the measured verdict).
    pub converged: u64,
    /// Truly converged (`true_check`).
    pub true_converged: u64,
    /// Declared converged, not truly.
    pub declared_but_wrong: u64,
    /// Declared and truly converged: the objective's successes.
    pub successes: u64,
    /// Times to converge of the successes, s.
    pub times_s: Vec<f64>,
    /// Mean score over the cases, s.
    pub mean_score_s: f64,
}

/// The `second` controller against the `first`, on the cases both ran.
#[derive(Debug, Clone, PartialEq)]
pub struct Comparison {
    /// The first controller.
    pub first: Arm,
    /// The second controller.
    pub second: Arm,
    /// Cases the first succeeded on and the second did not.
    pub only_first: u64,
    /// Cases the second succeeded on and the first did not.
    pub only_second: u64,
    /// McNemar's exact p-value of the successes.
    pub mcnemar_p: f64,
    /// The score, second minus first, paired by case, s.
    pub score_difference: PairedDifference,
}

impl Comparison {
    /// The controllers labelled `first` and `second` among `records`, on the
    /// cases that have a record of both; a failure scores `2 duration_s`.
    pub fn of(records: &[Record], first: &str, second: &str, duration_s: f64) -> Comparison {
        let mut by_case: BTreeMap<u64, [Option<&Record>; 2]> = BTreeMap::new();
        for r in records {
            let slot = if r.episode.controller == first {
                0
            } else if r.episode.controller == second {
                1
            } else {
                continue;
            };
            by_case.entry(r.episode.case).or_default()[slot] = Some(r);
        }
        let pairs: Vec<[&Record; 2]> = by_case
            .values()
            .filter_map(|[a, b]| Some([(*a)?, (*b)?]))
            .collect();
        let arm = |label: &str, slot: usize| {
            let mine: Vec<&Record> = pairs.iter().map(|p| p[slot]).collect();
            let count = |f: &dyn Fn(&Record) -> bool| mine.iter().filter(|r| f(r)).count() as u64;
            let flag = |r: &Record, key: &str| {
                r.summary
                    .as_ref()
                    .is_some_and(|s| s.pointer(key) == Some(&serde_json::Value::Bool(true)))
            };
            Arm {
                label: label.to_owned(),
                runs: mine.len() as u64,
                converged: count(&|r| flag(r, "/converged")),
                true_converged: count(&|r| flag(r, "/true_check/converged")),
                declared_but_wrong: count(&|r| flag(r, "/true_check/declared_but_wrong")),
                successes: count(&|r| succeeded(r)),
                times_s: mine
                    .iter()
                    .filter(|r| succeeded(r))
                    .filter_map(|r| r.summary.as_ref()?["time_to_converge_s"].as_f64())
                    .collect(),
                mean_score_s: mine
                    .iter()
                    .map(|r| episode_score(r, duration_s))
                    .sum::<f64>()
                    / mine.len().max(1) as f64,
            }
        };
        let only = |slot: usize| {
            pairs
                .iter()
                .filter(|p| succeeded(p[slot]) && !succeeded(p[1 - slot]))
                .count() as u64
        };
        let (only_first, only_second) = (only(0), only(1));
        let differences: Vec<f64> = pairs
            .iter()
            .map(|p| episode_score(p[1], duration_s) - episode_score(p[0], duration_s))
            .collect();
        Comparison {
            first: arm(first, 0),
            second: arm(second, 1),
            only_first,
            only_second,
            mcnemar_p: mcnemar_p(only_first, only_second),
            score_difference: PairedDifference::of(&differences).unwrap_or(PairedDifference {
                pairs: 0,
                mean: f64::NAN,
                low: f64::NAN,
                high: f64::NAN,
            }),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn record(case: u64, controller: &str, declared: bool, truly: bool, time: f64) -> Record {
        Record {
            episode: crate::Episode {
                id: case * 3 + u64::from(controller == "b"),
                case,
                controller: controller.into(),
                params: Default::default(),
                overrides: vec![],
            },
            summary: Some(serde_json::json!({
                "converged": declared,
                "time_to_converge_s": declared.then_some(time),
                "true_check": { "converged": truly, "declared_but_wrong": declared && !truly },
            })),
            error: None,
        }
    }

    /// Pairs are made by case, among the two labels only: a third
    /// controller's records and a case one side lacks are left out.
    #[test]
    fn a_comparison_pairs_the_two_controllers_case_by_case() {
        let records = vec![
            record(0, "a", true, true, 10.0),
            record(0, "b", true, true, 4.0),
            record(1, "a", true, false, 20.0),
            record(1, "b", true, true, 6.0),
            record(2, "a", false, false, 0.0),
            record(2, "b", false, true, 0.0),
            record(2, "c", true, true, 1.0),
            record(3, "a", true, true, 30.0),
        ];
        let c = Comparison::of(&records, "a", "b", 50.0);
        assert_eq!((c.first.runs, c.second.runs), (3, 3));
        assert_eq!((c.first.successes, c.second.successes), (1, 2));
        assert_eq!((c.first.true_converged, c.second.true_converged), (1, 3));
        assert_eq!(
            (c.first.declared_but_wrong, c.second.declared_but_wrong),
            (1, 0)
        );
        assert_eq!((c.only_first, c.only_second), (0, 1));
        assert_eq!(c.mcnemar_p, 1.0);
        // Scores a: 10, 100, 100; b: 4, 6, 100; differences -6, -94, 0.
        assert_eq!(c.score_difference.pairs, 3);
        assert!((c.score_difference.mean - (-100.0 / 3.0)).abs() < 1e-12);
        assert!((c.first.mean_score_s - 70.0).abs() < 1e-12);
        assert_eq!(c.second.times_s, vec![4.0, 6.0]);
    }
}
