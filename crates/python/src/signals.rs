//! Ctrl-C at tick boundaries: Python's own SIGINT handler stays in place,
//! and the Rust side asks it, once a tick, whether a signal came.

use std::sync::Mutex;
use std::time::{Duration, Instant};

use pyo3::prelude::*;
use servo_sim::observe::{Observer, ObserverError, Snapshot};
use servo_sim::StopFlag;

/// How often a run asks Python for signals: taking the GIL waits for
/// another Python thread's switch interval (5 ms), so asking every tick would
/// let a busy thread slow a run several times (measured: 7.8 s against 0.4 s
/// for `default` beside a counting loop).
const SIGNAL_INTERVAL: Duration = Duration::from_millis(50);

/// Checks Python's pending signals every [`SIGNAL_INTERVAL`] at a tick
/// boundary and stops the run at the first error (`KeyboardInterrupt`),
/// keeping it to raise after the run has written its files.
pub(crate) struct Signals {
    stop: StopFlag,
    raised: Mutex<Option<PyErr>>,
    last_check: Mutex<Instant>,
}

impl Signals {
    pub(crate) fn new(stop: &StopFlag) -> Self {
        Signals {
            stop: stop.clone(),
            raised: Mutex::new(None),
            last_check: Mutex::new(Instant::now()),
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
        let mut last = self.last_check.lock().unwrap_or_else(|e| e.into_inner());
        if last.elapsed() >= SIGNAL_INTERVAL {
            *last = Instant::now();
            drop(last);
            self.check();
        }
        Ok(())
    }
}
