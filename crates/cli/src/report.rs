//! `servo report DIR... --out REPORT_DIR`: the tables and plots of a sweep,
//! read from one directory or from the directories of its shards together.

use std::path::PathBuf;

use anyhow::Context;
use clap::Args;
use servo_sweep::objective::varied_duration;
use servo_sweep::report::{Cross, Pair, ReportOptions};
use servo_sweep::store::{self, Manifest};
use servo_sweep::Vary;

use crate::output::print_line;
use crate::{BadInput, Outcome};

/// Report on a sweep: Markdown tables and PNG plots.
#[derive(Debug, Args)]
pub struct ReportArgs {
    /// Sweep directories (one sweep, or the shards of one).
    #[arg(required = true)]
    dirs: Vec<PathBuf>,
    /// Where report.md and the plots go (created if needed).
    #[arg(long, value_name = "REPORT_DIR")]
    out: PathBuf,
    /// A two-way table of two varied parameters (repeatable): per controller,
    /// the converged rate and median final error in each pair of bins. An
    /// array's element is `KEY.I`, e.g. `camera.distortion.0` for k1.
    #[arg(long, value_name = "ROWS,COLUMNS", value_parser = Cross::parse)]
    cross: Vec<Cross>,
    /// Two controllers of the sweep compared case by case (repeatable): the
    /// truly converged rates, McNemar's test of the successes and the paired
    /// difference of `servo tune`'s score, SECOND minus FIRST.
    #[arg(long, value_name = "FIRST,SECOND", value_parser = Pair::parse)]
    pair: Vec<Pair>,
}

/// The sweep's one `duration_s`, which the paired score needs: its scenario
/// with its `--set`s; a `--vary` of it gives each case its own and is refused.
fn duration_s(manifest: &Manifest) -> anyhow::Result<f64> {
    let varies = manifest
        .vary
        .iter()
        .map(|v| Vary::parse(v))
        .collect::<Result<Vec<_>, _>>()
        .map_err(BadInput::new)?;
    if let Some(vary) = varied_duration(&varies) {
        return Err(BadInput::new(anyhow::anyhow!(
            "--pair: the sweep varies duration_s (--vary {}), and the paired score charges a failure twice one duration; compare the laws of a sweep with one duration",
            vary.text
        )));
    }
    Ok(servo_sim::scenario::load(&manifest.scenario, &manifest.set)
        .with_context(|| format!("loading the sweep's scenario `{}`", manifest.scenario))?
        .config
        .duration_s)
}

pub fn run(args: ReportArgs) -> anyhow::Result<Outcome> {
    let (manifest, records) = store::read_sweep(&args.dirs).map_err(BadInput::new)?;
    let options = ReportOptions {
        duration_s: if args.pair.is_empty() {
            None
        } else {
            Some(duration_s(&manifest)?)
        },
        crosses: args.cross,
        pairs: args.pair,
    };
    servo_sweep::report::write(&args.out, &manifest, &args.dirs, &records, &options).map_err(
        |error| match error {
            // A --cross or --pair naming nothing of the sweep is the user's input; a file that cannot be written is not.
            servo_sweep::SweepError::Report { .. } => BadInput::new(error),
            other => anyhow::Error::new(other),
        },
    )?;
    print_line(format!(
        "report on {} episodes: {}",
        records.len(),
        args.out.join("report.md").display()
    ))?;
    Ok(Outcome::Success)
}
