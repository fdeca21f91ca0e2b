//! `--tune KEY=LO..HI`: a key of the law and the range it is searched in, on
//! a log scale (a gain's effect is multiplicative: 0.1 to 0.2 matters as much
//! as 1 to 2).

use crate::TuneError;

/// A key and its range, `0 < low < high`.
#[derive(Debug, Clone, PartialEq)]
pub struct TuneRange {
    /// The dotted scenario key, e.g. `controller.k_v`.
    pub key: String,
    /// The least value searched.
    pub low: f64,
    /// The greatest value searched.
    pub high: f64,
}

impl TuneRange {
    /// Parses `KEY=LO..HI`.
    pub fn parse(text: &str) -> Result<TuneRange, TuneError> {
        let fail = |message: &str| TuneError::Tune {
            arg: text.to_owned(),
            message: message.to_owned(),
        };
        let (key, range) = text
            .split_once('=')
            .ok_or_else(|| fail("expected KEY=LO..HI, e.g. `controller.k_v=0.05..2`"))?;
        let (low, high) = range
            .split_once("..")
            .ok_or_else(|| fail("expected a range LO..HI, e.g. `0.05..2`"))?;
        let number = |s: &str| s.trim().parse::<f64>().ok().filter(|v| v.is_finite());
        let (Some(low), Some(high)) = (number(low), number(high)) else {
            return Err(fail("LO and HI must be finite numbers, e.g. `0.05..2`"));
        };
        if !(low > 0.0 && high > low) {
            return Err(fail(
                "a gain's range is searched on a log scale: allowed 0 < LO < HI",
            ));
        }
        Ok(TuneRange {
            key: key.trim().to_owned(),
            low,
            high,
        })
    }

    /// The value at `u` in [0, 1] of the log scale, to 4 significant digits
    /// (the value a candidate is run with and written as).
    pub fn at(&self, u: f64) -> f64 {
        let value = self.low * (self.high / self.low).powf(u);
        round_significant(value, 4).clamp(self.low, self.high)
    }
}

/// `value` rounded to `digits` significant digits.
fn round_significant(value: f64, digits: i32) -> f64 {
    if value == 0.0 || !value.is_finite() {
        return value;
    }
    let scale = 10f64.powi(digits - 1 - value.abs().log10().floor() as i32);
    (value * scale).round() / scale
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_range_parses_and_maps_the_unit_interval_on_a_log_scale() {
        let r = TuneRange::parse("controller.k_v=0.05..5").unwrap();
        assert_eq!(r.key, "controller.k_v");
        assert_eq!(r.at(0.0), 0.05);
        assert_eq!(r.at(1.0), 5.0);
        // The geometric mean is the middle: sqrt(0.05 * 5) = 0.5.
        assert_eq!(r.at(0.5), 0.5);
        assert_eq!(r.at(0.25), 0.1581);
    }

    #[test]
    fn malformed_ranges_say_what_is_allowed() {
        for (text, says) in [
            ("controller.k_v", "KEY=LO..HI"),
            ("controller.k_v=0.1", "LO..HI"),
            ("controller.k_v=a..2", "finite"),
            ("controller.k_v=0..2", "0 < LO < HI"),
            ("controller.k_v=2..1", "0 < LO < HI"),
            ("controller.k_v=0.1..inf", "finite"),
        ] {
            let error = TuneRange::parse(text).unwrap_err().to_string();
            assert!(error.contains(text) && error.contains(says), "{error}");
        }
    }
}
