//! `f8stall._native`: the thin binding of the `f8-plant` crate that the Python package
//! `f8stall` is built on. Everything physical lives in `f8-plant`; this crate only
//! converts between Python and Rust and keeps the per-step work in one native call.

use pyo3::prelude::*;

mod action;
mod adapt;
mod controller;
mod env;
mod errors;
mod metrics;
mod outputs;
mod policy;
mod protocol;
mod region;
mod spec;
mod vector;

pub use controller::NativeController;

#[pymodule]
#[pyo3(name = "_native")]
fn f8stall_native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("SpecError", m.py().get_type::<errors::SpecError>())?;
    m.add_class::<spec::Spec>()?;
    m.add_class::<env::EnvCore>()?;
    m.add_class::<vector::VectorCore>()?;
    m.add_class::<controller::NativeController>()?;
    m.add_class::<adapt::AdaptingController>()?;
    m.add_function(wrap_pyfunction!(spec::builtin_spec_ids, m)?)?;
    m.add_function(wrap_pyfunction!(policy::load_policy, m)?)?;
    m.add_function(wrap_pyfunction!(adapt::load_adapting_policy, m)?)?;
    m.add_function(wrap_pyfunction!(protocol::run_protocol, m)?)?;
    m.add_function(wrap_pyfunction!(protocol::simulate, m)?)?;
    m.add_function(wrap_pyfunction!(protocol::envelope, m)?)?;
    m.add_function(wrap_pyfunction!(region::recovery_region, m)?)?;
    m.add_function(wrap_pyfunction!(protocol::robust_envelope, m)?)?;
    m.add("STALL_ALPHA_DEG", f8_plant::STALL_ALPHA_DEG)?;
    m.add("MAX_ENVS", f8_plant::env::MAX_ENVS)?;
    m.add("METRIC_NAMES", metrics::METRIC_NAMES.to_vec())?;
    Ok(())
}
