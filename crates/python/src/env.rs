//! `Env`: a run stepped one camera frame at a time by Python (the stepping
//! API of `servo-sim`), the base of the Gymnasium environment in
//! `servo25d.gym`.

use pyo3::exceptions::PyRuntimeError;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use servo_sim::simulation::{Command, Observation, StepError, Stepper, Verdict};
use servo_sim::{Simulation, StopFlag};

use crate::arrays::{f64_array, u8_array};
use crate::convert::{from_json, value_error};
use crate::measurement::{twist_of, Measurement};
use crate::scenario::Scenario;

/// The name a stepped run's summary gives its controller.
const CONTROLLER: &str = "python-env";

/// A scenario's run, one camera frame a step: `reset` teaches and shows the
/// first frame, `step(twist)` commands the twist for one camera period and
/// shows the next. What it shows is what a controller may see; the truth is
/// only in the event `step` returns, for evaluation.
#[pyclass(module = "servo25d._native", unsendable)]
pub struct Env {
    source: String,
    overrides: Vec<String>,
    simulation: Simulation,
    stepper: Option<Stepper<'static>>,
}

#[pymethods]
impl Env {
    /// An environment over `scenario` (its law is not used: the caller commands).
    #[new]
    fn new(scenario: &Scenario) -> Env {
        Env {
            source: scenario.source.clone(),
            overrides: scenario.overrides.clone(),
            simulation: scenario.simulation.clone(),
            stepper: None,
        }
    }

    /// Starts a run (teaching first) and returns its first observation. A
    /// `seed` replaces the scenario's `seed` (every random stream of the run).
    /// The GIL is released while the run teaches and perceives.
    #[pyo3(signature = (seed = None))]
    fn reset<'py>(&mut self, py: Python<'py>, seed: Option<u64>) -> PyResult<Bound<'py, PyDict>> {
        self.stepper = None;
        if let Some(seed) = seed {
            let mut overrides = self.overrides.clone();
            overrides.push(format!("seed={seed}"));
            self.simulation = py
                .detach(|| Simulation::load(&self.source, &overrides))
                .map_err(|e| value_error(&e))?;
        }
        let simulation = &self.simulation;
        let mut stepper = py
            .detach(|| simulation.stepper(CONTROLLER, Vec::new(), &StopFlag::new()))
            .map_err(|e| value_error(&e))?;
        py.detach(|| stepper.perceive().map(drop))
            .map_err(|e| value_error(&e))?;
        // Perceived above, without the GIL: this shows the same frame.
        let observation = observation(py, &stepper.perceive().map_err(|e| value_error(&e))?)?;
        self.stepper = Some(stepper);
        Ok(observation)
    }

    /// Commands `twist` (`[v_e, w_e]`, base frame) for one camera period.
    /// Returns the next observation (the last one again once stopped) and
    /// the event: `stopped`, `stop_reason`, `fault`, `true_error`
    /// (evaluation only), `time_s`, `frames_left` (the frames the duration
    /// holds after this one: the steps still to come while running, those a
    /// stop forfeited, 0 at the timeout), and once stopped the run's `summary`.
    /// The GIL is released while the period runs and the next frame is
    /// perceived.
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        twist: &Bound<'py, PyAny>,
    ) -> PyResult<(Bound<'py, PyDict>, Bound<'py, PyDict>)> {
        let command = match twist_of(twist) {
            Ok(twist) => Command::Twist(twist),
            Err(wrong) => return Err(pyo3::exceptions::PyValueError::new_err(wrong)),
        };
        let stepper = self.stepper.as_mut().ok_or_else(|| {
            PyRuntimeError::new_err("Env.step before Env.reset (or after the run stopped)")
        })?;
        let (time_s, true_error, verdict, frames_left) = py
            .detach(|| -> Result<_, StepError> {
                // Perceived by the last call (reset or step): the frame this twist answers.
                stepper.perceive()?;
                let tick = stepper.act(command)?;
                let (time_s, true_error, verdict, acted) = (
                    tick.snapshot.time_s,
                    tick.snapshot.true_error,
                    tick.verdict.clone(),
                    tick.snapshot.tick,
                );
                if !verdict.is_stopped() {
                    stepper.perceive()?;
                }
                Ok((time_s, true_error, verdict, stepper.frame_budget() - acted))
            })
            .map_err(|e| value_error(&e))?;
        let event = PyDict::new(py);
        event.set_item("time_s", time_s)?;
        event.set_item("frames_left", frames_left)?;
        let truth = PyDict::new(py);
        truth.set_item("translation_m", true_error.translation_m)?;
        truth.set_item("rotation_deg", true_error.rotation_deg)?;
        event.set_item("true_error", truth)?;
        match verdict {
            Verdict::Running => {
                event.set_item("stopped", false)?;
                event.set_item("stop_reason", py.None())?;
                event.set_item("fault", py.None())?;
                // Perceived above, without the GIL: this shows the same frame.
                let observation =
                    observation(py, &stepper.perceive().map_err(|e| value_error(&e))?)?;
                Ok((observation, event))
            }
            Verdict::Stopped(reason, fault) => {
                event.set_item("stopped", true)?;
                event.set_item("stop_reason", reason.as_str())?;
                event.set_item(
                    "fault",
                    match fault {
                        Some(f) => {
                            from_json(py, &serde_json::to_string(&f).expect("a fault serializes"))?
                        }
                        None => py.None().into_bound(py),
                    },
                )?;
                let stepper = self.stepper.take().expect("stepped just above");
                let summary = py
                    .detach(|| stepper.finish())
                    .map_err(|e| value_error(&e))?;
                event.set_item("summary", from_json(py, &summary.to_json())?)?;
                Ok((stopped_observation(py)?, event))
            }
        }
    }

    /// The desired image points p*, pixels, by feature id, shape (N, 2):
    /// taught by `reset`.
    #[getter]
    fn desired_pixels<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let stepper = self
            .stepper
            .as_ref()
            .ok_or_else(|| PyRuntimeError::new_err("no run: call Env.reset first"))?;
        let pixels = stepper.desired_pixels();
        f64_array(
            py,
            pixels.iter().flat_map(|p| [p.x, p.y]),
            &[pixels.len(), 2],
        )
    }

    /// Whether a run is in progress (reset, and not yet stopped).
    #[getter]
    fn running(&self) -> bool {
        self.stepper.is_some()
    }

    /// The camera period, s: one step.
    #[getter]
    fn camera_period_s(&self) -> f64 {
        self.simulation.config().camera_period_s()
    }

    /// The run's time budget, s.
    #[getter]
    fn duration_s(&self) -> f64 {
        self.simulation.config().duration_s
    }

    /// The number of target features (the rows of the per-feature arrays).
    #[getter]
    fn feature_count(&self) -> usize {
        self.simulation.config().target.features.len()
    }

    /// The rendered image's size `(height, width)` in rendered feature
    /// mode, else `None`.
    #[getter]
    fn image_shape(&self) -> Option<(usize, usize)> {
        let config = self.simulation.config();
        matches!(
            config.camera.features,
            servo_sim::scenario::FeatureMode::Rendered
        )
        .then_some((
            config.camera.height_px as usize,
            config.camera.width_px as usize,
        ))
    }
}

/// A frame as Python sees it: `tick`, `time_s`, `measurement` (`None` when
/// the frame was dropped or rejected) and `image` (rendered mode).
fn observation<'py>(py: Python<'py>, frame: &Observation<'_>) -> PyResult<Bound<'py, PyDict>> {
    let dict = PyDict::new(py);
    dict.set_item("tick", frame.tick)?;
    dict.set_item("time_s", frame.time_s)?;
    match frame.measurement {
        Some(m) => dict.set_item("measurement", Measurement { inner: m.clone() })?,
        None => dict.set_item("measurement", py.None())?,
    }
    match frame.image {
        Some(image) => {
            let shape = [image.height, image.width, 3];
            dict.set_item("image", u8_array(py, &image.data, &shape)?)?;
        }
        None => dict.set_item("image", py.None())?,
    }
    Ok(dict)
}

/// What a stopped run shows: no frame.
fn stopped_observation(py: Python<'_>) -> PyResult<Bound<'_, PyDict>> {
    let dict = PyDict::new(py);
    dict.set_item("tick", py.None())?;
    dict.set_item("time_s", py.None())?;
    dict.set_item("measurement", py.None())?;
    dict.set_item("image", py.None())?;
    Ok(dict)
}
