//! Standard output for results. A reader that goes away early (`servo run |
//! head -1`) is not a failure of the command: what it would still have printed
//! is dropped and the exit code stays the command's own. Any other write
//! failure (a full disk behind a redirect) is an error.

use std::io::{ErrorKind, Write};

use anyhow::Context;

/// Writes `text` and a newline to standard output.
pub(crate) fn print_line(text: impl AsRef<str>) -> anyhow::Result<()> {
    let mut out = std::io::stdout().lock();
    let written = out
        .write_all(text.as_ref().as_bytes())
        .and_then(|()| out.write_all(b"\n"))
        .and_then(|()| out.flush());
    match written {
        Err(error) if error.kind() == ErrorKind::BrokenPipe => Ok(()),
        other => other.context("cannot write to standard output"),
    }
}
