//! `.xacro` robot descriptions, expanded by the `xacro` program (ROS's, or
//! `pip install xacro`) into URDF text.

use std::path::Path;
use std::process::Command;

use crate::RobotErrorKind;

/// Is `path` a xacro file (`NAME.xacro` or `NAME.urdf.xacro`)?
pub(crate) fn is_xacro(path: &Path) -> bool {
    path.extension().is_some_and(|ext| ext == "xacro")
}

/// Runs `xacro FILE NAME:=VALUE ...` and returns the URDF it prints.
pub(crate) fn expand(path: &Path, args: &[(String, String)]) -> Result<String, RobotErrorKind> {
    let output = Command::new("xacro")
        .arg(path)
        .args(args.iter().map(|(name, value)| format!("{name}:={value}")))
        .output()
        .map_err(|e| {
            RobotErrorKind::Xacro(if e.kind() == std::io::ErrorKind::NotFound {
                "a .xacro file needs the `xacro` program, which is not on PATH; install it \
                 with `pip install xacro` (or source a ROS installation), or pass the \
                 expanded URDF (`xacro FILE > robot.urdf`)"
                    .to_owned()
            } else {
                format!("cannot run `xacro`: {e}")
            })
        })?;
    if !output.status.success() {
        let stderr = String::from_utf8_lossy(&output.stderr);
        return Err(RobotErrorKind::Xacro(format!(
            "`xacro` failed ({}): {}",
            output.status,
            stderr.trim()
        )));
    }
    if output.stdout.len() as u64 > crate::MAX_ROBOT_FILE_BYTES {
        return Err(RobotErrorKind::TooLarge {
            what: "xacro's output",
            limit_bytes: crate::MAX_ROBOT_FILE_BYTES,
        });
    }
    String::from_utf8(output.stdout)
        .map_err(|_| RobotErrorKind::Xacro("`xacro` printed text that is not UTF-8".to_owned()))
}
