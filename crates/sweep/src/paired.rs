//! Paired comparisons of two laws (or two gain sets) on the same cases: the
//! exact McNemar test for a rate, and a confidence interval of the mean
//! paired difference for a per-case number (a time, a score). Pairing removes
//! the cases' own spread from the comparison, so it resolves differences that
//! two independent intervals would not.

use crate::bins::Z95;

/// The exact two-sided McNemar test on the discordant pairs: `only_first`
/// cases where the first succeeded and the second did not, `only_second` the
/// reverse. Returns the p-value of "both succeed equally often": twice the
/// binomial(n, 1/2) tail at the smaller count, capped at 1.
pub fn mcnemar_p(only_first: u64, only_second: u64) -> f64 {
    let n = only_first + only_second;
    if n == 0 {
        return 1.0;
    }
    let k = only_first.min(only_second);
    // The tail sum of C(n, i) 2^-n for i <= k, in logarithms so that n in the
    // thousands neither overflows nor underflows before the sum.
    let ln_half_n = -(n as f64) * std::f64::consts::LN_2;
    let mut ln_choose = 0.0; // ln C(n, 0)
    let mut tail = 0.0;
    for i in 0..=k {
        if i > 0 {
            ln_choose += ((n - i + 1) as f64).ln() - (i as f64).ln();
        }
        tail += (ln_choose + ln_half_n).exp();
    }
    (2.0 * tail).min(1.0)
}

/// The mean of paired differences with its 95% interval (normal
/// approximation of the mean: a statement about the cases' population that
/// needs some 30 pairs or more to be trusted; the report says how many).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PairedDifference {
    /// Pairs.
    pub pairs: u64,
    /// Mean of `first - second`.
    pub mean: f64,
    /// Lower end of the 95% interval.
    pub low: f64,
    /// Upper end of the 95% interval.
    pub high: f64,
}

impl PairedDifference {
    /// The differences `first - second`, one a case; `None` without any.
    pub fn of(differences: &[f64]) -> Option<PairedDifference> {
        let n = differences.len();
        if n == 0 {
            return None;
        }
        let mean = differences.iter().sum::<f64>() / n as f64;
        let half = if n > 1 {
            let variance =
                differences.iter().map(|d| (d - mean).powi(2)).sum::<f64>() / (n - 1) as f64;
            Z95 * (variance / n as f64).sqrt()
        } else {
            f64::INFINITY
        };
        Some(PairedDifference {
            pairs: n as u64,
            mean,
            low: mean - half,
            high: mean + half,
        })
    }

    /// Whether the interval excludes zero.
    pub fn resolved(&self) -> bool {
        self.low > 0.0 || self.high < 0.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mcnemar_matches_the_binomial_tail_by_hand() {
        // 10 discordant pairs split 1 / 9: 2 (1 + 10) / 1024.
        assert!((mcnemar_p(1, 9) - 22.0 / 1024.0).abs() < 1e-15);
        assert!((mcnemar_p(9, 1) - 22.0 / 1024.0).abs() < 1e-15);
        // An even split is no evidence at all.
        assert_eq!(mcnemar_p(5, 5), 1.0);
        assert_eq!(mcnemar_p(0, 0), 1.0);
        // 0 / 20: 2 / 2^20.
        assert!((mcnemar_p(0, 20) - 2.0 / 1_048_576.0).abs() < 1e-18);
        // Thousands of pairs stay finite and in [0, 1].
        let p = mcnemar_p(1000, 1100);
        assert!(p > 0.0 && p < 0.05, "{p}");
    }

    #[test]
    fn the_paired_interval_is_the_mean_and_its_normal_95_percent_band() {
        let d = [1.0, 2.0, 3.0, 4.0];
        let diff = PairedDifference::of(&d).unwrap();
        // Mean 2.5, sample sd sqrt(5/3), half width 1.96 sd / 2.
        let half = 1.959_963_984_540_054 * (5.0f64 / 3.0).sqrt() / 2.0;
        assert_eq!(diff.pairs, 4);
        assert!((diff.mean - 2.5).abs() < 1e-15);
        assert!((diff.low - (2.5 - half)).abs() < 1e-12);
        assert!((diff.high - (2.5 + half)).abs() < 1e-12);
        assert!(diff.resolved());
        assert!(!PairedDifference::of(&[-1.0, 1.0]).unwrap().resolved());
        assert!(!PairedDifference::of(&[3.0]).unwrap().resolved());
        assert!(PairedDifference::of(&[]).is_none());
    }
}
