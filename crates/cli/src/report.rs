//! `servo report DIR... --out REPORT_DIR`: the tables and plots of a sweep,
//! read from one directory or from the directories of its shards together.

use std::path::PathBuf;

use clap::Args;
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
}

pub fn run(args: ReportArgs) -> anyhow::Result<Outcome> {
    let (manifest, records) = store::read_sweep(&args.dirs).map_err(BadInput::new)?;
    servo_sweep::report::write(&args.out, &manifest, &args.dirs, &records)?;
    print_line(format!(
        "report on {} episodes: {}",
        records.len(),
        args.out.join("report.md").display()
    ))?;
    Ok(Outcome::Success)
}
