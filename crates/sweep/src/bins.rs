//! How a report groups runs and states a rate: bins of a varied parameter,
//! the parameter the angle plots use, and the Wilson interval of a rate.

use std::collections::BTreeMap;

/// z for a 95% two-sided interval.
pub(crate) const Z95: f64 = 1.959_963_984_540_054;

/// The Wilson score interval for `successes` of `n` at 95%: `(low, high)`.
/// `n = 0` gives `(0, 1)`: nothing is known.
pub fn wilson(successes: u64, n: u64) -> (f64, f64) {
    if n == 0 {
        return (0.0, 1.0);
    }
    let (n, p, z2) = (n as f64, successes as f64 / n as f64, Z95 * Z95);
    let centre = (p + z2 / (2.0 * n)) / (1.0 + z2 / n);
    let half = Z95 * (p * (1.0 - p) / n + z2 / (4.0 * n * n)).sqrt() / (1.0 + z2 / n);
    ((centre - half).max(0.0), (centre + half).min(1.0))
}

/// `successes` of `n` as a percentage with its Wilson interval, `digits`
/// decimals each: `67% [21, 94]`, the form every report table uses.
pub fn rate_with_interval(successes: u64, n: u64, digits: usize) -> String {
    let (low, high) = wilson(successes, n);
    format!(
        "{:.digits$}% [{:.digits$}, {:.digits$}]",
        100.0 * successes as f64 / n.max(1) as f64,
        100.0 * low,
        100.0 * high
    )
}

/// Bins of a parameter: its distinct values when there are at most
/// `max_bins`, else `max_bins` equal-width intervals over its range.
#[derive(Debug, Clone, PartialEq)]
pub struct Bins {
    edges: Vec<f64>,
    distinct: bool,
}

impl Bins {
    /// The bins of `values`; `None` when there is no finite value.
    pub fn of(values: &[f64], max_bins: usize) -> Option<Bins> {
        let mut distinct: Vec<f64> = values.iter().copied().filter(|v| v.is_finite()).collect();
        distinct.sort_by(f64::total_cmp);
        distinct.dedup();
        let (lo, hi) = (*distinct.first()?, *distinct.last()?);
        if distinct.len() <= max_bins {
            return Some(Bins {
                edges: distinct,
                distinct: true,
            });
        }
        let edges = (0..=max_bins)
            .map(|i| lo + (hi - lo) * i as f64 / max_bins as f64)
            .collect();
        Some(Bins {
            edges,
            distinct: false,
        })
    }

    /// How many bins.
    pub fn len(&self) -> usize {
        if self.distinct {
            self.edges.len()
        } else {
            self.edges.len() - 1
        }
    }

    /// Whether there is no bin.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The bin of `v`.
    pub fn index(&self, v: f64) -> Option<usize> {
        if !v.is_finite() {
            return None;
        }
        if self.distinct {
            return self.edges.iter().position(|&e| e == v);
        }
        let n = self.len();
        let (lo, hi) = (self.edges[0], self.edges[n]);
        let i = ((v - lo) / (hi - lo) * n as f64).floor() as isize;
        Some(i.clamp(0, n as isize - 1) as usize)
    }

    /// The bin's centre (its value for distinct bins).
    pub fn centre(&self, i: usize) -> f64 {
        if self.distinct {
            self.edges[i]
        } else {
            0.5 * (self.edges[i] + self.edges[i + 1])
        }
    }

    /// The bin as text.
    pub fn label(&self, i: usize) -> String {
        if self.distinct {
            format!("{}", self.edges[i])
        } else {
            format!("{:.3} - {:.3}", self.edges[i], self.edges[i + 1])
        }
    }
}

/// How many bins a parameter's tables and plots use at most.
pub const MAX_BINS: usize = 6;

/// The parameter the angle plots use: the mount angle when varied, else the
/// first numeric parameter.
pub fn angle_key(params: &BTreeMap<String, Vec<Option<f64>>>) -> Option<String> {
    if params.contains_key("mount.angle_deg") {
        return Some("mount.angle_deg".to_owned());
    }
    params.keys().next().cloned()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wilson_matches_the_textbook_values() {
        // 8 of 10: the Wilson 95% interval is [0.4902, 0.9433] (Newcombe 1998, method 3).
        let (low, high) = wilson(8, 10);
        assert!(
            (low - 0.4902).abs() < 1e-4 && (high - 0.9433).abs() < 1e-4,
            "{low} {high}"
        );
        // 0 of 10 still has a non-zero upper end.
        let (low, high) = wilson(0, 10);
        assert_eq!(low, 0.0);
        assert!((high - 0.2775).abs() < 1e-4, "{high}");
        assert_eq!(wilson(0, 0), (0.0, 1.0));
    }

    #[test]
    fn bins_use_distinct_values_or_equal_widths() {
        let few = Bins::of(&[0.5, 0.1, 0.5], 6).unwrap();
        assert_eq!(
            (few.len(), few.index(0.5), few.label(0)),
            (2, Some(1), "0.1".into())
        );
        let many: Vec<f64> = (0..=90).map(f64::from).collect();
        let bins = Bins::of(&many, 6).unwrap();
        assert_eq!(bins.len(), 6);
        assert_eq!(bins.index(0.0), Some(0));
        assert_eq!(bins.index(14.9), Some(0));
        assert_eq!(bins.index(15.0), Some(1));
        assert_eq!(bins.index(90.0), Some(5));
        assert_eq!(bins.centre(0), 7.5);
    }
}
