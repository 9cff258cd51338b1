//! The crates' typed errors as Python exceptions: values that are wrong raise
//! `ValueError` (a bad spec its subclass `f8stall.SpecError`), calls out of order
//! `RuntimeError`.

use f8_plant::env::{EnvError, StateError};
use f8_plant::{EnvelopeError, RegionError, SpecError as PlantSpecError};
use pyo3::create_exception;
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::PyErr;

create_exception!(
    f8stall._native,
    SpecError,
    PyValueError,
    "A bad env spec, spec file or gymnasium.make keyword (a ValueError)."
);

pub fn spec_error(e: PlantSpecError) -> PyErr {
    SpecError::new_err(e.to_string())
}

pub fn env_error(e: EnvError) -> PyErr {
    match e {
        EnvError::NotReset
        | EnvError::EpisodeEnded
        | EnvError::SubEnvEnded { .. }
        | EnvError::NoInitialState { .. } => PyRuntimeError::new_err(e.to_string()),
        _ => PyValueError::new_err(e.to_string()),
    }
}

pub fn state_error(e: StateError) -> PyErr {
    PyValueError::new_err(e.to_string())
}

pub fn envelope_error(e: EnvelopeError) -> PyErr {
    PyValueError::new_err(e.to_string())
}

pub fn region_error(e: RegionError) -> PyErr {
    PyValueError::new_err(e.to_string())
}
