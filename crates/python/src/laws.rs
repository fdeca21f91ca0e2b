//! `servo25d.laws`: the built-in laws as Python callables, so that a Python
//! controller can wrap them or be compared with them.

use std::sync::Mutex;

use pyo3::prelude::*;
use servo_control::Controller;

use crate::convert::value_error;
use crate::measurement::{twist_array, Measurement};
use crate::scenario::Scenario;

/// A built-in law, configured as a scenario's `[controller]` configures it
/// (its gains resolved, `gains = "certified"` included). Calling it on a
/// [`Measurement`] gives the twist `[v_e, w_e]` the Rust law computes.
#[pyclass(module = "servo25d._native")]
pub struct Law {
    name: String,
    law: Mutex<Box<dyn Controller + Send>>,
}

#[pymethods]
impl Law {
    /// The law of `scenario`'s `[controller]` table (another law: a
    /// scenario loaded with `set={"controller.name": "classic", ...}`).
    #[new]
    fn new(scenario: &Scenario) -> PyResult<Law> {
        let law = scenario
            .simulation
            .controller()
            .map_err(|e| value_error(&e))?;
        Ok(Law {
            name: law.name().to_owned(),
            law: Mutex::new(law),
        })
    }

    /// The law's name, as in summaries.
    #[getter]
    fn name(&self) -> String {
        self.name.clone()
    }

    /// The law's own configuration check: its warnings, or `ValueError`.
    fn validate(&self) -> PyResult<Vec<String>> {
        let law = self.law.lock().unwrap_or_else(|e| e.into_inner());
        law.validate()
            .map(|v| v.warnings)
            .map_err(|e| value_error(&e))
    }

    /// The twist for this frame, shape (6,); a measurement the law refuses
    /// raises `ValueError` with the law's reason.
    fn __call__<'py>(
        &self,
        py: Python<'py>,
        measurement: &Measurement,
    ) -> PyResult<Bound<'py, PyAny>> {
        let mut law = self.law.lock().unwrap_or_else(|e| e.into_inner());
        let twist = law
            .compute(&measurement.inner)
            .map_err(|e| value_error(&e))?;
        twist_array(py, &twist)
    }

    fn __repr__(&self) -> String {
        format!("<Law {}>", self.name)
    }
}

/// The built-in laws' names.
#[pyfunction]
pub fn law_names() -> Vec<String> {
    servo_sim::scenario::LawName::all()
        .iter()
        .map(|n| n.to_string())
        .collect()
}
