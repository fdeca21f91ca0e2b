//! Rust values and errors as Python sees them.

use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

/// A refused input as Python sees it: `ValueError` with the command line's
/// one-line message (the error and its causes).
pub(crate) fn value_error(error: &(dyn std::error::Error + 'static)) -> PyErr {
    PyValueError::new_err(servo_batch::one_line(error))
}

/// A Rust value (a summary, an outcome) as the Python object its JSON gives.
pub(crate) fn from_json<'py>(py: Python<'py>, text: &str) -> PyResult<Bound<'py, PyAny>> {
    py.import("json")?.call_method1("loads", (text,))
}
