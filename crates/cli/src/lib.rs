//! The `servo` command line. The only crate that knows clap: it parses, calls
//! the library crates, prints, and maps outcomes to exit codes.
//!
//! Exit codes: 0 success (a run converged), 1 a run that did not converge or
//! faulted, 2 bad input (the message names the file, the element and the fix),
//! 130 interrupted by SIGINT.

#![warn(missing_docs)]

use std::process::ExitCode;

use clap::{Parser, Subcommand};

mod bench;
mod exit;
mod homography;
mod interrupt;
mod output;
mod recording;
mod render;
mod report;
mod run;
mod scenario;
mod sweep;
mod tune;
mod urdf;

pub use exit::{BadInput, Outcome};

/// The top-level parser; `about` is written out because the crate description
/// speaks to developers, not to users of the command.
#[derive(Debug, Parser)]
#[command(
    name = "servo",
    version,
    about = "Eye-in-hand robust 2.5D visual servoing test bench: run scenarios, check robots and homographies",
    long_about = None
)]
struct Cli {
    /// Log filter (tracing `EnvFilter` syntax), e.g. `info` or `servo_sim=debug`.
    /// Falls back to the `RUST_LOG` environment variable, then `warn`.
    #[arg(long, global = true, value_name = "FILTER")]
    log: Option<String>,

    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Measure the simulator's speed on one core: medians and spread, beside the machine.
    Bench(bench::Args),
    /// Estimate and decompose a homography from point correspondences (JSON in, JSON out).
    Homography(homography::Args),
    /// Report on a sweep: Markdown tables and PNG plots from one or more sweep directories.
    Report(report::ReportArgs),
    /// Write a PNG snapshot of a scenario's camera view (rendered plate, markers and links).
    Render(render::Args),
    /// Run a scenario headless (default: `default`) and print its summary.
    Run(run::RunArgs),
    /// Validate, print or list scenarios.
    Scenario(scenario::ScenarioArgs),
    /// Run randomized episodes of a scenario on all cores (resumable, shardable); `sweep merge` joins shards.
    Sweep(sweep::SweepArgs),
    /// Tune a law's gains by one procedure for every law, then check them on held-out cases.
    Tune(tune::TuneArgs),
    /// Check a URDF robot: chain, tip pose and Jacobian at q, manipulability, warnings.
    Urdf(urdf::Args),
}

/// Entry point of the `servo` binary.
pub fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(err) => {
            // clap prints help/version on stdout and usage errors on stderr.
            let _ = err.print();
            return if err.use_stderr() {
                ExitCode::from(exit::BAD_INPUT)
            } else {
                ExitCode::SUCCESS
            };
        }
    };
    init_logging(cli.log.as_deref());
    exit::finish(dispatch(cli.command))
}

fn dispatch(command: Command) -> anyhow::Result<Outcome> {
    match command {
        Command::Bench(args) => bench::run(args),
        Command::Homography(args) => homography::run(args),
        Command::Report(args) => report::run(args),
        Command::Render(args) => render::run(args),
        Command::Run(args) => run::run(args),
        Command::Scenario(args) => scenario::run(args),
        Command::Sweep(args) => sweep::run(args),
        Command::Tune(args) => tune::run(args),
        Command::Urdf(args) => urdf::run(args),
    }
}

fn init_logging(filter: Option<&str>) {
    use tracing_subscriber::EnvFilter;
    let filter = filter
        .map(EnvFilter::new)
        .or_else(|| EnvFilter::try_from_default_env().ok())
        .unwrap_or_else(|| EnvFilter::new("warn"));
    // Logs go to stderr so that `--json` output on stdout stays machine-readable.
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .try_init();
}
