//! Small robust statistics shared by the crates: the median, the Rayleigh scale
//! of 2D residuals (the noise standard deviation from the median residual
//! length, a MAD-style estimate that a few outliers do not move), type-7
//! quantiles, and nearest-rank quantiles; and the quantiles of the normal and
//! chi-square distributions that confidence bounds need.
//!
//! Each function is the one arithmetic the crates used before they shared it,
//! operation for operation, so that moving a caller onto it changes no result
//! by a bit (the tests below hold the replaced copies as oracles).

/// The median of `|r|` for a 2D residual `r` with i.i.d. `N(0, sigma^2)`
/// coordinates, in units of `sigma`: `sqrt(2 ln 2)` (Rayleigh distribution).
pub const RAYLEIGH_MEDIAN: f64 = 1.177_410_022_515_474_7;

/// The median of a non-empty list: its middle order statistic, or the mean of
/// the two middle ones, `0.5 * (lower + upper)`, for an even length.
///
/// Reorders `values` (a selection, not a sort: no allocation, linear time).
/// The order is [`f64::total_cmp`]'s; for a list without NaN the result is
/// the sorted list's middle element (or the mean of its two middle elements),
/// bit for bit.
///
/// # Panics
///
/// When `values` is empty.
///
/// # Example
///
/// ```
/// use servo_geometry::statistics::median;
/// assert_eq!(median(&mut [3.0, 1.0, 2.0]), 2.0);
/// assert_eq!(median(&mut [4.0, 1.0, 3.0, 2.0]), 2.5);
/// ```
pub fn median(values: &mut [f64]) -> f64 {
    let (length, middle) = (values.len(), values.len() / 2);
    let (lower, upper, _) = values.select_nth_unstable_by(middle, f64::total_cmp);
    let upper = *upper;
    if length % 2 == 1 {
        upper
    } else {
        let lower = lower.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        0.5 * (lower + upper)
    }
}

/// The standard deviation `sigma` per coordinate of 2D residuals with i.i.d.
/// `N(0, sigma^2)` coordinates, from their lengths `|r_i|`: the median length
/// over [`RAYLEIGH_MEDIAN`]. Robust: it moves little while fewer than half the
/// residuals are outliers, where the root mean square follows the largest.
///
/// Reorders `lengths` (see [`median`]).
///
/// # Panics
///
/// When `lengths` is empty.
///
/// # Example
///
/// ```
/// use servo_geometry::statistics::{rayleigh_scale, RAYLEIGH_MEDIAN};
/// // One gross outlier among five residuals leaves the scale where the others put it.
/// let mut lengths = [0.9, 1.1, 1.0, 1.2, 50.0];
/// assert_eq!(rayleigh_scale(&mut lengths), 1.1 / RAYLEIGH_MEDIAN);
/// ```
pub fn rayleigh_scale(lengths: &mut [f64]) -> f64 {
    median(lengths) / RAYLEIGH_MEDIAN
}

/// The `p`-quantile of a non-empty ascending list by linear interpolation
/// between order statistics (type 7 of Hyndman and Fan, numpy's default):
/// with `x = p (n - 1)`, `s[floor x] + (s[ceil x] - s[floor x]) (x - floor x)`.
/// `p` is clamped into `[0, 1]`; `p = 0` is the first element, `p = 1` the last.
///
/// # Panics
///
/// When `sorted` is empty.
///
/// # Example
///
/// ```
/// use servo_geometry::statistics::sorted_quantile;
/// let sorted = [1.0, 2.0, 3.0, 4.0];
/// assert_eq!(sorted_quantile(&sorted, 0.5), 2.5);
/// assert_eq!(sorted_quantile(&sorted, 0.25), 1.75);
/// assert_eq!(sorted_quantile(&sorted, 1.0), 4.0);
/// ```
pub fn sorted_quantile(sorted: &[f64], p: f64) -> f64 {
    assert!(!sorted.is_empty(), "a quantile needs at least one value");
    let x = p.clamp(0.0, 1.0) * (sorted.len() - 1) as f64;
    let (lo, hi) = (x.floor() as usize, x.ceil() as usize);
    sorted[lo] + (sorted[hi] - sorted[lo]) * (x - lo as f64)
}

/// The `p`-quantile of a non-empty ascending list as the order statistic at
/// the position `p (n - 1)` rounded to the nearest (halves away from zero):
/// always an element of the list, no interpolation (type 7 rounded to its
/// nearer order statistic). `p` is clamped into `[0, 1]`.
///
/// # Panics
///
/// When `sorted` is empty.
///
/// # Example
///
/// ```
/// use servo_geometry::statistics::nearest_rank;
/// let sorted = [1.0, 2.0, 3.0, 4.0];
/// assert_eq!(nearest_rank(&sorted, 0.5), 3.0); // position 1.5
/// assert_eq!(nearest_rank(&sorted, 0.3), 2.0); // position 0.9
/// ```
pub fn nearest_rank(sorted: &[f64], p: f64) -> f64 {
    assert!(!sorted.is_empty(), "a quantile needs at least one value");
    sorted[(p.clamp(0.0, 1.0) * (sorted.len() - 1) as f64).round() as usize]
}

/// The `p`-quantile ([`sorted_quantile`], type 7) of the finite values of
/// `values`, in any order; `None` when none is finite.
///
/// # Example
///
/// ```
/// use servo_geometry::statistics::quantile;
/// assert_eq!(quantile(&[4.0, f64::NAN, 1.0, 3.0, 2.0], 0.5), Some(2.5));
/// assert_eq!(quantile(&[f64::INFINITY], 0.5), None);
/// ```
pub fn quantile(values: &[f64], p: f64) -> Option<f64> {
    let mut sorted: Vec<f64> = values.iter().copied().filter(|v| v.is_finite()).collect();
    if sorted.is_empty() {
        return None;
    }
    sorted.sort_by(f64::total_cmp);
    Some(sorted_quantile(&sorted, p))
}

/// The standard normal quantile: the `z` with `P(Z <= z) = p`, for `p` in
/// (0, 1), by Acklam's rational approximation (relative error below 1.2e-9,
/// far finer than a confidence bound needs); NaN outside.
pub fn normal_quantile(p: f64) -> f64 {
    const A: [f64; 6] = [
        -3.969_683_028_665_376e1,
        2.209_460_984_245_205e2,
        -2.759_285_104_469_687e2,
        1.383_577_518_672_69e2,
        -3.066_479_806_614_716e1,
        2.506_628_277_459_239,
    ];
    const B: [f64; 5] = [
        -5.447_609_879_822_406e1,
        1.615_858_368_580_409e2,
        -1.556_989_798_598_866e2,
        6.680_131_188_771_972e1,
        -1.328_068_155_288_572e1,
    ];
    const C: [f64; 6] = [
        -7.784_894_002_430_293e-3,
        -3.223_964_580_411_365e-1,
        -2.400_758_277_161_838,
        -2.549_732_539_343_734,
        4.374_664_141_464_968,
        2.938_163_982_698_783,
    ];
    const D: [f64; 4] = [
        7.784_695_709_041_462e-3,
        3.224_671_290_700_398e-1,
        2.445_134_137_142_996,
        3.754_408_661_907_416,
    ];
    const LOW: f64 = 0.024_25;
    let tail = |q: f64| {
        (((((C[0] * q + C[1]) * q + C[2]) * q + C[3]) * q + C[4]) * q + C[5])
            / ((((D[0] * q + D[1]) * q + D[2]) * q + D[3]) * q + 1.0)
    };
    if !(p > 0.0 && p < 1.0) {
        return f64::NAN;
    }
    if p < LOW {
        tail((-2.0 * p.ln()).sqrt())
    } else if p > 1.0 - LOW {
        -tail((-2.0 * (1.0 - p).ln()).sqrt())
    } else {
        let q = p - 0.5;
        let r = q * q;
        (((((A[0] * r + A[1]) * r + A[2]) * r + A[3]) * r + A[4]) * r + A[5]) * q
            / (((((B[0] * r + B[1]) * r + B[2]) * r + B[3]) * r + B[4]) * r + 1.0)
    }
}

/// The chi-square quantile with `dof` degrees of freedom at `p`, by the
/// Wilson-Hilferty cube-root approximation: within 2% of the exact value at
/// 3 degrees of freedom and 0.2% from 30 on, for p in [0.9, 0.9999] (the
/// tests hold it to tabled values).
pub fn chi_square_quantile(dof: f64, p: f64) -> f64 {
    let h = 2.0 / (9.0 * dof);
    dof * (1.0 - h + normal_quantile(p) * h.sqrt()).powi(3)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::ops::Range;

    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;
    use rand_distr::{Distribution, Normal};

    // The copies these functions replace, verbatim but for their names: the
    // oracles of the bit-identity properties below.

    /// `servo-sim` `simulation/teach.rs` (7c36174), `robust_mean`'s median.
    /// (There a closure on `&mut Vec<f64>`; the same operations on a slice.)
    fn teach_median(values: &mut [f64]) -> f64 {
        values.sort_by(f64::total_cmp);
        let n = values.len();
        if n % 2 == 1 {
            values[n / 2]
        } else {
            0.5 * (values[n / 2 - 1] + values[n / 2])
        }
    }

    /// `servo-sim` `simulation/teach.rs` (7c36174), `robust_mean`'s scale.
    fn teach_scale(lengths: &mut [f64]) -> f64 {
        teach_median(lengths) / (2.0 * std::f64::consts::LN_2).sqrt()
    }

    /// `servo-sim` `bench.rs` (7c36174), `Figure::of`'s quantile of the sorted samples.
    fn figure_quantile(samples: &[f64], p: f64) -> f64 {
        let x = p * (samples.len() - 1) as f64;
        let (lo, hi) = (x.floor() as usize, x.ceil() as usize);
        samples[lo] + (samples[hi] - samples[lo]) * (x - lo as f64)
    }

    /// `servo-sweep` `report.rs` (7c36174), `percentile`.
    fn sweep_percentile(values: &[f64], q: f64) -> Option<f64> {
        let mut sorted: Vec<f64> = values.iter().copied().filter(|v| v.is_finite()).collect();
        if sorted.is_empty() {
            return None;
        }
        sorted.sort_by(f64::total_cmp);
        let position = q.clamp(0.0, 1.0) * (sorted.len() - 1) as f64;
        let (below, frac) = (position.floor() as usize, position.fract());
        let above = (below + 1).min(sorted.len() - 1);
        Some(sorted[below] + frac * (sorted[above] - sorted[below]))
    }

    /// `servo-vision`'s `examples/accuracy_table.rs` (7c36174), `percentile`
    /// (its twins: `detection_accuracy.rs`' `summary`, `tests/properties/branches.rs`).
    fn accuracy_percentile(values: &mut [f64], q: f64) -> f64 {
        values.sort_by(f64::total_cmp);
        let rank = ((values.len() - 1) as f64 * q).round() as usize;
        values[rank]
    }

    /// Random cases per property below.
    const CASES: usize = 2000;

    /// The properties' inputs from a seeded stream, so that a failure repeats;
    /// each assertion prints its case. (Not proptest: its `std` feature turns
    /// on getrandom features the binary does not use, which would compile
    /// arrow, parquet and rerun a second time for the tests.)
    struct Draw(ChaCha8Rng);

    impl Draw {
        fn new(seed: u64) -> Draw {
            Draw(ChaCha8Rng::seed_from_u64(seed))
        }

        /// Any f64 but NaN, with the values where copies may part weighted up:
        /// signed zeros, infinities, sums that overflow, subnormals, repeats.
        fn value(&mut self) -> f64 {
            const SPECIAL: [f64; 9] = [
                0.0,
                -0.0,
                1.5,
                f64::INFINITY,
                f64::NEG_INFINITY,
                f64::MAX,
                -1.7e308,
                5e-324,
                -f64::MIN_POSITIVE,
            ];
            // Weights: 3 any bit pattern, 2 a moderate range, 1 each special.
            match self.0.random_range(0..5 + SPECIAL.len()) {
                0..=2 => loop {
                    let v = f64::from_bits(self.0.random::<u64>());
                    if !v.is_nan() {
                        break v;
                    }
                },
                3 | 4 => self.0.random_range(-1e3..1e3),
                k => SPECIAL[k - 5],
            }
        }

        /// Any f64, NaN of either sign included.
        fn any_value(&mut self) -> f64 {
            match self.0.random_range(0..5) {
                0..=2 => self.value(),
                3 => f64::NAN,
                _ => -f64::NAN,
            }
        }

        /// Any f64 whose difference with any other finite one stays finite
        /// (below 1e300 in size), or not finite at all.
        fn spread_value(&mut self) -> f64 {
            loop {
                let v = self.any_value();
                if !v.is_finite() || v.abs() < 1e300 {
                    break v;
                }
            }
        }

        /// A finite value of moderate size.
        fn moderate(&mut self) -> f64 {
            self.0.random_range(-1e6..1e6)
        }

        /// Sample quantile levels: the two ends, the quartiles, anything in [0, 1].
        fn level(&mut self) -> f64 {
            match self.0.random_range(0..6) {
                k @ 0..=4 => [0.0, 0.25, 0.5, 0.75, 1.0][k],
                _ => self.0.random_range(0.0..=1.0),
            }
        }

        /// A level, or anything in [-2, 3) (outside [0, 1] is clamped).
        fn any_level(&mut self) -> f64 {
            if self.0.random() {
                self.level()
            } else {
                self.0.random_range(-2.0..3.0)
            }
        }

        /// A list of `lengths.start..lengths.end` values drawn by `value`.
        fn list(
            &mut self,
            lengths: Range<usize>,
            mut value: impl FnMut(&mut Draw) -> f64,
        ) -> Vec<f64> {
            let n = self.0.random_range(lengths);
            (0..n).map(|_| value(self)).collect()
        }
    }

    fn bits(values: &[f64]) -> Vec<u64> {
        values.iter().map(|v| v.to_bits()).collect()
    }

    #[test]
    fn the_median_is_the_sorted_copys_bit_for_bit_without_nan() {
        let mut draw = Draw::new(1);
        for _ in 0..CASES {
            let values = draw.list(1..40, Draw::value);
            let expected = teach_median(&mut values.clone());
            let mut reordered = values.clone();
            assert_eq!(
                median(&mut reordered).to_bits(),
                expected.to_bits(),
                "{values:?}"
            );
            // And a reordering is all it does.
            let mut sorted = values.clone();
            sorted.sort_by(f64::total_cmp);
            reordered.sort_by(f64::total_cmp);
            assert_eq!(bits(&sorted), bits(&reordered), "{values:?}");
        }
    }

    #[test]
    fn the_median_does_not_depend_on_the_order() {
        use rand::seq::SliceRandom;
        let mut draw = Draw::new(2);
        for _ in 0..CASES {
            let values = draw.list(1..40, Draw::value);
            let mut shuffled = values.clone();
            shuffled.shuffle(&mut draw.0);
            assert_eq!(
                median(&mut values.clone()).to_bits(),
                median(&mut shuffled).to_bits(),
                "{values:?}"
            );
        }
    }

    #[test]
    fn the_median_splits_the_finite_list_in_halves() {
        let mut draw = Draw::new(3);
        for _ in 0..CASES {
            let values = draw.list(1..40, Draw::moderate);
            let m = median(&mut values.clone());
            let below = values.iter().filter(|&&v| v <= m).count();
            let above = values.iter().filter(|&&v| v >= m).count();
            assert!(
                2 * below >= values.len() && 2 * above >= values.len(),
                "{values:?}"
            );
        }
    }

    #[test]
    fn the_rayleigh_scale_is_the_teach_copys_bit_for_bit() {
        let mut draw = Draw::new(4);
        for _ in 0..CASES {
            let lengths = draw.list(1..40, Draw::value);
            let expected = teach_scale(&mut lengths.clone());
            assert_eq!(
                rayleigh_scale(&mut lengths.clone()).to_bits(),
                expected.to_bits(),
                "{lengths:?}"
            );
        }
    }

    #[test]
    fn the_sorted_quantile_is_the_bench_figures_bit_for_bit() {
        let mut draw = Draw::new(5);
        for _ in 0..CASES {
            let mut values = draw.list(1..40, Draw::any_value);
            let p = draw.level();
            values.sort_by(f64::total_cmp);
            assert_eq!(
                sorted_quantile(&values, p).to_bits(),
                figure_quantile(&values, p).to_bits(),
                "{values:?} at {p}"
            );
        }
    }

    /// (Where two neighbouring finite values differ by more than `f64::MAX`,
    /// the copy gave NaN at an order statistic: see the test below.)
    #[test]
    fn the_quantile_is_the_sweep_percentiles_bit_for_bit() {
        let mut draw = Draw::new(6);
        for _ in 0..CASES {
            let values = draw.list(0..40, Draw::spread_value);
            let q = draw.any_level();
            assert_eq!(
                quantile(&values, q).map(f64::to_bits),
                sweep_percentile(&values, q).map(f64::to_bits),
                "{values:?} at {q}"
            );
        }
    }

    #[test]
    fn the_nearest_rank_is_the_accuracy_tables_bit_for_bit() {
        let mut draw = Draw::new(7);
        for _ in 0..CASES {
            let mut values = draw.list(1..40, Draw::any_value);
            let p = draw.level();
            let expected = accuracy_percentile(&mut values.clone(), p);
            values.sort_by(f64::total_cmp);
            let found = nearest_rank(&values, p);
            assert_eq!(found.to_bits(), expected.to_bits(), "{values:?} at {p}");
            assert!(
                bits(&values).contains(&found.to_bits()),
                "{values:?} at {p}"
            );
        }
    }

    #[test]
    fn quantiles_rise_with_the_level_from_the_minimum_to_the_maximum() {
        let mut draw = Draw::new(8);
        for _ in 0..CASES {
            let values = draw.list(1..40, Draw::moderate);
            let (a, b): (f64, f64) = (
                draw.0.random_range(0.0..=1.0),
                draw.0.random_range(0.0..=1.0),
            );
            let (low, high) = (a.min(b), a.max(b));
            let q = |p| quantile(&values, p).expect("finite values");
            let min = values.iter().copied().fold(f64::INFINITY, f64::min);
            let max = values.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            let case = format!("{values:?} at {low} and {high}");
            assert!(q(low) <= q(high), "{case}");
            assert_eq!(q(0.0), min, "{case}");
            assert_eq!(q(1.0), max, "{case}");
            assert!(min <= q(low) && q(high) <= max, "{case}");
            let mut sorted = values.clone();
            sorted.sort_by(f64::total_cmp);
            assert!(
                nearest_rank(&sorted, low) <= nearest_rank(&sorted, high),
                "{case}"
            );
            assert_eq!(nearest_rank(&sorted, 0.0), min, "{case}");
            assert_eq!(nearest_rank(&sorted, 1.0), max, "{case}");
        }
    }

    #[test]
    fn the_rayleigh_median_is_sqrt_2_ln_2_to_the_bit() {
        assert_eq!(
            RAYLEIGH_MEDIAN.to_bits(),
            (2.0 * std::f64::consts::LN_2).sqrt().to_bits()
        );
    }

    #[test]
    fn median_of_odd_and_even_lists() {
        assert_eq!(median(&mut [3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median(&mut [4.0, 1.0, 3.0, 2.0]), 2.5);
        assert_eq!(median(&mut [7.0]), 7.0);
    }

    #[test]
    fn the_rayleigh_scale_of_gaussian_residuals_is_their_sigma() {
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        let sigma = 0.7;
        let normal = Normal::new(0.0, sigma).unwrap();
        let mut lengths: Vec<f64> = (0..20_000)
            .map(|_| f64::hypot(normal.sample(&mut rng), normal.sample(&mut rng)))
            .collect();
        // The median of n Rayleigh draws has a relative standard error of
        // about 0.85 / sqrt(n) = 0.6% here.
        let clean = rayleigh_scale(&mut lengths.clone());
        assert!((clean / sigma - 1.0).abs() < 0.02, "{clean}");
        // A tenth of the residuals replaced by gross outliers moves it by about
        // 8% (to the clean residuals' 56th percentile), where the root mean
        // square grows 300-fold.
        for l in lengths.iter_mut().step_by(10) {
            *l = 1e3;
        }
        let contaminated = rayleigh_scale(&mut lengths);
        assert!(contaminated / sigma < 1.2, "{contaminated}");
    }

    #[test]
    fn a_quantile_at_an_order_statistic_is_that_statistic_whatever_its_neighbour() {
        // The sweep's copy took `s[k] + 0 * (s[k + 1] - s[k])` there: NaN when
        // the difference overflows; the bench's, `s[k] + (s[k] - s[k]) * 0`.
        let sorted = [-1e308, 1e308];
        assert_eq!(sorted_quantile(&sorted, 0.0), -1e308);
        assert!(sweep_percentile(&sorted, 0.0).unwrap().is_nan());
        assert_eq!(sorted_quantile(&sorted, 0.0), figure_quantile(&sorted, 0.0));
    }

    #[test]
    fn quantiles_interpolate_between_order_statistics() {
        let v = [4.0, 1.0, 3.0, 2.0];
        assert_eq!(quantile(&v, 0.5), Some(2.5));
        assert_eq!(quantile(&v, 0.0), Some(1.0));
        assert_eq!(quantile(&v, 1.0), Some(4.0));
        assert!((quantile(&v, 0.9).unwrap() - 3.7).abs() < 1e-12);
        assert_eq!(quantile(&v, -1.0), Some(1.0));
        assert_eq!(quantile(&[], 0.5), None);
        assert_eq!(quantile(&[f64::NAN, f64::NEG_INFINITY], 0.5), None);
        assert_eq!(sorted_quantile(&[5.0], 0.3), 5.0);
    }

    #[test]
    fn normal_and_chi_square_quantiles_match_tabled_values() {
        for (p, z) in [
            (0.5, 0.0),
            (0.95, 1.644_853_626_951_472_2),
            (0.99, 2.326_347_874_040_841),
            (0.999, 3.090_232_306_167_813_5),
            (0.01, -2.326_347_874_040_841),
            (1e-6, -4.753_424_308_822_899),
        ] {
            let got = normal_quantile(p);
            assert!(
                (got - z).abs() <= 1.2e-9 * z.abs().max(1.0),
                "z({p}) = {got}, not {z}"
            );
        }
        assert!(normal_quantile(0.0).is_nan() && normal_quantile(1.0).is_nan());
        // Tabled chi-square quantiles (Abramowitz and Stegun, table 26.8).
        for (dof, p, x, tolerance) in [
            (3.0, 0.95, 7.814_73, 0.02),
            (3.0, 0.999, 16.266_2, 0.02),
            (6.0, 0.999, 22.457_7, 0.01),
            (30.0, 0.999, 59.703_1, 0.002),
            (100.0, 0.999, 149.449, 0.002),
        ] {
            let got = chi_square_quantile(dof, p);
            assert!(
                ((got - x) / x).abs() < tolerance,
                "chi2_{dof}({p}) = {got}, not {x}"
            );
        }
    }
}
