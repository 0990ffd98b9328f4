//! The exception hierarchy: one `TgmpError` base, one subclass per Rust error family.

use pyo3::create_exception;
use pyo3::exceptions::PyException;
use pyo3::prelude::*;

create_exception!(
    _tgmp,
    TgmpError,
    PyException,
    "Base class of every error raised by tgmp's Rust code."
);
create_exception!(
    _tgmp,
    UrdfError,
    TgmpError,
    "A URDF file or robot description is malformed."
);
create_exception!(
    _tgmp,
    TerrainError,
    TgmpError,
    "A terrain description or its parameters are invalid."
);
create_exception!(
    _tgmp,
    PerceptionError,
    TgmpError,
    "A point cloud, sensor pose or elevation-map input is invalid."
);
create_exception!(
    _tgmp,
    PolicyError,
    TgmpError,
    "An ONNX policy is unreadable, lacks a valid contract, or failed to run."
);
create_exception!(
    _tgmp,
    ContractError,
    TgmpError,
    "A policy contract is malformed, invalid, or does not fit the robot and runtime settings."
);
create_exception!(
    _tgmp,
    LinkError,
    TgmpError,
    "An iceoryx2 service of the runtime could not be opened, sent to or received from."
);

pub(crate) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add("TgmpError", py.get_type::<TgmpError>())?;
    m.add("UrdfError", py.get_type::<UrdfError>())?;
    m.add("TerrainError", py.get_type::<TerrainError>())?;
    m.add("PerceptionError", py.get_type::<PerceptionError>())?;
    m.add("PolicyError", py.get_type::<PolicyError>())?;
    m.add("ContractError", py.get_type::<ContractError>())?;
    m.add("LinkError", py.get_type::<LinkError>())?;
    Ok(())
}
