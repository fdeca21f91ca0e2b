//! `servo report`: Markdown tables per controller and per bin of each varied
//! parameter (success rate with a Wilson interval, percentiles of final error
//! and of time to converge, failure kinds), and PNG plots.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;

use servo_geometry::statistics::quantile;

use crate::bins::{rate_with_interval, Bins, MAX_BINS};
use crate::comparison::Comparison;
use crate::record::Record;
use crate::store::Manifest;
use crate::table::{numeric_params, Outcome};
use crate::SweepError;

/// The statistics of one group of episodes.
#[derive(Debug, Clone, PartialEq)]
pub struct Group {
    /// Episodes.
    pub runs: u64,
    /// Converged episodes (the measured verdict).
    pub converged: u64,
    /// Truly converged episodes (`true_check.converged`).
    pub true_converged: u64,
    /// Episodes declared converged whose true error is outside the tolerance.
    pub declared_but_wrong: u64,
    /// Final window errors of the converged episodes, m.
    pub errors_m: Vec<f64>,
    /// Final window rotation errors of the converged episodes, deg.
    pub errors_deg: Vec<f64>,
    /// Times to converge, s.
    pub times_s: Vec<f64>,
    /// Failures by kind (a fault's kind, `timeout`, `invalid`).
    pub failures: BTreeMap<String, u64>,
}

impl Group {
    fn new<'a>(outcomes: impl Iterator<Item = &'a Outcome>) -> Group {
        let mut g = Group {
            runs: 0,
            converged: 0,
            true_converged: 0,
            declared_but_wrong: 0,
            errors_m: vec![],
            errors_deg: vec![],
            times_s: vec![],
            failures: BTreeMap::new(),
        };
        for o in outcomes {
            g.runs += 1;
            g.true_converged += u64::from(o.true_converged == Some(true));
            g.declared_but_wrong += u64::from(o.declared_but_wrong == Some(true));
            match o.failure() {
                None => {
                    g.converged += 1;
                    g.errors_m.extend(o.final_error_m);
                    g.errors_deg.extend(o.final_error_deg);
                    g.times_s.extend(o.time_to_converge_s);
                }
                Some(kind) => *g.failures.entry(kind).or_default() += 1,
            }
        }
        g
    }

    fn row(&self) -> String {
        let rate = |count: u64| rate_with_interval(count, self.runs, 0);
        let p = |values: &[f64], q: f64, scale: f64, digits: usize| {
            quantile(values, q)
                .map_or_else(|| "-".to_owned(), |v| format!("{:.digits$}", v * scale))
        };
        let failures = if self.failures.is_empty() {
            "-".to_owned()
        } else {
            self.failures
                .iter()
                .map(|(k, n)| format!("{k} {n}"))
                .collect::<Vec<_>>()
                .join(", ")
        };
        format!(
            "{} | {} | {} | {} | {} / {} / {} | {} / {} | {} / {} | {}",
            self.runs,
            rate(self.converged),
            rate(self.true_converged),
            self.declared_but_wrong,
            p(&self.errors_m, 0.5, 1e3, 3),
            p(&self.errors_m, 0.9, 1e3, 3),
            p(&self.errors_m, 1.0, 1e3, 3),
            p(&self.errors_deg, 0.5, 1.0, 3),
            p(&self.errors_deg, 0.9, 1.0, 3),
            p(&self.times_s, 0.5, 1.0, 1),
            p(&self.times_s, 0.9, 1.0, 1),
            failures
        )
    }
}

const GROUP_HEADER: &str = "runs | converged [95% CI] | truly converged [95% CI] | declared but wrong | final error p50 / p90 / max (mm) | rotation p50 / p90 (deg) | time to converge p50 / p90 (s) | failures";
const GROUP_RULE: &str = "--- | --- | --- | --- | --- | --- | --- | ---";

/// A two-way table asked for by `servo report --cross ROWS,COLUMNS`: for each
/// controller, the converged rate and the median final error in each pair of
/// bins of two varied parameters (e.g. a focal-length error against a lens k1).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Cross {
    /// The parameter whose bins are the rows.
    pub rows: String,
    /// The parameter whose bins are the columns.
    pub columns: String,
}

impl Cross {
    /// Parses `ROWS,COLUMNS`.
    pub fn parse(text: &str) -> Result<Cross, String> {
        let (rows, columns) = two_names(
            text,
            "two varied parameters, ROWS,COLUMNS (e.g. `vision.believed.fx_px,camera.distortion.0`)",
        )?;
        Ok(Cross { rows, columns })
    }
}

/// Two controllers of the sweep compared case by case, asked for by `servo
/// report --pair FIRST,SECOND` ([`Comparison`]).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Pair {
    /// The first controller's label.
    pub first: String,
    /// The second controller's label.
    pub second: String,
}

impl Pair {
    /// Parses `FIRST,SECOND`.
    pub fn parse(text: &str) -> Result<Pair, String> {
        let (first, second) = two_names(
            text,
            "two controller labels of the sweep, FIRST,SECOND (e.g. `robust-45-tuned,classic-tuned`)",
        )?;
        Ok(Pair { first, second })
    }
}

/// `A,B` with neither empty, or an error saying what was `expected`.
fn two_names(text: &str, expected: &str) -> Result<(String, String), String> {
    match text.split_once(',') {
        Some((a, b)) if !a.trim().is_empty() && !b.trim().is_empty() => {
            Ok((a.trim().to_owned(), b.trim().to_owned()))
        }
        _ => Err(format!("`{text}`: expected {expected}")),
    }
}

/// What a report adds to its per-controller and per-bin tables.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ReportOptions {
    /// Two-way tables of two varied parameters.
    pub crosses: Vec<Cross>,
    /// Paired comparisons of two controllers.
    pub pairs: Vec<Pair>,
    /// The sweep's `duration_s`, which the paired score charges a failure
    /// twice of ([`crate::objective`]); needed with `pairs`.
    pub duration_s: Option<f64>,
}

/// The paired comparisons' section: per pair, the truly converged rates, the
/// objective's successes by McNemar's test and its score's paired difference.
fn pairs_section(
    md: &mut String,
    records: &[Record],
    controllers: &[String],
    options: &ReportOptions,
) -> Result<(), SweepError> {
    if options.pairs.is_empty() {
        return Ok(());
    }
    let duration_s = options.duration_s.ok_or_else(|| SweepError::Report {
        message: "--pair needs the sweep's duration_s (the score charges a failure twice it)"
            .into(),
    })?;
    let _ = writeln!(
        md,
        "
## Paired comparisons

Each pair on the cases both controllers ran. A success is a run declared and truly converged; McNemar's exact test compares the successes of the discordant cases; the score is the objective `servo tune` tunes by (the time to converge on a success, else {} s, twice `duration_s`), second minus first, with its 95% interval (normal approximation).

first | second | cases | truly converged, first / second | successes, first / second | only first / only second | McNemar p | score difference (s) [95% CI]
--- | --- | --- | --- | --- | --- | --- | ---",
        2.0 * duration_s
    );
    for pair in &options.pairs {
        for label in [&pair.first, &pair.second] {
            if !controllers.contains(label) {
                return Err(SweepError::Report {
                    message: format!(
                        "--pair {},{}: `{label}` is not a controller of this sweep; its controllers are {}",
                        pair.first,
                        pair.second,
                        controllers.iter().map(|c| format!("`{c}`")).collect::<Vec<_>>().join(", ")
                    ),
                });
            }
        }
        let c = Comparison::of(records, &pair.first, &pair.second, duration_s);
        let rate = |k: u64| rate_with_interval(k, c.first.runs, 0);
        let d = &c.score_difference;
        let _ = writeln!(
            md,
            "{} | {} | {} | {} / {} | {} / {} | {} / {} | {:.3} | {:+.1} [{:+.1}, {:+.1}]",
            pair.first,
            pair.second,
            c.first.runs,
            rate(c.first.true_converged),
            rate(c.second.true_converged),
            rate(c.first.successes),
            rate(c.second.successes),
            c.only_first,
            c.only_second,
            c.mcnemar_p,
            d.mean,
            d.low,
            d.high
        );
    }
    Ok(())
}

/// One cell of a cross table: `converged% (truly converged%) of runs, median
/// final error, median time to converge`.
fn cross_cell(group: &Group) -> String {
    if group.runs == 0 {
        return "-".to_owned();
    }
    let median = |values: &[f64], scale: f64, unit: &str, digits: usize| {
        quantile(values, 0.5).map_or_else(
            || "-".to_owned(),
            |v| format!("{:.digits$} {unit}", v * scale),
        )
    };
    format!(
        "{:.0}% (truly {:.0}%) of {}, {}, {}",
        100.0 * group.converged as f64 / group.runs as f64,
        100.0 * group.true_converged as f64 / group.runs as f64,
        group.runs,
        median(&group.errors_m, 1e3, "mm", 3),
        median(&group.times_s, 1.0, "s", 1),
    )
}

/// Writes `REPORT_DIR/report.md` and the plots; returns the Markdown. Each
/// of `options.crosses` adds a two-way table (a parameter it names must be a
/// numeric parameter of the sweep: an error lists them), and
/// `options.pairs` a paired comparison (of controllers of the sweep).
pub fn write(
    out: &Path,
    manifest: &Manifest,
    sources: &[std::path::PathBuf],
    records: &[Record],
    options: &ReportOptions,
) -> Result<String, SweepError> {
    std::fs::create_dir_all(out).map_err(|source| SweepError::Io {
        path: out.to_path_buf(),
        source,
    })?;
    let outcomes: Vec<Outcome> = records.iter().map(Outcome::of).collect();
    let mut controllers: Vec<String> = Vec::new();
    for r in records {
        if !controllers.contains(&r.episode.controller) {
            controllers.push(r.episode.controller.clone());
        }
    }
    let params = numeric_params(records);
    let total = manifest.runs * manifest.controllers.len().max(1) as u64;
    let mut md = String::new();
    let _ = writeln!(md, "# Sweep report\n");
    let _ = writeln!(
        md,
        "`servo sweep {} --runs {} --seed {}{}{}{}` ({}), read from {}.\n",
        manifest.scenario,
        manifest.runs,
        manifest.seed,
        manifest
            .set
            .iter()
            .map(|s| format!(" --set '{s}'"))
            .collect::<String>(),
        manifest
            .vary
            .iter()
            .map(|s| format!(" --vary '{s}'"))
            .collect::<String>(),
        manifest
            .controllers
            .iter()
            .map(|s| format!(" --controller '{s}'"))
            .collect::<String>(),
        manifest.servo_version,
        sources
            .iter()
            .map(|p| format!("`{}`", p.display()))
            .collect::<Vec<_>>()
            .join(", ")
    );
    let _ = writeln!(
        md,
        "{} of {} episodes finished{}. A run not converged within `duration_s` counts as `timeout`; `invalid` is a sampled scenario the bench refused (its error is in the Parquet `error` column). `converged` is the bench's measured verdict; `truly converged` is the truth's (no fault, and the true pose error averaged over the last second within the scenario's `[evaluation]` tolerance, whatever the measured rule said), and `declared but wrong` counts the runs declared converged that are not truly converged. Errors are the true camera pose errors averaged over the last second, over the converged runs; the intervals are Wilson's.\n",
        records.len(),
        total,
        if (records.len() as u64) < total { " (the sweep is incomplete)" } else { "" }
    );
    let _ = writeln!(md, "## By controller\n");
    let _ = writeln!(md, "controller | {GROUP_HEADER}\n--- | {GROUP_RULE}");
    for c in &controllers {
        let group = Group::new(
            records
                .iter()
                .zip(&outcomes)
                .filter(|(r, _)| &r.episode.controller == c)
                .map(|(_, o)| o),
        );
        let _ = writeln!(md, "{c} | {}", group.row());
    }
    pairs_section(&mut md, records, &controllers, options)?;
    for (key, values) in &params {
        let present: Vec<f64> = values.iter().flatten().copied().collect();
        let Some(bins) = Bins::of(&present, MAX_BINS) else {
            continue;
        };
        let _ = writeln!(md, "\n## By `{key}`\n");
        let _ = writeln!(
            md,
            "`{key}` | controller | {GROUP_HEADER}\n--- | --- | {GROUP_RULE}"
        );
        for b in 0..bins.len() {
            for c in &controllers {
                let group = Group::new(
                    records
                        .iter()
                        .zip(&outcomes)
                        .zip(values)
                        .filter(|((r, _), v)| {
                            &r.episode.controller == c && v.and_then(|v| bins.index(v)) == Some(b)
                        })
                        .map(|((_, o), _)| o),
                );
                if group.runs > 0 {
                    let _ = writeln!(md, "{} | {c} | {}", bins.label(b), group.row());
                }
            }
        }
    }
    for cross in &options.crosses {
        let bins_of = |key: &str| {
            let values = params.get(key).ok_or_else(|| SweepError::Report {
                message: format!(
                    "--cross {},{}: `{key}` is not a numeric parameter of this sweep; its parameters are {}",
                    cross.rows,
                    cross.columns,
                    params.keys().map(|k| format!("`{k}`")).collect::<Vec<_>>().join(", ")
                ),
            })?;
            let present: Vec<f64> = values.iter().flatten().copied().collect();
            Ok::<_, SweepError>((values, Bins::of(&present, MAX_BINS)))
        };
        let (row_values, row_bins) = bins_of(&cross.rows)?;
        let (column_values, column_bins) = bins_of(&cross.columns)?;
        let (Some(row_bins), Some(column_bins)) = (row_bins, column_bins) else {
            continue;
        };
        // Each run's outcome in its (controller, row bin, column bin), in one pass.
        let mut cells: BTreeMap<(&str, usize, usize), Vec<&Outcome>> = BTreeMap::new();
        for ((record, outcome), (row, column)) in records
            .iter()
            .zip(&outcomes)
            .zip(row_values.iter().zip(column_values))
        {
            if let (Some(i), Some(j)) = (
                row.and_then(|v| row_bins.index(v)),
                column.and_then(|v| column_bins.index(v)),
            ) {
                cells
                    .entry((record.episode.controller.as_str(), i, j))
                    .or_default()
                    .push(outcome);
            }
        }
        let _ = writeln!(
            md,
            "\n## `{}` against `{}`\n\nEach cell: converged rate of the runs in it, then the median final error and the median time to converge of the converged runs.",
            cross.rows, cross.columns
        );
        for c in &controllers {
            let _ = writeln!(
                md,
                "\n{c}\n\n`{}` \\ `{}` | {}\n--- | {}",
                cross.rows,
                cross.columns,
                (0..column_bins.len())
                    .map(|j| column_bins.label(j))
                    .collect::<Vec<_>>()
                    .join(" | "),
                vec!["---"; column_bins.len()].join(" | ")
            );
            for i in 0..row_bins.len() {
                let cells: Vec<String> = (0..column_bins.len())
                    .map(|j| {
                        let cell = cells
                            .get(&(c.as_str(), i, j))
                            .map_or(&[][..], Vec::as_slice);
                        cross_cell(&Group::new(cell.iter().copied()))
                    })
                    .collect();
                let _ = writeln!(md, "{} | {}", row_bins.label(i), cells.join(" | "));
            }
        }
    }
    let plots = crate::plots::draw(out, &controllers, records, &outcomes, &params)?;
    if !plots.is_empty() {
        let _ = writeln!(md, "\n## Plots\n");
        for (file, caption) in plots {
            let _ = writeln!(md, "![{caption}]({file})\n");
        }
    }
    let path = out.join("report.md");
    std::fs::write(&path, &md).map_err(|source| SweepError::Io { path, source })?;
    Ok(md)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An episode whose true window error is `id + 1` mm, so that against a
    /// 1 mm tolerance only id 0 can truly converge.
    fn episode(id: u64, controller: &str, fx: f64, k1: f64, converged: bool) -> Record {
        let truly = converged && id == 0;
        let params = [
            ("vision.believed.fx_px".to_owned(), serde_json::json!(fx)),
            (
                "camera.distortion".to_owned(),
                serde_json::json!([k1, 0.0, 0.0, 0.0, 0.0]),
            ),
            (
                "mount.axis".to_owned(),
                serde_json::json!([0.0, id as f64, 1.0]),
            ),
        ];
        Record {
            episode: crate::Episode {
                id,
                case: id,
                controller: controller.to_owned(),
                params: params.into_iter().collect(),
                overrides: vec![],
            },
            summary: Some(serde_json::json!({
                "stop_reason": if converged { "converged" } else { "timeout" },
                "converged": converged,
                "time_to_converge_s": if converged { Some(10.0) } else { None },
                "final_error_window": { "translation_m": 1e-3 * (id + 1) as f64, "rotation_deg": 0.1 },
                "true_check": { "converged": truly, "declared_but_wrong": converged && !truly },
            })),
            error: None,
        }
    }

    #[test]
    fn a_cross_table_counts_each_pair_of_bins_per_controller() {
        // fx 800/880 x k1 0/-0.3, two controllers: each cell its own runs.
        let records: Vec<Record> = [
            (0, "robust", 800.0, 0.0, true),
            (1, "robust", 800.0, 0.0, false),
            (2, "robust", 880.0, -0.3, true),
            (3, "ibvs", 880.0, -0.3, false),
            (4, "ibvs", 800.0, -0.3, true),
        ]
        .into_iter()
        .map(|(id, c, fx, k1, ok)| episode(id, c, fx, k1, ok))
        .collect();
        let params = numeric_params(&records);
        // k1 varies and is an element of an array parameter; the axis is a direction.
        assert!(params.contains_key("camera.distortion.0"), "{params:?}");
        assert!(!params.contains_key("camera.distortion.1"), "{params:?}");
        assert!(!params.contains_key("mount.axis.y"), "{params:?}");
        let dir = std::env::temp_dir().join(format!("servo-sweep-cross-{}", std::process::id()));
        let manifest: Manifest = serde_json::from_value(serde_json::json!({
            "schema": crate::store::MANIFEST_SCHEMA, "servo_version": "0.1.0",
            "scenario": "default", "runs": 5, "seed": 1, "set": [], "vary": [],
            "controllers": ["robust", "ibvs"], "shard": null,
        }))
        .unwrap();
        let cross = Cross::parse("vision.believed.fx_px, camera.distortion.0").unwrap();
        let options = ReportOptions {
            crosses: vec![cross],
            ..ReportOptions::default()
        };
        let md = write(&dir, &manifest, &[], &records, &options).unwrap();
        let _ = std::fs::remove_dir_all(&dir);
        let table = md.split("against `camera.distortion.0`").nth(1).unwrap();
        let robust = table.split("\nibvs\n").next().unwrap();
        let ibvs = table.split("\nibvs\n").nth(1).unwrap();
        // Columns sorted: k1 -0.3, then 0.
        assert!(
            robust.contains("\n800 | - | 50% (truly 50%) of 2, 1.000 mm, 10.0 s\n"),
            "{robust}"
        );
        assert!(
            robust.contains("\n880 | 100% (truly 0%) of 1, 3.000 mm, 10.0 s | -\n"),
            "{robust}"
        );
        assert!(
            ibvs.contains("\n800 | 100% (truly 0%) of 1, 5.000 mm, 10.0 s | -\n"),
            "{ibvs}"
        );
        assert!(
            ibvs.contains("\n880 | 0% (truly 0%) of 1, -, - | -\n"),
            "{ibvs}"
        );
        // By controller, the two verdicts side by side: robust declared 2 of
        // 3 (one truly), ibvs 1 of 2 (none truly).
        assert!(
            md.contains("\nrobust | 3 | 67% [21, 94] | 33% [6, 79] | 1 | "),
            "{md}"
        );
        assert!(
            md.contains("\nibvs | 2 | 50% [9, 91] | 0% [0, 66] | 1 | "),
            "{md}"
        );
        let unknown = Cross::parse("camera.fx_px,camera.distortion.0").unwrap();
        let options = ReportOptions {
            crosses: vec![unknown],
            ..ReportOptions::default()
        };
        let error = write(&dir, &manifest, &[], &records, &options)
            .unwrap_err()
            .to_string();
        assert!(
            error.contains("`camera.fx_px` is not a numeric parameter"),
            "{error}"
        );
        assert!(error.contains("`vision.believed.fx_px`"), "{error}");
        assert!(Cross::parse("camera.fx_px").is_err());
        let _ = std::fs::remove_dir_all(&dir);
    }

    /// `--pair` compares two controllers on their shared cases, and names an
    /// unknown label or a missing duration.
    #[test]
    fn a_pair_compares_two_controllers_case_by_case() {
        // Cases 0-2 for both; "robust" succeeds on 0 and 1, "ibvs" on 0 only.
        let records: Vec<Record> = [
            (0, "robust", true),
            (1, "robust", true),
            (2, "robust", false),
            (0, "ibvs", true),
            (1, "ibvs", false),
            (2, "ibvs", false),
        ]
        .into_iter()
        .enumerate()
        .map(|(id, (case, c, ok))| {
            let mut r = episode(0, c, 800.0, 0.0, ok);
            r.episode.id = id as u64;
            r.episode.case = case;
            r
        })
        .collect();
        let dir = std::env::temp_dir().join(format!("servo-sweep-pair-{}", std::process::id()));
        let manifest: Manifest = serde_json::from_value(serde_json::json!({
            "schema": crate::store::MANIFEST_SCHEMA, "servo_version": "0.1.0",
            "scenario": "default", "runs": 3, "seed": 1, "set": [], "vary": [],
            "controllers": ["robust", "ibvs"], "shard": null,
        }))
        .unwrap();
        let options = |first: &str, duration_s: Option<f64>| ReportOptions {
            pairs: vec![Pair::parse(&format!("{first},ibvs")).unwrap()],
            duration_s,
            ..ReportOptions::default()
        };
        let md = write(
            &dir,
            &manifest,
            &[],
            &records,
            &options("robust", Some(50.0)),
        )
        .unwrap();
        // Scores robust 10, 10, 100; ibvs 10, 100, 100: differences 0, 90, 0.
        assert!(
            md.contains("\nrobust | ibvs | 3 | 67% [21, 94] / 33% [6, 79] | 67% [21, 94] / 33% [6, 79] | 1 / 0 | 1.000 | +30.0 ["),
            "{md}"
        );
        let unknown = write(
            &dir,
            &manifest,
            &[],
            &records,
            &options("classic", Some(50.0)),
        )
        .unwrap_err()
        .to_string();
        assert!(
            unknown.contains("`classic` is not a controller of this sweep"),
            "{unknown}"
        );
        assert!(unknown.contains("`robust`, `ibvs`"), "{unknown}");
        let undated = write(&dir, &manifest, &[], &records, &options("robust", None))
            .unwrap_err()
            .to_string();
        assert!(
            undated.contains("--pair needs the sweep's duration_s"),
            "{undated}"
        );
        assert!(Pair::parse("robust").is_err());
        let _ = std::fs::remove_dir_all(&dir);
    }
}
