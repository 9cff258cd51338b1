//! `NativeController`: any `f8_plant::Controller` behind an `Arc`, for Python.
//!
//! To expose another Rust controller (e.g. the adaptive critic's trained policy of
//! `ac-train`), construct it in a `#[pyfunction]` and return
//! `NativeController::new(Arc::new(policy))`: the policies, `run_protocol` and
//! `envelope` of the Python package then take it like the classical laws.

use std::sync::Arc;

use f8_plant::{Controller, GarrardJordan, Linear, PlantState};
use numpy::{PyArray2, PyArrayDyn, PyArrayMethods, PyUntypedArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

#[pyclass(module = "f8stall._native", frozen)]
#[derive(Clone)]
pub struct NativeController {
    inner: Arc<dyn Controller>,
}

impl NativeController {
    pub fn new(inner: Arc<dyn Controller>) -> NativeController {
        NativeController { inner }
    }

    pub fn controller(&self) -> &dyn Controller {
        self.inner.as_ref()
    }
}

fn state_from(values: &[f64]) -> PlantState {
    let e = if values.len() > 3 { values[3] } else { 0.0 };
    PlantState::new(values[0], values[1], values[2], e)
}

fn fill_actions<T: numpy::Element + Copy + Into<f64>>(
    c: &dyn Controller,
    obs: &Bound<'_, PyArrayDyn<T>>,
    limit_rad: f64,
    out: &mut [f32],
) -> PyResult<()> {
    let view = obs.readonly();
    let a = view.as_array();
    let n = out.len();
    let width = a.len() / n.max(1);
    let mut row = [0f64; 4];
    for (i, chunk) in a.iter().collect::<Vec<_>>().chunks(width).enumerate() {
        for (r, v) in row.iter_mut().zip(chunk.iter()) {
            *r = (**v).into();
        }
        let u = c.command(&state_from(&row[..width]));
        out[i] = (u / limit_rad).clamp(-1.0, 1.0) as f32;
    }
    Ok(())
}

#[pymethods]
impl NativeController {
    /// The paper's LQR law `u = -K x` (K from the CARE of the linearisation).
    #[staticmethod]
    fn linear() -> NativeController {
        NativeController::new(Arc::new(Linear::paper()))
    }

    /// Garrard and Jordan's second-order law.
    #[staticmethod]
    fn second_order() -> NativeController {
        NativeController::new(Arc::new(GarrardJordan::second_order()))
    }

    /// Garrard and Jordan's third-order law.
    #[staticmethod]
    fn third_order() -> NativeController {
        NativeController::new(Arc::new(GarrardJordan::third_order()))
    }

    #[getter]
    fn name(&self) -> &str {
        self.inner.name()
    }

    /// The elevator command (rad, before saturation) for `[alpha, theta, q]` or
    /// `[alpha, theta, q, elevator]`.
    fn command(&self, state: Vec<f64>) -> PyResult<f64> {
        if !(state.len() == 3 || state.len() == 4) {
            return Err(PyValueError::new_err(format!(
                "state {state:?} has {} values: expected 3 [alpha, theta, q] or 4 [.., elevator]",
                state.len()
            )));
        }
        Ok(self.inner.command(&state_from(&state)))
    }

    /// Actions in the env's units (command / limit, clipped to [-1, 1]) for a batch of
    /// observations `(n, 3)` or `(n, 4)`, float32 or float64; returns `(n, 1)`
    /// float32.
    fn actions<'py>(
        &self,
        py: Python<'py>,
        obs: &Bound<'py, PyAny>,
        elevator_limit_rad: f64,
    ) -> PyResult<Bound<'py, PyArray2<f32>>> {
        let shape: Vec<usize> = if let Ok(a) = obs.cast::<PyArrayDyn<f32>>() {
            a.shape().to_vec()
        } else if let Ok(a) = obs.cast::<PyArrayDyn<f64>>() {
            a.shape().to_vec()
        } else {
            return Err(PyValueError::new_err(
                "observations must be a float32 or float64 numpy array",
            ));
        };
        if shape.len() != 2 || !(shape[1] == 3 || shape[1] == 4) {
            return Err(PyValueError::new_err(format!(
                "observations have shape {shape:?}: expected (n, 3) or (n, 4)"
            )));
        }
        if !(elevator_limit_rad.is_finite() && elevator_limit_rad > 0.0) {
            return Err(PyValueError::new_err(format!(
                "elevator_limit_rad = {elevator_limit_rad}: must be a positive finite number"
            )));
        }
        let out = PyArray2::<f32>::zeros(py, [shape[0], 1], false);
        {
            let mut rw = out.readwrite();
            let slice = rw.as_slice_mut().expect("a new array is contiguous");
            if let Ok(a) = obs.cast::<PyArrayDyn<f32>>() {
                fill_actions(self.controller(), a, elevator_limit_rad, slice)?;
            } else if let Ok(a) = obs.cast::<PyArrayDyn<f64>>() {
                fill_actions(self.controller(), a, elevator_limit_rad, slice)?;
            }
        }
        Ok(out)
    }

    fn __repr__(&self) -> String {
        format!("NativeController({:?})", self.inner.name())
    }
}
