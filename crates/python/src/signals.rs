//! Ctrl-C at tick boundaries: Python's own SIGINT handler stays in place,
//! and the Rust side asks it, once a tick, whether a signal came.

use std::sync::Mutex;

use pyo3::prelude::*;
use servo_sim::observe::{Observer, ObserverError, Snapshot};
use servo_sim::StopFlag;

/// Checks Python's pending signals once a tick and stops the run at the
/// first error (`KeyboardInterrupt`), keeping it to raise after the run has
/// written its files.
pub(crate) struct Signals {
    stop: StopFlag,
    raised: Mutex<Option<PyErr>>,
}

impl Signals {
    pub(crate) fn new(stop: &StopFlag) -> Self {
        Signals {
            stop: stop.clone(),
            raised: Mutex::new(None),
        }
    }

    /// Asks Python now (the caller's thread must be the main thread for a
    /// signal to be seen); an error stops the run.
    pub(crate) fn check(&self) {
        if let Err(error) = Python::attach(|py| py.check_signals()) {
            self.raise(error);
        }
    }

    /// Keeps `error` (the first one) to raise after the run, and stops it.
    pub(crate) fn raise(&self, error: PyErr) {
        let mut raised = self.raised.lock().unwrap_or_else(|e| e.into_inner());
        raised.get_or_insert(error);
        self.stop.request();
    }

    /// The error that stopped the run, if one did.
    pub(crate) fn take(&self) -> Option<PyErr> {
        self.raised.lock().unwrap_or_else(|e| e.into_inner()).take()
    }
}

impl Observer for &Signals {
    fn name(&self) -> &str {
        "signals"
    }

    fn on_tick(&mut self, _: &Snapshot) -> Result<(), ObserverError> {
        self.check();
        Ok(())
    }
}
