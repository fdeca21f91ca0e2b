//! `servo homography [FILE|-]`: a debugging tool with a stable JSON interface;
//! the interface itself (schema `servo.homography/1`, documented there) is the
//! `servo-homography` crate. Exit 0 when a solution is selected or the result
//! is ambiguous, 1 when no valid solution (within the cone) exists, 2 for bad input.

use std::io::Read;
use std::path::PathBuf;

use anyhow::anyhow;
use servo_homography::Verdict;

use crate::{BadInput, Outcome};

/// Estimate and decompose a homography from point correspondences (JSON in, JSON out).
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Input JSON (schema in the docs of the servo-homography crate), or `-` for stdin.
    #[arg(value_name = "FILE|-", default_value = "-")]
    input: PathBuf,
}

pub fn run(args: Args) -> anyhow::Result<Outcome> {
    let stdin = args.input.to_str() == Some("-");
    let name = if stdin {
        "stdin".to_string()
    } else {
        args.input.display().to_string()
    };
    let text = if stdin {
        let mut text = String::new();
        std::io::stdin()
            .read_to_string(&mut text)
            .map_err(|e| BadInput::new(anyhow!("stdin: cannot read: {e}")))?;
        text
    } else {
        std::fs::read_to_string(&args.input)
            .map_err(|e| BadInput::new(anyhow!("{name}: cannot read: {e}")))?
    };
    let report = servo_homography::run(&text).map_err(|e| BadInput::new(anyhow!("{name}: {e}")))?;
    for warning in &report.warnings {
        tracing::warn!("{warning}");
    }
    crate::output::print_line(report.json)?;
    Ok(match report.verdict {
        Verdict::Selected | Verdict::Ambiguous => Outcome::Success,
        Verdict::NoSolution => Outcome::Failed,
    })
}
