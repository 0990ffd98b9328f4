//! Python bindings of tgmp (being written).
use pyo3::prelude::*;

/// The compiled part of the `tgmp` Python package.
#[pymodule]
fn _tgmp(_m: &Bound<'_, PyModule>) -> PyResult<()> {
    Ok(())
}
