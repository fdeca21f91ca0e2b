//! End-to-end tests: the `servo` binary run as a user runs it.
//!
//! One test binary with modules, so Rapier and Rerun are linked once.

mod bench;
mod cli;
mod homography;
mod install;
// A servo built without the `recording` feature refuses to record.
#[cfg(feature = "recording")]
mod record;
mod render;
mod run;
mod scenarios;
mod sweep;
mod tune;
mod urdf;
mod xacro;

use std::process::{Command, Output};

/// Runs the `servo` binary built for this test run.
pub fn servo(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_servo"))
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("the servo binary runs")
}
