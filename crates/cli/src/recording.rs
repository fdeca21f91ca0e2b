//! The recorder `servo run` hands its observers: Rerun's (`servo-record`) in a
//! build with the `recording` feature (the default), and otherwise a stand-in
//! with the same surface whose `Recorder::new` refuses, as bad input, with how
//! to get a build that records. The rest of `run` is the same in both builds.

#[cfg(feature = "recording")]
pub(crate) use servo_record::{Destination, RecordOptions, Recorder};

#[cfg(not(feature = "recording"))]
pub(crate) use without::{Destination, RecordOptions, Recorder};

#[cfg(not(feature = "recording"))]
mod without {
    use std::path::PathBuf;

    use servo_sim::observe::Observer;

    /// What the user asked for with `--rrd`, `--spawn` or `--connect`.
    #[derive(Debug, Clone, PartialEq, Eq)]
    pub(crate) enum Destination {
        /// `--rrd FILE`.
        File(PathBuf),
        /// `--spawn`.
        Spawn,
        /// `--connect ADDR`.
        Connect(String),
    }

    impl Destination {
        /// The flag that asked for the recording, for the refusal.
        fn flag(&self) -> String {
            match self {
                Self::File(file) => format!("--rrd {}", file.display()),
                Self::Spawn => "--spawn".to_owned(),
                Self::Connect(addr) => format!("--connect {addr}"),
            }
        }

        /// What the summary's `recording` field would say; no recorder is made,
        /// so no summary says it.
        pub(crate) fn describe(&self) -> String {
            self.flag()
        }
    }

    /// Accepted and ignored, as the recorder's options are. Braced, like the
    /// real options (built the same way: `RecordOptions::default()`).
    #[derive(Debug, Default, Clone, Copy)]
    pub(crate) struct RecordOptions {}

    /// No value of this type exists: [`Recorder::new`] always refuses.
    pub(crate) enum Recorder {}

    impl Recorder {
        /// Refuses: this build has no recorder.
        pub(crate) fn new(
            destination: &Destination,
            _recording_name: &str,
            _options: RecordOptions,
        ) -> anyhow::Result<Recorder> {
            Err(anyhow::anyhow!(
                "{}: this build of servo has no recorder (it was built with \
                 --no-default-features); build it with the default features, e.g. \
                 `cargo install --path .` or `cargo build --release`, or add \
                 `--features recording`",
                destination.flag()
            ))
        }

        pub(crate) fn finish(self) -> anyhow::Result<()> {
            match self {}
        }
    }

    impl Observer for Recorder {
        fn name(&self) -> &str {
            match *self {}
        }
    }
}
