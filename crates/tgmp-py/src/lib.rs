//! Python bindings of tgmp: the compiled module `tgmp._tgmp`, re-exported by the `tgmp` package.
//!
//! Arrays cross as numpy arrays (float32 or float64, C-contiguous); batch work releases the GIL.
//! Errors from the Rust libraries become subclasses of `tgmp.TgmpError`; bad shapes and dtypes
//! become `ValueError` naming the expected shape.

use pyo3::prelude::*;

mod arrays;
mod contract;
mod errors;
mod layout;
mod link;
mod obs;
mod perception;
mod policy;
mod robot;
mod terrain;

/// The compiled part of the `tgmp` Python package.
#[pymodule]
fn _tgmp(m: &Bound<'_, PyModule>) -> PyResult<()> {
    errors::register(m)?;
    layout::register(m)?;
    robot::register(m)?;
    obs::register(m)?;
    terrain::register(m)?;
    perception::register(m)?;
    policy::register(m)?;
    contract::register(m)?;
    link::register(m)?;
    Ok(())
}
