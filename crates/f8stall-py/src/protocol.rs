//! The stall-recovery protocol and the envelope search of `f8-plant`, run natively for
//! a `NativeController` (with the GIL released).

use f8_plant::{EnvelopeOptions, PlantState};
use numpy::PyArray1;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::controller::NativeController;
use crate::metrics::metrics_dict;
use crate::spec::{plant_state, Spec};

/// The protocol's metrics for `controller` from `state` (see `Spec` for the state's
/// form).
#[pyfunction]
pub fn run_protocol<'py>(
    py: Python<'py>,
    spec: &Spec,
    controller: &NativeController,
    state: Vec<f64>,
) -> PyResult<Bound<'py, PyDict>> {
    let initial = plant_state(&spec.inner, &state)?;
    let c = controller.clone();
    let m = py.detach(|| f8_plant::run(&spec.inner, c.controller(), &initial));
    metrics_dict(py, &m)
}

/// The metrics and the time history: a dict of arrays `t_s, alpha, theta, q,
/// elevator_rad, altitude_m, cost` (one sample per control interval and the final
/// state).
#[pyfunction]
pub fn simulate<'py>(
    py: Python<'py>,
    spec: &Spec,
    controller: &NativeController,
    state: Vec<f64>,
) -> PyResult<(Bound<'py, PyDict>, Bound<'py, PyDict>)> {
    let initial = plant_state(&spec.inner, &state)?;
    let c = controller.clone();
    let (m, history) = py.detach(|| f8_plant::simulate(&spec.inner, c.controller(), &initial));
    let column = |f: fn(&f8_plant::protocol::Sample) -> f64| {
        PyArray1::from_vec(py, history.iter().map(f).collect())
    };
    let h = PyDict::new(py);
    h.set_item("t_s", column(|s| s.t_s))?;
    h.set_item("alpha", column(|s| s.state[0]))?;
    h.set_item("theta", column(|s| s.state[1]))?;
    h.set_item("q", column(|s| s.state[2]))?;
    h.set_item("elevator_rad", column(|s| s.elevator_rad))?;
    h.set_item("altitude_m", column(|s| s.altitude_m))?;
    h.set_item("cost", column(|s| s.cost))?;
    Ok((metrics_dict(py, &m)?, h))
}

/// The recovery envelope (see `f8_plant::envelope`): `{alpha0_deg,
/// first_failure_deg, islands_deg}`.
#[pyfunction]
#[pyo3(signature = (spec, controller, max_alpha0_deg = 45.0, scan_step_deg = 0.05, resolution_deg = 0.01))]
pub fn envelope<'py>(
    py: Python<'py>,
    spec: &Spec,
    controller: &NativeController,
    max_alpha0_deg: f64,
    scan_step_deg: f64,
    resolution_deg: f64,
) -> PyResult<Bound<'py, PyDict>> {
    for (key, v) in [
        ("max_alpha0_deg", max_alpha0_deg),
        ("scan_step_deg", scan_step_deg),
        ("resolution_deg", resolution_deg),
    ] {
        if !(v.is_finite() && v > 0.0) {
            return Err(pyo3::exceptions::PyValueError::new_err(format!(
                "{key} = {v}: must be a positive finite number"
            )));
        }
    }
    // The scan flies alpha0 up to max_alpha0_deg: it must be a valid initial state.
    plant_state(
        &spec.inner,
        PlantState::new(max_alpha0_deg.to_radians(), 0.0, 0.0, 0.0)
            .xyz()
            .as_slice(),
    )?;
    let options = EnvelopeOptions {
        max_alpha0_deg,
        scan_step_deg,
        resolution_deg,
    };
    let c = controller.clone();
    let e = py.detach(|| f8_plant::envelope(&spec.inner, c.controller(), &options));
    let d = PyDict::new(py);
    d.set_item("alpha0_deg", e.alpha0_deg)?;
    d.set_item("first_failure_deg", e.first_failure_deg)?;
    d.set_item("islands_deg", e.islands_deg)?;
    Ok(d)
}
