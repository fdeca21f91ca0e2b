//! Where a mesh or texture `filename` of a URDF points on disk.
//!
//! - `package://PKG/REST`: for each package root in order (the explicit
//!   [`LoadOptions::package_paths`], then [`LoadOptions::ros_package_path`],
//!   then `PREFIX/share` for each [`LoadOptions::ament_prefix_path`] entry, as
//!   a ROS 2 install keeps packages), `ROOT/PKG/REST`, or `ROOT/REST` when
//!   `ROOT` itself is named `PKG`; then, as
//!   a last resort, `ANCESTOR/REST` for the nearest ancestor directory of the
//!   URDF file named `PKG` (the layout of a ROS description package,
//!   `PKG/urdf/robot.urdf` next to `PKG/meshes/`).
//! - `file:///abs/path`: that absolute path.
//! - an absolute path: itself; a relative path: relative to the URDF file's
//!   directory.
//!
//! Other URL schemes (`http://`, `model://`, ...) are not resolved.

use std::path::{Path, PathBuf};

use crate::LoadOptions;

/// The roots a URDF file's references resolve against.
#[derive(Debug, Clone)]
pub(crate) struct Resolver {
    /// The URDF file's directory.
    base_dir: PathBuf,
    /// Explicit package paths, ROS_PACKAGE_PATH entries, then `PREFIX/share`
    /// of the AMENT_PREFIX_PATH entries.
    package_roots: Vec<PathBuf>,
}

impl Resolver {
    pub(crate) fn new(base_dir: &Path, options: &LoadOptions) -> Resolver {
        Resolver {
            base_dir: base_dir.to_path_buf(),
            package_roots: options
                .package_paths
                .iter()
                .chain(&options.ros_package_path)
                .cloned()
                .chain(
                    options
                        .ament_prefix_path
                        .iter()
                        .map(|prefix| prefix.join("share")),
                )
                .collect(),
        }
    }

    /// The existing file `filename` refers to, or why there is none.
    pub(crate) fn resolve(&self, filename: &str) -> Result<PathBuf, String> {
        if let Some(rest) = filename.strip_prefix("package://") {
            return self.resolve_package(rest);
        }
        let path = if let Some(absolute) = filename.strip_prefix("file://") {
            PathBuf::from(absolute)
        } else if let Some((scheme, _)) = filename.split_once("://") {
            return Err(format!(
                "`{scheme}://` references are not supported; use package://, file:// or a file path"
            ));
        } else {
            self.base_dir.join(filename)
        };
        if path.is_file() {
            Ok(path)
        } else {
            Err(format!("file {} does not exist", path.display()))
        }
    }

    fn resolve_package(&self, rest: &str) -> Result<PathBuf, String> {
        let Some((package, inner)) = rest
            .split_once('/')
            .filter(|(p, i)| !p.is_empty() && !i.is_empty())
        else {
            return Err("a package:// reference must read package://PACKAGE/PATH".to_owned());
        };
        let mut tried = Vec::new();
        for root in &self.package_roots {
            let mut candidates = vec![root.join(package).join(inner)];
            if root.file_name().is_some_and(|name| name == package) {
                candidates.push(root.join(inner));
            }
            for candidate in candidates {
                if candidate.is_file() {
                    return Ok(candidate);
                }
                tried.push(candidate);
            }
        }
        if let Some(ancestor) = self
            .base_dir
            .ancestors()
            .find(|dir| dir.file_name().is_some_and(|name| name == package))
        {
            let candidate = ancestor.join(inner);
            if candidate.is_file() {
                return Ok(candidate);
            }
            tried.push(candidate);
        }
        let tried = if tried.is_empty() {
            "no package root given and no ancestor directory of the URDF is named so".to_owned()
        } else {
            format!(
                "tried {}",
                tried
                    .iter()
                    .map(|p| p.display().to_string())
                    .collect::<Vec<_>>()
                    .join(", ")
            )
        };
        Err(format!(
            "package `{package}` file not found ({tried}); pass the directory that contains `{package}/` as a package path (--package-path), add it to ROS_PACKAGE_PATH, or source the ROS 2 workspace that installs it (AMENT_PREFIX_PATH, searched as PREFIX/share/{package})"
        ))
    }
}
