//! `rehabarm._core`: the compiled half of rehabarm, seen from Python.
//!
//! This crate only translates: arguments are validated here (shapes, finiteness) and handed to
//! `rehabarm-core`, whose errors are mapped once to the `rehabarm.errors` tree.

use pyo3::prelude::*;

/// Version of the compiled core; `rehabarm` refuses to import a core whose version differs.
#[pyfunction]
fn core_version() -> &'static str {
    rehabarm_core::version()
}

/// The `rehabarm._core` extension module.
#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", rehabarm_core::VERSION)?;
    m.add_function(wrap_pyfunction!(core_version, m)?)?;
    Ok(())
}
