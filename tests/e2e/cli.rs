//! The command line as a whole: version, help, unknown commands.

use crate::servo;

#[test]
fn version_prints_and_exits_zero() {
    let out = servo(&["--version"]);
    assert!(out.status.success());
    assert!(String::from_utf8_lossy(&out.stdout).starts_with("servo "));
}

#[test]
fn unknown_subcommand_is_bad_input() {
    let out = servo(&["no-such-command"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(!out.stderr.is_empty());
}

#[test]
fn a_reader_that_goes_away_is_not_a_crash() {
    use std::process::{Command, Stdio};
    // `servo run ... | head -c 0`: the reader is gone long before the run (about
    // a second) prints its summary, so the write meets a closed pipe.
    let mut child = Command::new(env!("CARGO_BIN_EXE_servo"))
        .args(["run", "default", "--json"])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stdout.take());
    let out = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!stderr.contains("panicked"), "{stderr}");
    // The exit code is the run's own: it converged.
    assert_eq!(out.status.code(), Some(0), "{stderr}");
}
