//! numpy arrays of Rust values, made by `numpy.frombuffer` over an immutable
//! `bytes`: read-only, and no numpy crate in the build (its num-complex
//! features would rebuild nalgebra and everything above it).

use pyo3::prelude::*;
use pyo3::sync::PyOnceLock;
use pyo3::types::{PyBytes, PyModule, PyTuple};

/// `numpy`, imported once.
fn numpy(py: Python<'_>) -> PyResult<&Bound<'_, PyModule>> {
    static NUMPY: PyOnceLock<Py<PyModule>> = PyOnceLock::new();
    NUMPY
        .get_or_try_init(py, || py.import("numpy").map(Bound::unbind))
        .map(|m| m.bind(py))
}

/// The bytes in native order, as `dtype`, in `shape`.
fn from_bytes<'py>(
    py: Python<'py>,
    bytes: &[u8],
    dtype: &str,
    shape: &[usize],
) -> PyResult<Bound<'py, PyAny>> {
    numpy(py)?
        .call_method1("frombuffer", (PyBytes::new(py, bytes), dtype))?
        .call_method1("reshape", (PyTuple::new(py, shape)?,))
}

/// A read-only float64 array of `values` in `shape` (row-major).
pub(crate) fn f64_array<'py>(
    py: Python<'py>,
    values: impl IntoIterator<Item = f64>,
    shape: &[usize],
) -> PyResult<Bound<'py, PyAny>> {
    let bytes: Vec<u8> = values.into_iter().flat_map(f64::to_ne_bytes).collect();
    from_bytes(py, &bytes, "float64", shape)
}

/// A read-only uint32 array of `values`, shape (N,).
pub(crate) fn u32_array<'py>(py: Python<'py>, values: &[u32]) -> PyResult<Bound<'py, PyAny>> {
    let bytes: Vec<u8> = values.iter().flat_map(|v| v.to_ne_bytes()).collect();
    from_bytes(py, &bytes, "uint32", &[values.len()])
}

/// A read-only uint8 array of `bytes` in `shape` (an RGB image: (H, W, 3)).
pub(crate) fn u8_array<'py>(
    py: Python<'py>,
    bytes: &[u8],
    shape: &[usize],
) -> PyResult<Bound<'py, PyAny>> {
    from_bytes(py, bytes, "uint8", shape)
}
