//! `Measurement`: what a controller may see of one frame, as read-only numpy
//! arrays (the Rust [`servo_control::Measurement`], nothing true), and the
//! twist a Python controller returns.

use nalgebra::{Matrix3, Vector2, Vector3};
use pyo3::prelude::*;
use servo_control::EndEffectorTwist;

use crate::arrays::{f64_array, u32_array};

/// One camera frame's measurement: image points by feature id, the vision
/// result, the flange orientation from the encoders, the time and the camera
/// period. Arrays are read-only copies; row `i` of the per-feature arrays is
/// the feature `ids[i]`.
#[pyclass(module = "servo25d._native", frozen)]
pub struct Measurement {
    pub(crate) inner: servo_control::Measurement,
}

/// Rows `(x, y)` of points, shape (N, 2).
fn rows<'py>(
    py: Python<'py>,
    points: impl ExactSizeIterator<Item = Vector2<f64>>,
) -> PyResult<Bound<'py, PyAny>> {
    let n = points.len();
    f64_array(py, points.flat_map(|p| [p.x, p.y]), &[n, 2])
}

fn vector<'py>(py: Python<'py>, v: &Vector3<f64>) -> PyResult<Bound<'py, PyAny>> {
    f64_array(py, v.iter().copied(), &[3])
}

/// A 3x3 matrix, row-major as numpy indexes it.
fn matrix<'py>(py: Python<'py>, m: &Matrix3<f64>) -> PyResult<Bound<'py, PyAny>> {
    f64_array(py, (0..9).map(|k| m[(k / 3, k % 3)]), &[3, 3])
}

#[pymethods]
impl Measurement {
    /// Feature ids, shape (N,).
    #[getter]
    fn ids<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let ids: Vec<u32> = self.inner.features.iter().map(|f| f.id).collect();
        u32_array(py, &ids)
    }

    /// Current image points `(u_i, v_i)`, pixels, shape (N, 2) (eq. 6).
    #[getter]
    fn pixels<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        rows(py, self.inner.features.iter().map(|f| f.pixel))
    }

    /// Desired image points `(u_i*, v_i*)`, pixels, shape (N, 2) (eq. 8).
    #[getter]
    fn desired_pixels<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        rows(py, self.inner.features.iter().map(|f| f.desired_pixel))
    }

    /// Current normalized coordinates `(x_i/z_i, y_i/z_i)`, shape (N, 2) (eq. 5).
    #[getter]
    fn normalized<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        rows(py, self.inner.features.iter().map(|f| f.normalized))
    }

    /// Desired normalized coordinates, shape (N, 2) (eq. 7).
    #[getter]
    fn desired_normalized<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        rows(py, self.inner.features.iter().map(|f| f.desired_normalized))
    }

    /// Depth ratios `alpha_i = z_i* / z_i` from the homography, shape (N,) (eqs. 10-11).
    #[getter]
    fn alpha<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let n = self.inner.features.len();
        f64_array(py, self.inner.features.iter().map(|f| f.alpha), &[n])
    }

    /// `R`, mapping the desired camera frame F* to the current F, shape (3, 3) (eq. 13).
    #[getter]
    fn rotation<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        matrix(py, self.inner.motion.rotation.matrix())
    }

    /// `x_h = x_f / d*`, the scaled translation, shape (3,) (eq. 13).
    #[getter]
    fn x_h<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        vector(py, &self.inner.motion.x_h)
    }

    /// `n*`, the plane's unit normal in F*, shape (3,) (eq. 13).
    #[getter]
    fn normal<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        vector(py, &self.inner.motion.normal)
    }

    /// `R_0`: the flange orientation in the base frame, from the encoders, shape (3, 3).
    #[getter]
    fn flange_rotation<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        matrix(py, self.inner.flange_rotation.matrix())
    }

    /// The frame's time, s.
    #[getter]
    fn time_s(&self) -> f64 {
        self.inner.time_s
    }

    /// The camera period, s (the twist is held this long).
    #[getter]
    fn camera_period_s(&self) -> f64 {
        self.inner.camera_period_s
    }

    /// Whether every number is finite, every `alpha_i` positive and the ids
    /// unique: the check every built-in law makes first.
    #[getter]
    fn valid(&self) -> bool {
        self.inner.check().is_ok()
    }

    fn __repr__(&self) -> String {
        format!(
            "<Measurement t={:.4} s, {} features>",
            self.inner.time_s,
            self.inner.features.len()
        )
    }
}

/// A twist as Python gets it: `[v_e, w_e]`, shape (6,), base frame.
pub(crate) fn twist_array<'py>(
    py: Python<'py>,
    twist: &EndEffectorTwist,
) -> PyResult<Bound<'py, PyAny>> {
    f64_array(
        py,
        twist.linear.iter().chain(twist.angular.iter()).copied(),
        &[6],
    )
}

/// The twist a Python controller returned, or why it is not one: six finite
/// numbers `[v_e, w_e]` (a sequence or a numpy array of shape (6,)).
pub(crate) fn twist_of(value: &Bound<'_, PyAny>) -> Result<EndEffectorTwist, String> {
    let shape = value
        .getattr("shape")
        .ok()
        .and_then(|s| s.extract::<Vec<usize>>().ok());
    if let Some(shape) = &shape {
        if shape.as_slice() != [6] {
            return Err(format!(
                "the controller returned an array of shape {shape:?}; a twist is shape (6,): \
                 [v_x, v_y, v_z, w_x, w_y, w_z] in the base frame"
            ));
        }
    }
    let values: Vec<f64> = value.extract().map_err(|_| {
        format!(
            "the controller returned {}; a twist is 6 numbers [v_x, v_y, v_z, w_x, w_y, w_z] \
             in the base frame (a sequence or a numpy array of shape (6,))",
            value
                .repr()
                .map_or_else(|_| "an object".to_owned(), |r| r.to_string())
        )
    })?;
    if values.len() != 6 {
        return Err(format!(
            "the controller returned {} numbers; a twist is 6: [v_x, v_y, v_z, w_x, w_y, w_z]",
            values.len()
        ));
    }
    if let Some(i) = values.iter().position(|x| !x.is_finite()) {
        return Err(format!(
            "the controller returned a non-finite twist: component {i} is {} ({values:?})",
            values[i]
        ));
    }
    Ok(EndEffectorTwist {
        linear: Vector3::new(values[0], values[1], values[2]),
        angular: Vector3::new(values[3], values[4], values[5]),
    })
}
