//! `NativeController`: an `f8_plant::Controller` (a classical law, or the adaptive
//! critic's trained policy) for Python, with what it takes to rebuild it when pickled.

use std::sync::Arc;

use f8_plant::{Controller, GarrardJordan, Linear, PlantState};
use numpy::{PyArray2, PyArrayDyn, PyArrayMethods, PyUntypedArrayMethods};
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyTuple;

/// How to build the controller again (a pickle carries this, not the law).
#[derive(Clone)]
enum Kind {
    Law(&'static str),
    /// The policy file's JSON text.
    AdaptiveCritic(Arc<str>),
}

#[pyclass(module = "f8stall._native", frozen)]
#[derive(Clone)]
pub struct NativeController {
    inner: Arc<dyn Controller>,
    kind: Kind,
}

impl NativeController {
    fn law(name: &'static str) -> NativeController {
        let inner: Arc<dyn Controller> = match name {
            "linear" => Arc::new(Linear::paper()),
            "2nd order" => Arc::new(GarrardJordan::second_order()),
            _ => Arc::new(GarrardJordan::third_order()),
        };
        NativeController {
            inner,
            kind: Kind::Law(name),
        }
    }

    /// The adaptive critic's policy, rebuilt from `json` when unpickled.
    pub fn adaptive_critic(policy: ac_train::Policy) -> NativeController {
        let json: Arc<str> = policy.file().to_json().into();
        NativeController {
            inner: Arc::new(policy),
            kind: Kind::AdaptiveCritic(json),
        }
    }

    pub fn controller(&self) -> &dyn Controller {
        self.inner.as_ref()
    }
}

fn state_from(values: &[f64]) -> PlantState {
    let e = if values.len() > 3 { values[3] } else { 0.0 };
    PlantState::new(values[0], values[1], values[2], e)
}

/// Row by row: `command(row, state)` over the limit, clipped to [-1, 1]; a row with a
/// non-number is an error naming it (`who` would turn it into a NaN action).
pub(crate) fn fill_actions<T: numpy::Element + Copy + Into<f64>>(
    obs: &Bound<'_, PyArrayDyn<T>>,
    limit_rad: f64,
    out: &mut [f32],
    who: &str,
    mut command: impl FnMut(usize, &PlantState) -> f64,
) -> PyResult<()> {
    let view = obs.readonly();
    let a = view.as_array();
    let mut row = [0f64; 4];
    for (i, obs_row) in a.outer_iter().enumerate() {
        let width = obs_row.len();
        for (r, v) in row.iter_mut().zip(obs_row.iter()) {
            *r = (*v).into();
        }
        if let Some(bad) = row[..width].iter().find(|v| !v.is_finite()) {
            return Err(PyValueError::new_err(format!(
                "observation {i} holds {bad}: {who} needs finite states"
            )));
        }
        let u = command(i, &state_from(&row[..width]));
        out[i] = (u / limit_rad).clamp(-1.0, 1.0) as f32;
    }
    Ok(())
}

#[pymethods]
impl NativeController {
    /// The paper's LQR law `u = -K x` (K from the CARE of the linearisation).
    #[staticmethod]
    fn linear() -> NativeController {
        NativeController::law("linear")
    }

    /// Garrard and Jordan's second-order law.
    #[staticmethod]
    fn second_order() -> NativeController {
        NativeController::law("2nd order")
    }

    /// Garrard and Jordan's third-order law.
    #[staticmethod]
    fn third_order() -> NativeController {
        NativeController::law("3rd order")
    }

    /// The adaptive critic's policy from the JSON text of its policy file.
    #[staticmethod]
    fn from_policy_json(text: &str) -> PyResult<NativeController> {
        let file = ac_train::PolicyFile::from_json(text)
            .map_err(|e| PyValueError::new_err(e.to_string()))?;
        let policy =
            ac_train::Policy::from_file(file).map_err(|e| PyValueError::new_err(e.to_string()))?;
        Ok(NativeController::adaptive_critic(policy))
    }

    fn __reduce__<'py>(
        &self,
        py: Python<'py>,
    ) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyTuple>)> {
        let ty = py.get_type::<NativeController>();
        Ok(match &self.kind {
            Kind::Law(name) => {
                let ctor = match *name {
                    "linear" => "linear",
                    "2nd order" => "second_order",
                    _ => "third_order",
                };
                (ty.getattr(ctor)?, PyTuple::empty(py))
            }
            Kind::AdaptiveCritic(json) => (
                ty.getattr("from_policy_json")?,
                PyTuple::new(py, [&**json])?,
            ),
        })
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
        if let Some(bad) = state.iter().find(|v| !v.is_finite()) {
            return Err(PyValueError::new_err(format!(
                "state {state:?}: {bad} is not a finite number"
            )));
        }
        Ok(self.inner.command(&state_from(&state)))
    }

    /// Actions in the env's units (command / limit, clipped to [-1, 1]) for a batch of
    /// observations `(n, 3)` or `(n, 4)`, float32 or float64 (n may be 0); returns
    /// `(n, 1)` float32.
    fn actions<'py>(
        &self,
        py: Python<'py>,
        obs: &Bound<'py, PyAny>,
        elevator_limit_rad: f64,
    ) -> PyResult<Bound<'py, PyArray2<f32>>> {
        let n = checked_batch(obs, elevator_limit_rad)?;
        let c = self.controller();
        let mut out = vec![0f32; n];
        if let Ok(a) = obs.cast::<PyArrayDyn<f32>>() {
            fill_actions(a, elevator_limit_rad, &mut out, "the law", |_, x| {
                c.command(x)
            })?;
        } else if let Ok(a) = obs.cast::<PyArrayDyn<f64>>() {
            fill_actions(a, elevator_limit_rad, &mut out, "the law", |_, x| {
                c.command(x)
            })?;
        }
        let arr = numpy::ndarray::Array2::from_shape_vec((n, 1), out)
            .expect("one action per observation");
        Ok(PyArray2::from_owned_array(py, arr))
    }

    fn __repr__(&self) -> String {
        format!("NativeController({:?})", self.inner.name())
    }
}

/// The number of observations of a batch `(n, 3)` or `(n, 4)`, float32 or float64, for
/// a positive finite elevator limit; else the error that names what is wrong.
pub(crate) fn checked_batch(obs: &Bound<'_, PyAny>, elevator_limit_rad: f64) -> PyResult<usize> {
    let shape: Vec<usize> = if let Ok(a) = obs.cast::<PyArrayDyn<f32>>() {
        a.shape().to_vec()
    } else if let Ok(a) = obs.cast::<PyArrayDyn<f64>>() {
        a.shape().to_vec()
    } else {
        return Err(PyTypeError::new_err(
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
    Ok(shape[0])
}
