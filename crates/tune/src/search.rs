//! The search: successive halving (Jamieson and Talwalkar, 2016) over a
//! Latin hypercube of candidates, every candidate of a rung scored on the
//! same cases.
//!
//! Rung 0 scores all `n` candidates on the first `c` training cases; each
//! later rung keeps the better half (ties to the lower index) and doubles the
//! cases, so the survivors of rung `r` are scored on the first `c 2^r` cases
//! (the earlier cases' episodes are reused, not run again). The last rung
//! holds two candidates; the better one wins. `c` is the largest that keeps
//! the episodes within the budget.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::TuneError;

/// One rung: how many candidates it scores and on how many cases.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Rung {
    /// Candidates scored.
    pub candidates: usize,
    /// Cases each is scored on (the first ones of the training set).
    pub cases: u64,
}

/// The rungs of a search of `candidates` within `budget` episodes.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Schedule {
    /// In order; the last holds two candidates.
    pub rungs: Vec<Rung>,
}

impl Schedule {
    /// The schedule with the most cases per rung that `budget` episodes allow.
    pub fn new(candidates: usize, budget: u64) -> Result<Schedule, TuneError> {
        if candidates < 2 {
            return Err(TuneError::Search(format!(
                "--candidates {candidates}: successive halving needs at least 2"
            )));
        }
        let shape = Self::with_first_cases(candidates, 1);
        let per_case = shape.episodes();
        let first_cases = budget / per_case;
        if first_cases == 0 {
            return Err(TuneError::Search(format!(
                "--budget {budget} is too small for {candidates} candidates: one case a \
                 candidate in the first rung already takes {per_case} episodes; allowed: \
                 --budget >= {per_case}, or fewer --candidates"
            )));
        }
        Ok(Self::with_first_cases(candidates, first_cases))
    }

    fn with_first_cases(candidates: usize, first_cases: u64) -> Schedule {
        let mut rungs = vec![Rung {
            candidates,
            cases: first_cases,
        }];
        while let Some(&last) = rungs.last().filter(|r| r.candidates > 2) {
            rungs.push(Rung {
                candidates: last.candidates.div_ceil(2).max(2),
                cases: last.cases * 2,
            });
        }
        Schedule { rungs }
    }

    /// The episodes the search runs: each rung's candidates on the cases
    /// the rung before did not score them on.
    pub fn episodes(&self) -> u64 {
        let mut previous_cases = 0;
        self.rungs
            .iter()
            .map(|r| {
                let fresh = r.candidates as u64 * (r.cases - previous_cases);
                previous_cases = r.cases;
                fresh
            })
            .sum()
    }

    /// The training cases the last rung scores on (all the search uses).
    pub fn cases(&self) -> u64 {
        self.rungs.last().map_or(0, |r| r.cases)
    }
}

/// `count` points of the unit cube `[0, 1)^dims`, one in each of `count`
/// equal slices of every axis (a Latin hypercube), from ChaCha8 seeded with
/// `seed` alone.
pub fn latin_hypercube(count: usize, dims: usize, seed: u64) -> Vec<Vec<f64>> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut points = vec![vec![0.0; dims]; count];
    for axis in 0..dims {
        let mut slices: Vec<usize> = (0..count).collect();
        // Fisher-Yates, drawn here so that the stream does not depend on a
        // library's shuffle.
        for i in (1..count).rev() {
            slices.swap(i, rng.random_range(0..=i));
        }
        for (point, slice) in points.iter_mut().zip(slices) {
            point[axis] = (slice as f64 + rng.random::<f64>()) / count as f64;
        }
    }
    points
}

/// The `keep` best of `(candidate, score)`: lower scores first, ties to the
/// lower candidate index, so the choice depends on the scores alone.
pub fn best(scores: &[(usize, f64)], keep: usize) -> Vec<usize> {
    let mut order: Vec<(usize, f64)> = scores.to_vec();
    order.sort_by(|a, b| a.1.total_cmp(&b.1).then(a.0.cmp(&b.0)));
    order.into_iter().take(keep).map(|(i, _)| i).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_schedule_halves_the_candidates_doubles_the_cases_and_fits_the_budget() {
        let s = Schedule::new(16, 2000).unwrap();
        let shape: Vec<(usize, u64)> = s.rungs.iter().map(|r| (r.candidates, r.cases)).collect();
        // 16 x 50 + 8 x 50 + 4 x 100 + 2 x 200 = 2000 episodes.
        assert_eq!(shape, [(16, 50), (8, 100), (4, 200), (2, 400)]);
        assert_eq!(s.episodes(), 2000);
        assert_eq!(s.cases(), 400);
        // An odd count keeps the larger half; the last rung holds two.
        let s = Schedule::new(5, 100).unwrap();
        let shape: Vec<(usize, u64)> = s.rungs.iter().map(|r| (r.candidates, r.cases)).collect();
        assert_eq!(shape, [(5, 8), (3, 16), (2, 32)]);
        assert!(s.episodes() <= 100);
        assert!(Schedule::new(5, 17).unwrap().episodes() <= 17);
        let error = Schedule::new(16, 39).unwrap_err().to_string();
        assert!(error.contains("--budget >= 40"), "{error}");
        assert!(Schedule::new(1, 100).is_err());
    }

    #[test]
    fn a_latin_hypercube_fills_every_slice_of_every_axis_once() {
        let points = latin_hypercube(20, 3, 7);
        for axis in 0..3 {
            let mut slices: Vec<usize> = points
                .iter()
                .map(|p| (p[axis] * 20.0).floor() as usize)
                .collect();
            slices.sort_unstable();
            assert_eq!(slices, (0..20).collect::<Vec<_>>());
        }
        assert_eq!(points, latin_hypercube(20, 3, 7));
        assert_ne!(points, latin_hypercube(20, 3, 8));
    }

    #[test]
    fn the_best_are_the_lowest_scores_with_ties_to_the_lower_index() {
        let scores = [(0, 3.0), (1, 1.0), (2, 3.0), (3, 0.5), (4, 1.0)];
        assert_eq!(best(&scores, 3), [3, 1, 4]);
        assert_eq!(best(&scores, 4), [3, 1, 4, 0]);
    }
}
