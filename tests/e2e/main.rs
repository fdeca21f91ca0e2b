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

use std::path::Path;
use std::process::{Child, Command, Output, Stdio};

/// Runs the `servo` binary built for this test run.
pub fn servo(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_servo"))
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("the servo binary runs")
}

/// `summary` without its wall-clock fields, which no two runs share (any
/// value that is no object is left as it is: a refused episode's `null`).
pub fn without_wall_clock(mut summary: serde_json::Value) -> serde_json::Value {
    if let Some(object) = summary.as_object_mut() {
        for field in servo_sim::summary::WALL_CLOCK_FIELDS {
            object.remove(field);
        }
    }
    summary
}

/// The lines of `file` (0 while it does not exist).
pub fn line_count(file: &Path) -> usize {
    std::fs::read_to_string(file)
        .map(|t| t.lines().count())
        .unwrap_or(0)
}

/// Starts `servo args` in the background on one thread, its output discarded.
pub fn spawn_on_one_thread<S: AsRef<std::ffi::OsStr>>(args: &[S]) -> Child {
    Command::new(env!("CARGO_BIN_EXE_servo"))
        .args(args)
        .env("RAYON_NUM_THREADS", "1")
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("servo starts")
}

/// Runs `servo args` on one thread, kills it once `file` holds 3 lines (the
/// run must still be going then), and returns the lines it holds after the kill.
pub fn killed_after_three_lines<S: AsRef<std::ffi::OsStr>>(args: &[S], file: &Path) -> usize {
    let mut child = spawn_on_one_thread(args);
    while line_count(file) < 3 {
        assert!(
            child.try_wait().unwrap().is_none(),
            "the run ended before the kill"
        );
        std::thread::sleep(std::time::Duration::from_millis(2));
    }
    child.kill().expect("kill the run");
    child.wait().unwrap();
    line_count(file)
}
