//! `--vary KEY=DIST` and `--controller` settings: the distributions a sweep
//! draws from, and ties of one key to another.
//!
//! ```text
//! VARY  := KEY '=' DIST
//! DIST  := uniform(a, b)          a uniform number in [a, b]
//!        | normal(mu, sigma)      a Gaussian number
//!        | choice(v1, v2, ...)    one of the TOML values, each equally likely
//!        | range(a, b, step)      one of a, a + step, ... <= b, each equally likely
//!        | rotation(lo, hi)       KEY is a pose table (`mount`, `initial.camera`):
//!                                 KEY.axis uniform on the sphere, KEY.angle_deg uniform in [lo, hi]
//!        | TIE
//! TIE   := ref(KEY) ['*' k] [('+' | '-') c]    another key's value of the same episode, k * v + c
//! KEY   := a dotted scenario key, e.g. `camera.noise_px`
//! ```

use rand::Rng;
use rand_distr::{Distribution, Normal, UnitSphere};

use crate::SweepError;

/// A value given to a key: a TOML literal, or a tie to another key's value.
#[derive(Debug, Clone, PartialEq)]
pub enum Expr {
    /// A TOML value, as `--set` takes it.
    Literal(toml::Value),
    /// `ref(key) * scale + offset`.
    Ref {
        /// The key whose value (a number) of the same episode is taken.
        key: String,
        /// Multiplies it.
        scale: f64,
        /// Then added.
        offset: f64,
    },
}

/// One `--vary` distribution.
#[derive(Debug, Clone, PartialEq)]
pub enum Dist {
    /// Uniform in `[a, b]`.
    Uniform(f64, f64),
    /// Gaussian with mean and standard deviation.
    Normal(f64, f64),
    /// One of these values, each equally likely.
    Choice(Vec<toml::Value>),
    /// One of `a, a + step, ... <= b`, each equally likely.
    Range(f64, f64, f64),
    /// A rotation about a uniformly random axis by a uniform angle in `[lo, hi]` degrees.
    Rotation(f64, f64),
    /// A tie to another key.
    Tie(Expr),
}

/// One `--vary KEY=DIST`.
#[derive(Debug, Clone, PartialEq)]
pub struct Vary {
    /// The dotted key (a pose table for `rotation`).
    pub key: String,
    /// What it is drawn from.
    pub dist: Dist,
    /// The argument as given (for the manifest and messages).
    pub text: String,
}

/// The syntax, quoted by every parse error.
pub const VARY_SYNTAX: &str = "expected KEY=DIST with DIST one of uniform(a,b), normal(mu,sigma), choice(v1,v2,...), range(a,b,step), rotation(lo_deg,hi_deg) (KEY a pose table such as `mount`), ref(OTHER.KEY)[*k][+c|-c]";

impl Vary {
    /// Parses `KEY=DIST`.
    pub fn parse(text: &str) -> Result<Vary, SweepError> {
        let fail = |message: String| SweepError::Vary {
            arg: text.to_owned(),
            message,
        };
        let (key, dist) = text
            .split_once('=')
            .ok_or_else(|| fail(VARY_SYNTAX.to_owned()))?;
        let key = key.trim();
        check_key(key).map_err(fail)?;
        let dist = parse_dist(dist.trim()).map_err(fail)?;
        if let Dist::Rotation(lo, hi) = dist {
            if !(0.0..=180.0).contains(&lo) || !(lo..=180.0).contains(&hi) {
                return Err(fail(format!(
                    "rotation({lo}, {hi}): allowed 0 <= lo <= hi <= 180 (degrees)"
                )));
            }
        }
        Ok(Vary {
            key: key.to_owned(),
            dist,
            text: text.to_owned(),
        })
    }

    /// The keys this distribution writes.
    pub fn written_keys(&self) -> Vec<String> {
        match self.dist {
            Dist::Rotation(..) => vec![
                format!("{}.axis", self.key),
                format!("{}.angle_deg", self.key),
            ],
            _ => vec![self.key.clone()],
        }
    }

    /// Draws this distribution's values (not for ties, which [`Expr::eval`] resolves).
    pub(crate) fn draw(&self, rng: &mut impl Rng) -> Vec<(String, toml::Value)> {
        let one = |value| vec![(self.key.clone(), value)];
        match &self.dist {
            Dist::Uniform(a, b) => one(toml::Value::Float(a + (b - a) * rng.random::<f64>())),
            Dist::Normal(mu, sigma) => one(toml::Value::Float(
                Normal::new(*mu, *sigma)
                    .expect("checked when parsed")
                    .sample(rng),
            )),
            Dist::Choice(values) => one(values[rng.random_range(0..values.len())].clone()),
            Dist::Range(a, b, step) => {
                let count = range_count(*a, *b, *step);
                one(toml::Value::Float(
                    a + step * rng.random_range(0..count) as f64,
                ))
            }
            Dist::Rotation(lo, hi) => {
                let axis: [f64; 3] = UnitSphere.sample(rng);
                let angle = lo + (hi - lo) * rng.random::<f64>();
                vec![
                    (
                        format!("{}.axis", self.key),
                        toml::Value::Array(axis.iter().map(|&c| toml::Value::Float(c)).collect()),
                    ),
                    (format!("{}.angle_deg", self.key), toml::Value::Float(angle)),
                ]
            }
            Dist::Tie(_) => Vec::new(),
        }
    }
}

fn range_count(a: f64, b: f64, step: f64) -> u64 {
    // A tolerance so that range(0, 1, 0.1) holds 1.0.
    ((b - a) / step + 1e-9).floor() as u64 + 1
}

/// Dotted keys: letters, digits and `_` separated by `.`.
pub(crate) fn check_key(key: &str) -> Result<(), String> {
    let ok = !key.is_empty()
        && key.split('.').all(|part| {
            !part.is_empty() && part.chars().all(|c| c.is_ascii_alphanumeric() || c == '_')
        });
    if ok {
        Ok(())
    } else {
        Err(format!(
            "`{key}` is not a dotted key (letters, digits and `_` separated by `.`)"
        ))
    }
}

fn parse_dist(text: &str) -> Result<Dist, String> {
    if text.starts_with("ref(") {
        return parse_ref(text).map(Dist::Tie);
    }
    let (name, args) = call(text).ok_or_else(|| VARY_SYNTAX.to_owned())?;
    let numbers = |count: usize| -> Result<Vec<f64>, String> {
        if args.len() != count {
            return Err(format!(
                "{name}(...) takes {count} numbers, got {}: `{text}`",
                args.len()
            ));
        }
        args.iter()
            .map(|a| {
                a.trim()
                    .parse::<f64>()
                    .ok()
                    .filter(|v| v.is_finite())
                    .ok_or_else(|| format!("`{}` in `{text}` is not a finite number", a.trim()))
            })
            .collect()
    };
    match name {
        "uniform" => {
            let v = numbers(2)?;
            if v[0] > v[1] {
                return Err(format!("uniform({}, {}): allowed a <= b", v[0], v[1]));
            }
            Ok(Dist::Uniform(v[0], v[1]))
        }
        "normal" => {
            let v = numbers(2)?;
            if v[1] < 0.0 {
                return Err(format!("normal({}, {}): allowed sigma >= 0", v[0], v[1]));
            }
            Ok(Dist::Normal(v[0], v[1]))
        }
        "range" => {
            let v = numbers(3)?;
            if v[2] <= 0.0 || v[0] > v[1] {
                return Err(format!(
                    "range({}, {}, {}): allowed a <= b and step > 0",
                    v[0], v[1], v[2]
                ));
            }
            Ok(Dist::Range(v[0], v[1], v[2]))
        }
        "rotation" => {
            let v = numbers(2)?;
            Ok(Dist::Rotation(v[0], v[1]))
        }
        "choice" => {
            if args.is_empty() || args.iter().any(|a| a.trim().is_empty()) {
                return Err(format!("choice(...) needs one or more values: `{text}`"));
            }
            args.iter()
                .map(|a| literal(a.trim()))
                .collect::<Result<_, _>>()
                .map(Dist::Choice)
        }
        other => Err(format!("`{other}` is not a distribution; {VARY_SYNTAX}")),
    }
}

/// `name(arg, arg, ...)` with the arguments split at top-level commas.
fn call(text: &str) -> Option<(&str, Vec<&str>)> {
    let open = text.find('(')?;
    let inner = text[open + 1..].strip_suffix(')')?;
    let name = text[..open].trim();
    if name.is_empty() {
        return None;
    }
    let args = if inner.trim().is_empty() {
        Vec::new()
    } else {
        split_top_level(inner, ',')
    };
    Some((name, args))
}

/// Splits at `sep` outside brackets, parentheses and quotes.
pub(crate) fn split_top_level(text: &str, sep: char) -> Vec<&str> {
    let mut parts = Vec::new();
    let (mut depth, mut quote, mut start) = (0i32, None, 0);
    for (i, c) in text.char_indices() {
        match (quote, c) {
            (Some(q), c) if c == q => quote = None,
            (Some(_), _) => {}
            (None, '"' | '\'') => quote = Some(c),
            (None, '(' | '[' | '{') => depth += 1,
            (None, ')' | ']' | '}') => depth -= 1,
            (None, c) if c == sep && depth == 0 => {
                parts.push(&text[start..i]);
                start = i + c.len_utf8();
            }
            _ => {}
        }
    }
    parts.push(&text[start..]);
    parts
}

/// A TOML literal, as `--set` takes it.
pub(crate) fn literal(text: &str) -> Result<toml::Value, String> {
    let table: toml::Table = toml::from_str(&format!("value = {text}")).map_err(|_| {
        format!("`{text}` is not a TOML value (strings need quotes, e.g. \"robust\")")
    })?;
    Ok(table["value"].clone())
}

/// `ref(KEY) [* k] [+ c | - c]`.
pub(crate) fn parse_ref(text: &str) -> Result<Expr, String> {
    let syntax = || format!("`{text}`: expected ref(OTHER.KEY), then optionally *k, then +c or -c");
    let rest = text.strip_prefix("ref(").ok_or_else(syntax)?;
    let close = rest.find(')').ok_or_else(syntax)?;
    let key = rest[..close].trim();
    check_key(key)?;
    let mut rest = rest[close + 1..].trim();
    let number = |s: &str| {
        s.trim()
            .parse::<f64>()
            .ok()
            .filter(|v| v.is_finite())
            .ok_or_else(syntax)
    };
    let mut scale = 1.0;
    if let Some(after) = rest.strip_prefix('*') {
        let end = after[1..]
            .find(['+', '-'])
            .map(|i| i + 1)
            .unwrap_or(after.len());
        scale = number(&after[..end])?;
        rest = after[end..].trim();
    }
    let offset = if rest.is_empty() {
        0.0
    } else if let Some(c) = rest.strip_prefix('+') {
        number(c)?
    } else if let Some(c) = rest.strip_prefix('-') {
        -number(c)?
    } else {
        return Err(syntax());
    };
    Ok(Expr::Ref {
        key: key.to_owned(),
        scale,
        offset,
    })
}

impl Expr {
    /// Parses a TOML literal or a `ref(...)` tie.
    pub fn parse(text: &str) -> Result<Expr, String> {
        let text = text.trim();
        if text.starts_with("ref(") {
            parse_ref(text)
        } else {
            literal(text).map(Expr::Literal)
        }
    }

    /// The value, looking ties up in `known` (the episode's values so far).
    pub(crate) fn eval(
        &self,
        known: &std::collections::BTreeMap<String, toml::Value>,
    ) -> Result<toml::Value, String> {
        match self {
            Expr::Literal(value) => Ok(value.clone()),
            Expr::Ref { key, scale, offset } => {
                let value = known.get(key).ok_or_else(|| {
                    format!("ref({key}): `{key}` is not varied before this key; tie only to a key an earlier --vary writes")
                })?;
                let v = match value {
                    toml::Value::Float(v) => *v,
                    toml::Value::Integer(v) => *v as f64,
                    other => return Err(format!("ref({key}): `{key}` is {other}, not a number")),
                };
                Ok(toml::Value::Float(scale * v + offset))
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_distribution_form_parses_into_its_numbers() {
        assert_eq!(
            Vary::parse("camera.noise_px=uniform(0, 0.5)").unwrap().dist,
            Dist::Uniform(0.0, 0.5)
        );
        assert_eq!(
            Vary::parse("a=normal(1,2)").unwrap().dist,
            Dist::Normal(1.0, 2.0)
        );
        assert_eq!(
            Vary::parse("a=range(0,1,0.25)").unwrap().dist,
            Dist::Range(0.0, 1.0, 0.25)
        );
        assert_eq!(
            Vary::parse("controller.name=choice(\"robust\", \"ibvs\")")
                .unwrap()
                .dist,
            Dist::Choice(vec![
                toml::Value::String("robust".into()),
                toml::Value::String("ibvs".into())
            ])
        );
        assert_eq!(
            Vary::parse("mount=rotation(0,89)").unwrap().written_keys(),
            ["mount.axis", "mount.angle_deg"]
        );
        assert_eq!(
            Vary::parse("controller.theta_0_max_deg=ref(mount.angle_deg)*1.1-2")
                .unwrap()
                .dist,
            Dist::Tie(Expr::Ref {
                key: "mount.angle_deg".into(),
                scale: 1.1,
                offset: -2.0
            })
        );
    }

    #[test]
    fn malformed_distributions_are_refused_with_the_reason() {
        for (arg, expect) in [
            ("noise", "expected KEY=DIST"),
            ("a=uniform(1)", "takes 2 numbers"),
            ("a=uniform(2,1)", "a <= b"),
            ("a=uniform(x,1)", "`x`"),
            ("a=gamma(1,2)", "not a distribution"),
            ("a=range(0,1,0)", "step > 0"),
            ("a=normal(0,-1)", "sigma >= 0"),
            ("a=choice()", "one or more"),
            ("a=choice(robust)", "not a TOML value"),
            ("a=rotation(0,200)", "hi <= 180"),
            ("a=ref(b)+", "expected ref("),
            ("a..b=uniform(0,1)", "not a dotted key"),
        ] {
            let error = Vary::parse(arg).unwrap_err().to_string();
            assert!(error.contains(expect), "{arg}: {error}");
        }
    }

    #[test]
    fn range_draws_stay_on_the_grid_and_reach_both_ends() {
        let vary = Vary::parse("a=range(0,1,0.25)").unwrap();
        let mut rng = <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(3);
        let mut seen = std::collections::BTreeSet::new();
        for _ in 0..200 {
            let v = vary.draw(&mut rng)[0].1.as_float().unwrap();
            assert!((v * 4.0 - (v * 4.0).round()).abs() < 1e-12, "{v}");
            seen.insert((v * 4.0).round() as i64);
        }
        assert_eq!(seen.into_iter().collect::<Vec<_>>(), [0, 1, 2, 3, 4]);
    }

    #[test]
    fn rotation_draws_unit_axes_and_angles_in_range() {
        let vary = Vary::parse("mount=rotation(10,20)").unwrap();
        let mut rng = <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(3);
        for _ in 0..100 {
            let drawn = vary.draw(&mut rng);
            let axis: Vec<f64> = drawn[0]
                .1
                .as_array()
                .unwrap()
                .iter()
                .map(|c| c.as_float().unwrap())
                .collect();
            let norm = axis.iter().map(|c| c * c).sum::<f64>().sqrt();
            assert!((norm - 1.0).abs() < 1e-12);
            let angle = drawn[1].1.as_float().unwrap();
            assert!((10.0..=20.0).contains(&angle));
        }
    }
}
