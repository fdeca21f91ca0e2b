//! Where a recording goes: an `.rrd` file, a spawned viewer, or a running viewer.

use std::path::PathBuf;

use rerun::{RecordingStream, RecordingStreamBuilder};

use crate::RecordError;

/// The application id every servo25d recording carries (the viewer groups by it).
pub const APPLICATION_ID: &str = "servo25d";

/// The gRPC port a viewer listens on unless told otherwise (Rerun's default).
pub const DEFAULT_VIEWER_PORT: u16 = 9876;

/// Where the recorder sends its data.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Destination {
    /// Save an `.rrd` file (created or truncated; its directory must exist).
    File(PathBuf),
    /// Start a Rerun viewer (the `rerun` binary on `PATH`) and stream to it.
    Spawn,
    /// Stream to a viewer that is already running, at `host:port` or at a full
    /// `rerun+http://host:port/proxy` URL.
    Connect(String),
}

impl Destination {
    /// The gRPC URL for [`Destination::Connect`], validated. A bare `host:port`
    /// becomes `rerun+http://host:port/proxy`.
    pub fn connect_url(addr: &str) -> Result<String, RecordError> {
        let addr = addr.trim();
        let url = if addr.contains("://") {
            addr.to_owned()
        } else {
            let Some((host, port)) = addr.rsplit_once(':') else {
                return Err(RecordError::BadAddress {
                    addr: addr.to_owned(),
                    reason:
                        "expected host:port (e.g. 127.0.0.1:9876) or rerun+http://host:port/proxy"
                            .to_owned(),
                });
            };
            if host.is_empty() || port.parse::<u16>().is_err() {
                return Err(RecordError::BadAddress {
                    addr: addr.to_owned(),
                    reason: "host must be non-empty and port a number in 1..=65535".to_owned(),
                });
            }
            format!("rerun+http://{host}:{port}/proxy")
        };
        match url.parse::<rerun::external::re_uri::RedapUri>() {
            Ok(rerun::external::re_uri::RedapUri::Proxy(_)) => Ok(url),
            Ok(_) => Err(RecordError::BadAddress {
                addr: addr.to_owned(),
                reason: "not a viewer's `/proxy` endpoint (e.g. rerun+http://127.0.0.1:9876/proxy)"
                    .to_owned(),
            }),
            Err(err) => Err(RecordError::BadAddress {
                addr: addr.to_owned(),
                reason: err.to_string(),
            }),
        }
    }

    /// What the run summary's `recording` field says: the file, or the viewer's URL.
    pub fn describe(&self) -> String {
        match self {
            Self::File(path) => path.display().to_string(),
            Self::Spawn => format!(
                "rerun+http://127.0.0.1:{}/proxy (spawned viewer)",
                rerun::SpawnOptions::default().port
            ),
            Self::Connect(addr) => Self::connect_url(addr).unwrap_or_else(|_| addr.clone()),
        }
    }

    /// Opens the stream with the blueprint sent first. Logging is forced on: the
    /// user asked for a recording, so the `RERUN` environment variable must not
    /// silently turn it off.
    pub(crate) fn open(
        &self,
        recording_name: &str,
        blueprint: rerun::blueprint::Blueprint,
    ) -> Result<RecordingStream, RecordError> {
        let builder = RecordingStreamBuilder::new(APPLICATION_ID)
            .enabled(true)
            .recording_name(recording_name)
            .with_blueprint(blueprint);
        let stream = self.open_with(builder)?;
        // Only our two timelines: no wall-clock `log_time` / `log_tick`.
        stream.set_log_time_enabled(false);
        stream.set_log_tick_enabled(false);
        Ok(stream)
    }

    fn open_with(&self, builder: RecordingStreamBuilder) -> Result<RecordingStream, RecordError> {
        match self {
            Self::File(path) => builder.save(path).map_err(|source| RecordError::File {
                path: path.clone(),
                source,
            }),
            Self::Spawn => {
                let opts = rerun::SpawnOptions::default();
                if which_on_path(&opts.executable_name).is_none() {
                    return Err(RecordError::ViewerNotFound {
                        executable: opts.executable_name,
                    });
                }
                builder
                    .spawn_opts(&opts)
                    .map_err(|source| RecordError::Spawn { source })
            }
            Self::Connect(addr) => {
                let url = Self::connect_url(addr)?;
                builder
                    .connect_grpc_opts(url.clone())
                    .map_err(|source| RecordError::Connect { url, source })
            }
        }
    }
}

/// First match of `name` in `PATH` (the check `rerun::spawn` makes, done up front
/// so the error can say how to install the viewer).
fn which_on_path(name: &str) -> Option<PathBuf> {
    let path = std::env::var_os("PATH")?;
    std::env::split_paths(&path)
        .map(|dir| dir.join(name))
        .find(|candidate| candidate.is_file())
}
