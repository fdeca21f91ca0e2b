//! `run(scenario, controller=None, rrd=None)`: one run to its stop, the
//! summary of `servo run --json`.

use std::path::PathBuf;

use pyo3::prelude::*;
use servo_record::{Destination, RecordOptions, Recorder};
use servo_sim::observe::Observer;
use servo_sim::{RunSummary, SimError, StopFlag};

use crate::controller::PythonController;
use crate::convert::{from_json, value_error};
use crate::scenario::Scenario;
use crate::signals::Signals;

/// Runs `scenario` with its own law, or with `controller` (a Python
/// callable), recorded to `rrd` when given; returns the summary as a dict.
#[pyfunction]
#[pyo3(signature = (scenario, controller = None, rrd = None))]
pub fn run<'py>(
    py: Python<'py>,
    scenario: &Scenario,
    controller: Option<Py<PyAny>>,
    rrd: Option<PathBuf>,
) -> PyResult<Bound<'py, PyAny>> {
    let controller = controller
        .map(|c| PythonController::new(py, c))
        .transpose()?;
    let destination = rrd.map(Destination::File);
    let mut recorder = destination
        .as_ref()
        .map(|d| {
            Recorder::new(
                d,
                &scenario.simulation.config().name,
                RecordOptions::default(),
            )
        })
        .transpose()
        .map_err(|e| value_error(&e))?;
    let stop = StopFlag::new();
    let signals = Signals::new(&stop);
    let simulation = &scenario.simulation;
    let summary = py.detach(|| -> Result<RunSummary, SimError> {
        let mut watch = &signals;
        let mut observers: Vec<&mut dyn Observer> = vec![&mut watch];
        if let Some(recorder) = recorder.as_mut() {
            observers.push(recorder);
        }
        match &controller {
            None => simulation.run_default(&mut observers, &stop),
            Some(controller) => {
                let observers = observers
                    .into_iter()
                    .map(|o| Box::new(o) as Box<dyn Observer + '_>)
                    .collect();
                simulation
                    .stepper(controller.name(), observers, &stop)?
                    .drive(|measurement| controller.answer(measurement, &signals))
            }
        }
    });
    // The recording is finished whatever stopped the run: a valid file.
    let finished = recorder.map(|r| py.detach(|| r.finish()));
    let mut summary = summary.map_err(|e| value_error(&e))?;
    if let Some(error) = signals.take() {
        return Err(error);
    }
    if let Some(finished) = finished {
        finished.map_err(|e| value_error(&e))?;
        summary.recording = destination.as_ref().map(Destination::describe);
    }
    from_json(py, &summary.to_json())
}
