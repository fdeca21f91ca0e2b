//! `servo report DIR... --out REPORT_DIR`: the tables and plots of a sweep,
//! read from one directory or from the directories of its shards together.

use std::path::PathBuf;

use clap::Args;
use servo_sweep::report::Cross;
use servo_sweep::store;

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
}

pub fn run(args: ReportArgs) -> anyhow::Result<Outcome> {
    let (manifest, records) = store::read_sweep(&args.dirs).map_err(BadInput::new)?;
    servo_sweep::report::write(&args.out, &manifest, &args.dirs, &records, &args.cross).map_err(
        |error| match error {
            // A --cross naming no parameter is the user's input; a file that cannot be written is not.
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
