//! Records as typed columns, one row an episode: what the Parquet file holds
//! and what the report reads.

use std::collections::BTreeMap;

use serde_json::Value;

use crate::record::Record;

/// One column's values, one per row; `None` is a null.
#[derive(Debug, Clone, PartialEq)]
pub enum Column {
    /// Unsigned integers without nulls (ids).
    U64(Vec<u64>),
    /// Integers.
    I64(Vec<Option<i64>>),
    /// Numbers.
    F64(Vec<Option<f64>>),
    /// Booleans.
    Bool(Vec<Option<bool>>),
    /// Text.
    Str(Vec<Option<String>>),
}

/// What one episode came to, read from its summary.
#[derive(Debug, Clone, PartialEq)]
pub struct Outcome {
    /// `converged`, `timeout`, `fault`, or `invalid` (its scenario was refused).
    pub stop_reason: String,
    /// Whether it converged.
    pub converged: bool,
    /// When the convergence rule first held, s.
    pub time_to_converge_s: Option<f64>,
    /// The fault's kind, `None` without a fault.
    pub fault_kind: Option<String>,
    /// Mean true translation error over the last window, m.
    pub final_error_m: Option<f64>,
    /// Mean true rotation error over the last window, deg.
    pub final_error_deg: Option<f64>,
    /// The truth's verdict (`true_check.converged`); `None` for a refused
    /// scenario or a summary older than `servo.run/3`.
    pub true_converged: Option<bool>,
    /// Declared converged by the measured rule but not truly converged.
    pub declared_but_wrong: Option<bool>,
}

impl Outcome {
    /// The outcome of a record.
    pub fn of(record: &Record) -> Outcome {
        let Some(s) = &record.summary else {
            return Outcome {
                stop_reason: "invalid".into(),
                converged: false,
                time_to_converge_s: None,
                fault_kind: None,
                final_error_m: None,
                final_error_deg: None,
                true_converged: None,
                declared_but_wrong: None,
            };
        };
        Outcome {
            stop_reason: s["stop_reason"].as_str().unwrap_or("unknown").to_owned(),
            converged: s["converged"].as_bool().unwrap_or(false),
            time_to_converge_s: s["time_to_converge_s"].as_f64(),
            fault_kind: s["fault"]["kind"].as_str().map(str::to_owned),
            final_error_m: s["final_error_window"]["translation_m"].as_f64(),
            final_error_deg: s["final_error_window"]["rotation_deg"].as_f64(),
            true_converged: s["true_check"]["converged"].as_bool(),
            declared_but_wrong: s["true_check"]["declared_but_wrong"].as_bool(),
        }
    }

    /// The failure's name: the fault kind, `timeout`, `invalid`; `None` when converged.
    pub fn failure(&self) -> Option<String> {
        if self.converged {
            None
        } else {
            Some(
                self.fault_kind
                    .clone()
                    .unwrap_or_else(|| self.stop_reason.clone()),
            )
        }
    }
}

/// The columns of `records`, in order: ids, the controller, each varied
/// parameter (arrays split into `KEY.x`, `KEY.y`, `KEY.z`), then the outcome;
/// each parameter typed by its values in `records`.
pub fn columns(records: &[Record]) -> Vec<(String, Column)> {
    let mut layout = Layout::default();
    records.iter().for_each(|r| layout.observe(r));
    layout.columns(records)
}

/// The parameters' columns of a set of records, learned one record at a
/// time: each parameter in the order of its first appearance, typed by all
/// its values (a null is no value). A parameter's type depends on every
/// value, so the streaming Parquet writer learns the layout in a pass over
/// the whole file, then makes each row group's columns by it: the same
/// columns as [`columns`] of all the records at once.
#[derive(Debug, Clone, Default)]
pub struct Layout {
    params: Vec<(String, Seen)>,
}

impl Layout {
    /// Learns from `record`'s parameters.
    pub fn observe(&mut self, record: &Record) {
        for (key, value) in &record.episode.params {
            let at = match self.params.iter().position(|(k, _)| k == key) {
                Some(at) => at,
                None => {
                    self.params.push((key.clone(), Seen::NOTHING));
                    self.params.len() - 1
                }
            };
            if !value.is_null() {
                self.params[at].1.observe(value);
            }
        }
    }

    /// The columns of `records` (each one this layout has observed), one
    /// row a record, in [`columns`]'s order.
    pub fn columns(&self, records: &[Record]) -> Vec<(String, Column)> {
        let mut out = vec![
            (
                "id".to_owned(),
                Column::U64(records.iter().map(|r| r.episode.id).collect()),
            ),
            (
                "case".to_owned(),
                Column::U64(records.iter().map(|r| r.episode.case).collect()),
            ),
            (
                "controller".to_owned(),
                Column::Str(
                    records
                        .iter()
                        .map(|r| Some(r.episode.controller.clone()))
                        .collect(),
                ),
            ),
            (
                "law".to_owned(),
                strings(records, |r| {
                    r.summary
                        .as_ref()
                        .and_then(|s| s["controller"].as_str())
                        .map(str::to_owned)
                }),
            ),
        ];
        for (key, seen) in &self.params {
            out.extend(param_columns(key, seen.kind(), records));
        }
        let outcomes: Vec<Outcome> = records.iter().map(Outcome::of).collect();
        let summary = |f: &dyn Fn(&Value) -> Option<f64>| {
            Column::F64(
                records
                    .iter()
                    .map(|r| r.summary.as_ref().and_then(f))
                    .collect(),
            )
        };
        out.extend([
            (
                "stop_reason".to_owned(),
                Column::Str(
                    outcomes
                        .iter()
                        .map(|o| Some(o.stop_reason.clone()))
                        .collect(),
                ),
            ),
            (
                "converged".to_owned(),
                Column::Bool(outcomes.iter().map(|o| Some(o.converged)).collect()),
            ),
            (
                "true_converged".to_owned(),
                Column::Bool(outcomes.iter().map(|o| o.true_converged).collect()),
            ),
            (
                "declared_but_wrong".to_owned(),
                Column::Bool(outcomes.iter().map(|o| o.declared_but_wrong).collect()),
            ),
            (
                "time_to_converge_s".to_owned(),
                Column::F64(outcomes.iter().map(|o| o.time_to_converge_s).collect()),
            ),
            (
                "sim_time_s".to_owned(),
                summary(&|s| s["sim_time_s"].as_f64()),
            ),
            (
                "final_error_m".to_owned(),
                summary(&|s| s["final_error"]["translation_m"].as_f64()),
            ),
            (
                "final_error_deg".to_owned(),
                summary(&|s| s["final_error"]["rotation_deg"].as_f64()),
            ),
            (
                "final_error_window_m".to_owned(),
                Column::F64(outcomes.iter().map(|o| o.final_error_m).collect()),
            ),
            (
                "final_error_window_deg".to_owned(),
                Column::F64(outcomes.iter().map(|o| o.final_error_deg).collect()),
            ),
            (
                "fault_kind".to_owned(),
                Column::Str(outcomes.iter().map(|o| o.fault_kind.clone()).collect()),
            ),
            (
                "fault_time_s".to_owned(),
                summary(&|s| s["fault"]["time_s"].as_f64()),
            ),
            (
                "max_joint_speed_commanded".to_owned(),
                summary(&|s| s["max_joint_speed_ratio"]["commanded"].as_f64()),
            ),
            (
                "min_limit_margin_rad".to_owned(),
                summary(&|s| s["min_limit_margin_rad"].as_f64()),
            ),
            (
                "max_torque_ratio".to_owned(),
                summary(&|s| s["max_torque_ratio"].as_f64()),
            ),
            (
                "ik_scaled_tick_share".to_owned(),
                summary(&|s| share(&s["actuation"], "ik_scaled_ticks", "ticks")),
            ),
            (
                "rate_limited_step_share".to_owned(),
                summary(&|s| share(&s["actuation"], "rate_limited_steps", "servo_steps")),
            ),
            (
                "robust_assumptions_held".to_owned(),
                Column::Bool(
                    records
                        .iter()
                        .map(|r| {
                            let a = &r.summary.as_ref()?["robust_law"]["assumptions"];
                            Some(
                                a["theta_0_within_bound"].as_bool()?
                                    && a["z_max_bounds_depth"].as_bool()?
                                    && a["t_off_within_t_max"].as_bool()?,
                            )
                        })
                        .collect(),
                ),
            ),
            (
                "envelope_worst_ratio".to_owned(),
                summary(&|s| s["robust_law"]["envelope"]["worst_ratio"].as_f64()),
            ),
            (
                "envelope_worst_ratio_above_floor".to_owned(),
                summary(&|s| s["robust_law"]["envelope"]["worst_ratio_above_floor"].as_f64()),
            ),
            (
                "wall_time_s".to_owned(),
                summary(&|s| s["wall_time_s"].as_f64()),
            ),
            ("error".to_owned(), strings(records, |r| r.error.clone())),
        ]);
        out
    }
}

fn strings(records: &[Record], f: impl Fn(&Record) -> Option<String>) -> Column {
    Column::Str(records.iter().map(f).collect())
}

/// What a parameter's values have been so far, which decides its column type.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Seen {
    all_integers: bool,
    all_numbers: bool,
    all_booleans: bool,
    /// The lengths of the values as arrays of numbers (0: a value that is not one).
    lengths: Lengths,
}

/// The distinct lengths seen.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Lengths {
    None,
    One(usize),
    Many,
}

/// A parameter's column type.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum ParamKind {
    I64,
    F64,
    Bool,
    /// An array of `n` numbers: one number column per element.
    Split(usize),
    Str,
}

impl Seen {
    /// No value yet (a parameter that is null everywhere is an integer column of nulls).
    const NOTHING: Seen = Seen {
        all_integers: true,
        all_numbers: true,
        all_booleans: true,
        lengths: Lengths::None,
    };

    fn observe(&mut self, value: &Value) {
        self.all_integers &= value.is_i64() || value.is_u64();
        self.all_numbers &= value.is_number();
        self.all_booleans &= value.is_boolean();
        let length = value
            .as_array()
            .filter(|a| a.iter().all(Value::is_number))
            .map_or(0, Vec::len);
        self.lengths = match self.lengths {
            Lengths::None => Lengths::One(length),
            Lengths::One(n) if n == length => Lengths::One(n),
            _ => Lengths::Many,
        };
    }

    /// Integers, numbers, booleans, arrays of numbers of one length, else text.
    fn kind(&self) -> ParamKind {
        match *self {
            Seen {
                all_integers: true, ..
            } => ParamKind::I64,
            Seen {
                all_numbers: true, ..
            } => ParamKind::F64,
            Seen {
                all_booleans: true, ..
            } => ParamKind::Bool,
            Seen {
                lengths: Lengths::One(n),
                ..
            } if n > 0 => ParamKind::Split(n),
            _ => ParamKind::Str,
        }
    }
}

/// A parameter's column(s) of type `kind`: integers, numbers, booleans, text;
/// an array of numbers becomes one number column per element.
fn param_columns(key: &str, kind: ParamKind, records: &[Record]) -> Vec<(String, Column)> {
    let values: Vec<Option<&Value>> = records
        .iter()
        .map(|r| r.episode.params.get(key).filter(|v| !v.is_null()))
        .collect();
    let column = |f: &dyn Fn(&Value) -> Option<f64>| {
        Column::F64(values.iter().map(|v| v.and_then(f)).collect())
    };
    match kind {
        ParamKind::I64 => vec![(
            key.to_owned(),
            Column::I64(values.iter().map(|v| v.and_then(Value::as_i64)).collect()),
        )],
        ParamKind::F64 => vec![(key.to_owned(), column(&Value::as_f64))],
        ParamKind::Bool => vec![(
            key.to_owned(),
            Column::Bool(values.iter().map(|v| v.and_then(Value::as_bool)).collect()),
        )],
        ParamKind::Split(n) => (0..n)
            .map(|i| {
                let suffix = if n == 3 {
                    ["x", "y", "z"][i].to_owned()
                } else {
                    i.to_string()
                };
                (format!("{key}.{suffix}"), column(&|v| v[i].as_f64()))
            })
            .collect(),
        ParamKind::Str => vec![(
            key.to_owned(),
            Column::Str(
                values
                    .iter()
                    .map(|v| v.map(|v| v.as_str().map_or_else(|| v.to_string(), str::to_owned)))
                    .collect(),
            ),
        )],
    }
}

/// The numeric parameters of `records`, by key: one value per row. A scalar
/// parameter is one; so is each element of an array parameter that varies
/// (`camera.distortion.0`, the k1 of a `choice` of lenses), except the elements
/// of a pose's random axis (`mount.axis.x`), which are a direction, not a
/// quantity to bin by.
pub fn numeric_params(records: &[Record]) -> BTreeMap<String, Vec<Option<f64>>> {
    let is_param = |name: &str| records.iter().any(|r| r.episode.params.contains_key(name));
    let array_of = |name: &str| {
        name.rsplit_once('.')
            .map(|(key, _)| key)
            .filter(|key| is_param(key) && !key.ends_with(".axis"))
            .is_some()
    };
    let varies = |v: &[Option<f64>]| {
        let mut present = v.iter().flatten();
        present
            .next()
            .is_some_and(|first| present.any(|x| x != first))
    };
    let mut out = BTreeMap::new();
    for (name, column) in columns(records) {
        match column {
            Column::F64(v) if is_param(&name) || (array_of(&name) && varies(&v)) => {
                out.insert(name, v);
            }
            Column::I64(v) if is_param(&name) && name != "seed" => {
                out.insert(name, v.into_iter().map(|x| x.map(|x| x as f64)).collect());
            }
            _ => {}
        }
    }
    out
}

/// `part / whole` of two counts in a summary's block; `None` when either is
/// absent or `whole` is 0.
fn share(block: &Value, part: &str, whole: &str) -> Option<f64> {
    let whole = block[whole].as_u64().filter(|&w| w > 0)?;
    Some(block[part].as_u64()? as f64 / whole as f64)
}
