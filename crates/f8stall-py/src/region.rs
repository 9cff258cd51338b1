//! The recovery-region map of `f8-plant` for Python: a `NativeController` flown
//! natively (GIL released), any other policy with `predict` through the same batched
//! flights as the envelope.

use f8_plant::region::ParallelControllerPolicy;
use f8_plant::{Axis, Criterion, Plane, RegionOptions};
use numpy::ndarray::Array2;
use numpy::{PyArray1, PyArray2};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::controller::NativeController;
use crate::errors::region_error;
use crate::protocol::{fly_error, never, PyPolicy};
use crate::spec::Spec;

/// The region map (see `f8_plant::region_of`) of `policy` over the grid `alpha0_deg`
/// x `second` (`(start, stop, step)` each, the plane's default grid where None;
/// `second` is q0 in deg/s for the plane "alpha_q", theta0 in deg for
/// "alpha_theta"): `{plane, alpha0_deg, q0_deg_s | theta0_deg, strict, practical,
/// no_departure, diverged}`, the last four boolean arrays of one row per value of the
/// second axis.
#[pyfunction]
#[pyo3(signature = (spec, policy, plane = "alpha_q", alpha0_deg = None, second = None))]
pub fn recovery_region<'py>(
    py: Python<'py>,
    spec: &Spec,
    policy: &Bound<'py, PyAny>,
    plane: &str,
    alpha0_deg: Option<(f64, f64, f64)>,
    second: Option<(f64, f64, f64)>,
) -> PyResult<Bound<'py, PyDict>> {
    let axis = |(start, stop, step): (f64, f64, f64)| Axis::new(start, stop, step);
    let defaults = RegionOptions::default_for(Plane::from_name(plane).map_err(region_error)?);
    let options = RegionOptions {
        alpha0_deg: alpha0_deg.map_or(defaults.alpha0_deg, axis),
        second: second.map_or(defaults.second, axis),
        ..defaults
    };
    options.validate(&spec.inner).map_err(region_error)?;
    let map = if let Ok(c) = policy.cast::<NativeController>() {
        let c = c.get().clone();
        let s = &spec.inner;
        py.detach(|| {
            f8_plant::region_of(s, &mut ParallelControllerPolicy(c.controller()), &options)
        })
        .map_err(never)?
    } else {
        f8_plant::region_of(&spec.inner, &mut PyPolicy::new(policy.clone())?, &options)
            .map_err(fly_error)?
    };
    let shape = (map.second.len(), map.alpha0_deg.len());
    let grid = |cells: Vec<bool>| {
        PyArray2::from_owned_array(
            py,
            Array2::from_shape_vec(shape, cells).expect("one cell per start"),
        )
    };
    let d = PyDict::new(py);
    d.set_item("plane", map.plane.name())?;
    d.set_item("alpha0_deg", PyArray1::from_slice(py, &map.alpha0_deg))?;
    d.set_item(
        map.plane.second_axis_key(),
        PyArray1::from_slice(py, &map.second),
    )?;
    for criterion in Criterion::ALL {
        d.set_item(criterion.name(), grid(map.mask(criterion)))?;
    }
    d.set_item("diverged", grid(map.diverged_mask()))?;
    Ok(d)
}
