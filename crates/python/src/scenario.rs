//! `Scenario`: a scenario loaded, overridden and resolved against its robot,
//! as `servo run` loads it.

use pyo3::exceptions::PyTypeError;
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyFloat, PyInt, PyList, PyString, PyTuple};
use servo_sim::Simulation;

use crate::convert::value_error;

/// A shipped scenario or a TOML file, with `--set` overrides, resolved
/// against its robot and validated.
#[pyclass(module = "servo25d._native", frozen)]
pub struct Scenario {
    /// The name or path it was loaded from.
    pub(crate) source: String,
    /// Its overrides as `KEY=VALUE` lines (TOML values), in order.
    pub(crate) overrides: Vec<String>,
    pub(crate) simulation: Simulation,
}

impl Scenario {
    /// Loads `source` with `overrides`, the GIL released.
    pub(crate) fn open(py: Python<'_>, source: &str, overrides: Vec<String>) -> PyResult<Self> {
        let simulation = py
            .detach(|| Simulation::load(source, &overrides))
            .map_err(|e| value_error(&e))?;
        Ok(Scenario {
            source: source.to_owned(),
            overrides,
            simulation,
        })
    }
}

#[pymethods]
impl Scenario {
    /// Loads a shipped scenario or a TOML file. `set` is a mapping of dotted
    /// keys to values (`{"camera.noise_px": 0.0}`), or a sequence of
    /// `KEY=VALUE` lines as `servo run --set` takes them.
    #[staticmethod]
    #[pyo3(signature = (name_or_path, set = None))]
    fn load(
        py: Python<'_>,
        name_or_path: &str,
        set: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Scenario> {
        let overrides = match set {
            None => Vec::new(),
            Some(set) => override_lines(set)?,
        };
        Scenario::open(py, name_or_path, overrides)
    }

    /// Runs the checks of `servo scenario check` that loading has not
    /// (the law's gain check); returns the validation warnings.
    fn check(&self) -> PyResult<Vec<String>> {
        self.simulation.controller().map_err(|e| value_error(&e))?;
        Ok(self.simulation.config().warnings.clone())
    }

    /// The fully resolved scenario as TOML (`servo scenario print`).
    fn to_toml(&self) -> String {
        self.simulation.scenario().to_toml()
    }

    /// This scenario with more overrides (applied after its own).
    #[pyo3(signature = (set))]
    fn with_overrides(&self, py: Python<'_>, set: &Bound<'_, PyAny>) -> PyResult<Scenario> {
        let mut overrides = self.overrides.clone();
        overrides.extend(override_lines(set)?);
        Scenario::open(py, &self.source, overrides)
    }

    /// The scenario's name.
    #[getter]
    fn name(&self) -> String {
        self.simulation.config().name.clone()
    }

    /// The name or path it was loaded from.
    #[getter]
    fn source(&self) -> String {
        self.source.clone()
    }

    /// The overrides, as `KEY=VALUE` lines.
    #[getter]
    fn overrides(&self) -> Vec<String> {
        self.overrides.clone()
    }

    /// The scenario's own law.
    #[getter]
    fn controller(&self) -> String {
        self.simulation.config().controller.name().to_string()
    }

    /// The run's time budget, s.
    #[getter]
    fn duration_s(&self) -> f64 {
        self.simulation.config().duration_s
    }

    /// The seed of every random stream of a run.
    #[getter]
    fn seed(&self) -> u64 {
        self.simulation.config().seed
    }

    /// The camera period, s (one `Env.step`).
    #[getter]
    fn camera_period_s(&self) -> f64 {
        self.simulation.config().camera_period_s()
    }

    fn __repr__(&self) -> String {
        format!("Scenario.load({:?}, set={:?})", self.source, self.overrides)
    }
}

/// The shipped scenarios' names (`servo scenario list`).
#[pyfunction]
pub fn shipped_scenarios() -> Vec<String> {
    servo_sim::scenario::shipped_names()
}

/// `set` as `KEY=VALUE` lines: a mapping's values written as TOML, or the
/// lines of a sequence of strings as they are.
fn override_lines(set: &Bound<'_, PyAny>) -> PyResult<Vec<String>> {
    if let Ok(mapping) = set.cast::<PyDict>() {
        return mapping
            .iter()
            .map(|(key, value)| {
                let key: String = key
                    .extract()
                    .map_err(|_| PyTypeError::new_err(format!("set: key {key} is not a string")))?;
                Ok(format!(
                    "{key}={}",
                    toml_value(&value)
                        .map_err(|e| { PyTypeError::new_err(format!("set: {key}: {e}")) })?
                ))
            })
            .collect();
    }
    if set.is_instance_of::<PyString>() {
        return Err(PyTypeError::new_err(
            "set: a mapping {\"key.path\": value} or a list of \"key.path=value\" lines, not one string",
        ));
    }
    set.try_iter()?
        .map(|line| {
            line?.extract::<String>().map_err(|_| {
                PyTypeError::new_err("set: every line must be a string \"key.path=value\"")
            })
        })
        .collect()
}

/// A Python value as a TOML value: bool, int, float (nan and inf as TOML
/// spells them), str, lists and tuples, and mappings as inline tables.
fn toml_value(value: &Bound<'_, PyAny>) -> Result<String, String> {
    if value.is_instance_of::<PyBool>() {
        return Ok(value
            .extract::<bool>()
            .map_err(|e: PyErr| e.to_string())?
            .to_string());
    }
    if value.is_instance_of::<PyInt>() {
        return Ok(value.str().map_err(|e| e.to_string())?.to_string());
    }
    if value.is_instance_of::<PyFloat>() {
        let x: f64 = value.extract().map_err(|e: PyErr| e.to_string())?;
        return Ok(if x.is_nan() {
            "nan".to_owned()
        } else if x.is_infinite() {
            if x > 0.0 { "inf" } else { "-inf" }.to_owned()
        } else {
            format!("{x:?}")
        });
    }
    if value.is_instance_of::<PyString>() {
        let text: String = value.extract().map_err(|e: PyErr| e.to_string())?;
        return Ok(serde_json::to_string(&text).expect("a string serializes"));
    }
    if value.is_instance_of::<PyList>() || value.is_instance_of::<PyTuple>() {
        let items = value
            .try_iter()
            .map_err(|e| e.to_string())?
            .map(|item| toml_value(&item.map_err(|e| e.to_string())?))
            .collect::<Result<Vec<_>, _>>()?;
        return Ok(format!("[{}]", items.join(", ")));
    }
    if let Ok(table) = value.cast::<PyDict>() {
        let items = table
            .iter()
            .map(|(k, v)| {
                let key: String = k
                    .extract()
                    .map_err(|_| format!("key {k} is not a string"))?;
                Ok(format!("{key} = {}", toml_value(&v)?))
            })
            .collect::<Result<Vec<_>, String>>()?;
        return Ok(format!("{{ {} }}", items.join(", ")));
    }
    Err(format!(
        "{} is not a TOML value (bool, int, float, str, list, dict)",
        value
            .get_type()
            .name()
            .map_or("?".into(), |n| n.to_string())
    ))
}
