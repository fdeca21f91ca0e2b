//! A Python controller: any callable, or an object with `name` and
//! `__call__`, answering each frame's [`Measurement`] with a twist.

use pyo3::exceptions::PyKeyboardInterrupt;
use pyo3::prelude::*;
use servo_sim::simulation::Command;

use crate::measurement::{twist_of, Measurement};
use crate::signals::Signals;

/// A Python controller, as the stepping API's caller.
pub(crate) struct PythonController {
    callable: Py<PyAny>,
    name: String,
}

impl PythonController {
    /// `callable`, named by its `name` attribute, else its `__name__`, else
    /// its type's name.
    pub(crate) fn new(py: Python<'_>, callable: Py<PyAny>) -> PyResult<Self> {
        let object = callable.bind(py);
        if !object.is_callable() {
            return Err(pyo3::exceptions::PyTypeError::new_err(format!(
                "controller: {} is not callable; give a function measurement -> twist, \
                 or an object with `name` and `__call__`",
                object.repr()?
            )));
        }
        let name = ["name", "__name__"]
            .iter()
            .find_map(|attr| object.getattr(*attr).ok()?.extract::<String>().ok())
            .unwrap_or_else(|| {
                object
                    .get_type()
                    .name()
                    .map_or_else(|_| "python".to_owned(), |n| n.to_string())
            });
        Ok(PythonController { callable, name })
    }

    /// The controller's name, as summaries give it.
    pub(crate) fn name(&self) -> &str {
        &self.name
    }

    /// The answer to one frame, the GIL taken for the call. An exception is a
    /// `controller` fault with its traceback; `KeyboardInterrupt` stops the
    /// run through `signals` (the frame's twist is held).
    pub(crate) fn answer(
        &self,
        measurement: &servo_control::Measurement,
        signals: &Signals,
    ) -> Command {
        Python::attach(|py| {
            let argument = Measurement {
                inner: measurement.clone(),
            };
            let result = self
                .callable
                .bind(py)
                .call1((argument,))
                .map(|value| twist_of(&value));
            match result {
                Ok(Ok(twist)) => Command::Twist(twist),
                Ok(Err(wrong)) => Command::Failed(wrong),
                Err(error) if error.is_instance_of::<PyKeyboardInterrupt>(py) => {
                    signals.raise(error);
                    Command::Hold
                }
                Err(error) => Command::Failed(traceback_text(py, &error)),
            }
        })
    }
}

/// The exception with its traceback, as Python prints it.
pub(crate) fn traceback_text(py: Python<'_>, error: &PyErr) -> String {
    let formatted = py.import("traceback").and_then(|traceback| {
        let lines = traceback.call_method1(
            "format_exception",
            (error.get_type(py), error.value(py), error.traceback(py)),
        )?;
        pyo3::types::PyString::new(py, "")
            .call_method1("join", (lines,))?
            .extract::<String>()
    });
    formatted.unwrap_or_else(|_| error.to_string())
}
