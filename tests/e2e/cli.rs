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
