//! `servo25d._native`: the bench for Python, over the library crates (the
//! stepping API of `servo-sim`, the episode runner of `servo-batch`, the
//! recorder of `servo-record`). The package around it (`python/servo25d/`)
//! re-exports these names, adds the Gymnasium wrapper and reads sweeps with
//! pyarrow; every public name is typed in its `.pyi` stubs.
//!
//! Python's own rules hold here: the GIL is released while Rust runs and
//! taken back only to call Python code (a controller, a progress callback,
//! the signal check at each tick), and Ctrl-C stops a run or a sweep at a
//! tick boundary, leaving its files whole, then raises `KeyboardInterrupt`.

#![warn(missing_docs)]

use pyo3::prelude::*;

mod arrays;
mod controller;
mod convert;
mod env;
mod laws;
mod measurement;
mod run;
mod scenario;
mod signals;
mod sweep;

/// The module: classes and functions, documented in `_native.pyi`.
#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<scenario::Scenario>()?;
    m.add_class::<measurement::Measurement>()?;
    m.add_class::<laws::Law>()?;
    m.add_class::<env::Env>()?;
    m.add_function(wrap_pyfunction!(scenario::shipped_scenarios, m)?)?;
    m.add_function(wrap_pyfunction!(laws::law_names, m)?)?;
    m.add_function(wrap_pyfunction!(run::run, m)?)?;
    m.add_function(wrap_pyfunction!(sweep::sweep, m)?)?;
    m.add("SUMMARY_SCHEMA", servo_sim::summary::SCHEMA)?;
    Ok(())
}
