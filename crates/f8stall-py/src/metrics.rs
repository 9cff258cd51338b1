//! The protocol metrics of `f8_plant::protocol::Metrics` as Python values.

use f8_plant::Metrics;
use pyo3::prelude::*;
use pyo3::types::PyDict;

/// The keys the env's `info` and `run_protocol` carry, in this order.
pub const METRIC_NAMES: [&str; 11] = [
    "recovered",
    "diverged",
    "cost",
    "recovery_time_s",
    "peak_alpha_deg",
    "time_above_stall_s",
    "altitude_loss_m",
    "peak_elevator_deg",
    "time_at_elevator_limit_s",
    "steps",
    "final_alpha_deg",
];

/// The masks' keys of a batched info, `"_" + name` for each of `METRIC_NAMES`.
pub const MASKED_METRIC_NAMES: [&str; 11] = [
    "_recovered",
    "_diverged",
    "_cost",
    "_recovery_time_s",
    "_peak_alpha_deg",
    "_time_above_stall_s",
    "_altitude_loss_m",
    "_peak_elevator_deg",
    "_time_at_elevator_limit_s",
    "_steps",
    "_final_alpha_deg",
];

/// Adds the metrics to `dict`. `recovery_time_s` is NaN when the state does not end
/// in the recovery band: a float either way, so that vector envs batch it as one.
pub fn add_metrics(dict: &Bound<'_, PyDict>, m: &Metrics) -> PyResult<()> {
    let py = dict.py();
    dict.set_item(pyo3::intern!(py, "recovered"), m.recovered)?;
    dict.set_item(pyo3::intern!(py, "diverged"), m.diverged)?;
    dict.set_item(pyo3::intern!(py, "cost"), m.cost)?;
    dict.set_item(
        pyo3::intern!(py, "recovery_time_s"),
        m.recovery_time_s.unwrap_or(f64::NAN),
    )?;
    dict.set_item(pyo3::intern!(py, "peak_alpha_deg"), m.peak_alpha_deg)?;
    dict.set_item(
        pyo3::intern!(py, "time_above_stall_s"),
        m.time_above_stall_s,
    )?;
    dict.set_item(pyo3::intern!(py, "altitude_loss_m"), m.altitude_loss_m)?;
    dict.set_item(pyo3::intern!(py, "peak_elevator_deg"), m.peak_elevator_deg)?;
    dict.set_item(
        pyo3::intern!(py, "time_at_elevator_limit_s"),
        m.time_at_elevator_limit_s,
    )?;
    dict.set_item(pyo3::intern!(py, "steps"), m.steps)?;
    dict.set_item(pyo3::intern!(py, "final_alpha_deg"), m.final_alpha_deg)?;
    Ok(())
}

pub fn metrics_dict<'py>(py: Python<'py>, m: &Metrics) -> PyResult<Bound<'py, PyDict>> {
    let dict = PyDict::new(py);
    add_metrics(&dict, m)?;
    Ok(dict)
}

/// The metrics and the undiscounted `return` of a flight: `run_protocol`'s answer.
pub fn flight_dict<'py>(
    py: Python<'py>,
    f: &f8_plant::env::Flight,
) -> PyResult<Bound<'py, PyDict>> {
    let dict = metrics_dict(py, &f.metrics)?;
    dict.set_item(pyo3::intern!(py, "return"), f.episode_return)?;
    Ok(dict)
}
