//! The report's PNG plots (plotters, bitmap backend, DejaVu Sans embedded: no
//! system font is needed).

use std::collections::BTreeMap;
use std::path::Path;

use plotters::prelude::*;

use crate::bins::{angle_key, wilson, Bins, MAX_BINS};
use crate::record::Record;
use crate::table::Outcome;
use crate::SweepError;

const FONT: &str = "sans-serif";
const SIZE: (u32, u32) = (900, 560);

fn register_font() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        plotters::style::register_font(FONT, FontStyle::Normal, dejavu::sans::regular())
            .unwrap_or_else(|_| panic!("the embedded DejaVu Sans is a valid font"));
    });
}

fn colour(i: usize) -> RGBColor {
    const COLOURS: [RGBColor; 6] = [
        RGBColor(31, 119, 180),
        RGBColor(255, 127, 14),
        RGBColor(44, 160, 44),
        RGBColor(214, 39, 40),
        RGBColor(148, 103, 189),
        RGBColor(140, 86, 75),
    ];
    COLOURS[i % COLOURS.len()]
}

fn fail(path: &Path, e: impl std::fmt::Display) -> SweepError {
    SweepError::Format {
        path: path.to_path_buf(),
        message: format!("cannot draw the plot: {e}"),
    }
}

/// Draws the plots into `out`; returns `(file name, caption)` of each.
pub(crate) fn draw(
    out: &Path,
    controllers: &[String],
    records: &[Record],
    outcomes: &[Outcome],
    params: &BTreeMap<String, Vec<Option<f64>>>,
) -> Result<Vec<(String, String)>, SweepError> {
    register_font();
    let mut written = Vec::new();
    if let Some(key) = angle_key(params) {
        let values = &params[&key];
        let present: Vec<f64> = values.iter().flatten().copied().collect();
        if let Some(bins) = Bins::of(&present, MAX_BINS.max(9)) {
            // Per controller and bin: (runs, converged, features lost).
            let mut counts = vec![vec![(0u64, 0u64, 0u64); bins.len()]; controllers.len()];
            for ((r, o), v) in records.iter().zip(outcomes).zip(values) {
                let (Some(c), Some(b)) = (
                    controllers.iter().position(|c| c == &r.episode.controller),
                    v.and_then(|v| bins.index(v)),
                ) else {
                    continue;
                };
                let cell = &mut counts[c][b];
                cell.0 += 1;
                cell.1 += u64::from(o.converged);
                cell.2 += u64::from(o.fault_kind.as_deref() == Some("features_lost"));
            }
            let range = (
                present.iter().copied().fold(f64::INFINITY, f64::min),
                present.iter().copied().fold(f64::NEG_INFINITY, f64::max),
            );
            let name = "converged_vs_angle.png";
            rate_plot(
                &out.join(name),
                &key,
                "converged rate",
                controllers,
                &bins,
                range,
                &counts,
                |c| c.1,
            )?;
            written.push((
                name.to_owned(),
                format!("converged rate against {key}, per law, with 95% Wilson intervals"),
            ));
            let name = "fov_losses_vs_angle.png";
            rate_plot(
                &out.join(name),
                &key,
                "features_lost rate",
                controllers,
                &bins,
                range,
                &counts,
                |c| c.2,
            )?;
            written.push((
                name.to_owned(),
                format!("field-of-view losses (fault `features_lost`) against {key}, per law"),
            ));
            let name = "time_to_converge_vs_angle.png";
            let points: Vec<Vec<(f64, f64)>> = controllers
                .iter()
                .map(|c| {
                    records
                        .iter()
                        .zip(outcomes)
                        .zip(values)
                        .filter(|((r, o), _)| &r.episode.controller == c && o.converged)
                        .filter_map(|((_, o), v)| Some(((*v)?, o.time_to_converge_s?)))
                        .collect()
                })
                .collect();
            scatter(&out.join(name), &key, controllers, range, &points)?;
            written.push((
                name.to_owned(),
                format!("time to converge against {key}, converged runs"),
            ));
        }
    }
    let name = "final_error_histogram.png";
    if histogram(&out.join(name), controllers, records, outcomes)? {
        written.push((
            name.to_owned(),
            "final translation error (mean over the last second), all runs with a summary"
                .to_owned(),
        ));
    }
    Ok(written)
}

fn padded(range: (f64, f64)) -> std::ops::Range<f64> {
    let pad = ((range.1 - range.0) * 0.04).max(0.5);
    range.0 - pad..range.1 + pad
}

#[allow(clippy::too_many_arguments)]
fn rate_plot(
    path: &Path,
    key: &str,
    what: &str,
    controllers: &[String],
    bins: &Bins,
    range: (f64, f64),
    counts: &[Vec<(u64, u64, u64)>],
    pick: impl Fn(&(u64, u64, u64)) -> u64,
) -> Result<(), SweepError> {
    let root = BitMapBackend::new(path, SIZE).into_drawing_area();
    root.fill(&WHITE).map_err(|e| fail(path, e))?;
    let mut chart = ChartBuilder::on(&root)
        .caption(format!("{what} against {key}"), (FONT, 22))
        .margin(12)
        .x_label_area_size(44)
        .y_label_area_size(56)
        .build_cartesian_2d(padded(range), -0.02f64..1.02f64)
        .map_err(|e| fail(path, e))?;
    chart
        .configure_mesh()
        .x_desc(key)
        .y_desc(what)
        .label_style((FONT, 14))
        .draw()
        .map_err(|e| fail(path, e))?;
    for (c, label) in controllers.iter().enumerate() {
        let colour = colour(c);
        // Each law's points sit slightly apart so that the intervals do not hide each other.
        let shift = (c as f64 - (controllers.len() - 1) as f64 / 2.0)
            * (range.1 - range.0).max(1.0)
            * 0.006;
        let cells: Vec<(f64, u64, u64)> = (0..bins.len())
            .filter(|&b| counts[c][b].0 > 0)
            .map(|b| (bins.centre(b) + shift, pick(&counts[c][b]), counts[c][b].0))
            .collect();
        let line: Vec<(f64, f64)> = cells
            .iter()
            .map(|&(x, k, n)| (x, k as f64 / n as f64))
            .collect();
        chart
            .draw_series(LineSeries::new(line.clone(), colour.stroke_width(2)))
            .map_err(|e| fail(path, e))?
            .label(label.as_str())
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 18, y)], colour.stroke_width(2))
            });
        chart
            .draw_series(line.iter().map(|&p| Circle::new(p, 4, colour.filled())))
            .map_err(|e| fail(path, e))?;
        chart
            .draw_series(cells.iter().map(|&(x, k, n)| {
                let (low, high) = wilson(k, n);
                PathElement::new(vec![(x, low), (x, high)], colour.stroke_width(1))
            }))
            .map_err(|e| fail(path, e))?;
    }
    legend(&mut chart, path)?;
    root.present().map_err(|e| fail(path, e))
}

type Chart<'a, 'b> = ChartContext<
    'a,
    BitMapBackend<'b>,
    Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
>;

fn legend<'a>(chart: &mut Chart<'a, 'a>, path: &Path) -> Result<(), SweepError> {
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font((FONT, 14))
        .position(SeriesLabelPosition::LowerLeft)
        .draw()
        .map_err(|e| fail(path, e))
}

fn scatter(
    path: &Path,
    key: &str,
    controllers: &[String],
    range: (f64, f64),
    points: &[Vec<(f64, f64)>],
) -> Result<(), SweepError> {
    let top = points.iter().flatten().map(|p| p.1).fold(1.0f64, f64::max) * 1.05;
    let root = BitMapBackend::new(path, SIZE).into_drawing_area();
    root.fill(&WHITE).map_err(|e| fail(path, e))?;
    let mut chart = ChartBuilder::on(&root)
        .caption(format!("time to converge against {key}"), (FONT, 22))
        .margin(12)
        .x_label_area_size(44)
        .y_label_area_size(56)
        .build_cartesian_2d(padded(range), 0.0..top)
        .map_err(|e| fail(path, e))?;
    chart
        .configure_mesh()
        .x_desc(key)
        .y_desc("time to converge (s)")
        .label_style((FONT, 14))
        .draw()
        .map_err(|e| fail(path, e))?;
    for (c, label) in controllers.iter().enumerate() {
        let colour = colour(c);
        chart
            .draw_series(
                points[c]
                    .iter()
                    .map(|&p| Circle::new(p, 3, colour.filled())),
            )
            .map_err(|e| fail(path, e))?
            .label(label.as_str())
            .legend(move |(x, y)| Circle::new((x + 9, y), 4, colour.filled()));
    }
    legend(&mut chart, path)?;
    root.present().map_err(|e| fail(path, e))
}

/// A histogram of log10 of the final error in mm, one outline per law;
/// `false` (nothing drawn) when no run has a final error.
fn histogram(
    path: &Path,
    controllers: &[String],
    records: &[Record],
    outcomes: &[Outcome],
) -> Result<bool, SweepError> {
    let logs: Vec<Vec<f64>> = controllers
        .iter()
        .map(|c| {
            records
                .iter()
                .zip(outcomes)
                .filter(|(r, _)| &r.episode.controller == c)
                .filter_map(|(_, o)| o.final_error_m)
                .filter(|&e| e > 0.0)
                .map(|e| (e * 1e3).log10())
                .collect()
        })
        .collect();
    let all: Vec<f64> = logs.iter().flatten().copied().collect();
    let Some(bins) = Bins::of(&all, 24) else {
        return Ok(false);
    };
    let counts: Vec<Vec<u64>> = logs
        .iter()
        .map(|values| {
            let mut c = vec![0u64; bins.len()];
            values
                .iter()
                .filter_map(|&v| bins.index(v))
                .for_each(|b| c[b] += 1);
            c
        })
        .collect();
    let top = counts.iter().flatten().copied().max().unwrap_or(1) as f64 * 1.1;
    let lo = all.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = all.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let root = BitMapBackend::new(path, SIZE).into_drawing_area();
    root.fill(&WHITE).map_err(|e| fail(path, e))?;
    let mut chart = ChartBuilder::on(&root)
        .caption("final translation error", (FONT, 22))
        .margin(12)
        .x_label_area_size(44)
        .y_label_area_size(56)
        .build_cartesian_2d(padded((lo, hi)), 0.0..top.max(1.0))
        .map_err(|e| fail(path, e))?;
    chart
        .configure_mesh()
        .x_desc("log10(final error / mm)")
        .y_desc("runs")
        .label_style((FONT, 14))
        .draw()
        .map_err(|e| fail(path, e))?;
    for (c, label) in controllers.iter().enumerate() {
        let colour = colour(c);
        let line: Vec<(f64, f64)> = (0..bins.len())
            .map(|b| (bins.centre(b), counts[c][b] as f64))
            .collect();
        chart
            .draw_series(LineSeries::new(line, colour.stroke_width(2)))
            .map_err(|e| fail(path, e))?
            .label(label.as_str())
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 18, y)], colour.stroke_width(2))
            });
    }
    legend(&mut chart, path)?;
    root.present().map_err(|e| fail(path, e))?;
    Ok(true)
}
