//! `EnvCore`: `f8_plant::env::Env` for Python. Each method converts its arguments,
//! calls the core, and converts the answer; the rules live in `f8-plant`.

use std::collections::VecDeque;

use f8_plant::env::Env;
use numpy::PyArray1;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyTuple};
use serde::{Deserialize, Serialize};

use crate::action;
use crate::errors::env_error;
use crate::metrics::{add_metrics, metrics_dict};
use crate::spec::{plant_state, Spec};

/// Recent samples of alpha and elevator (deg) for rendering.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
struct Trace {
    len: usize,
    alpha_deg: VecDeque<f32>,
    elevator_deg: VecDeque<f32>,
}

impl Trace {
    fn clear(&mut self) {
        self.alpha_deg.clear();
        self.elevator_deg.clear();
    }

    fn push(&mut self, env: &Env) {
        if self.len == 0 {
            return;
        }
        if self.alpha_deg.len() == self.len {
            self.alpha_deg.pop_front();
            self.elevator_deg.pop_front();
        }
        self.alpha_deg.push_back(env.state()[0].to_degrees() as f32);
        self.elevator_deg
            .push_back(env.elevator_rad().to_degrees() as f32);
    }
}

#[pyclass(module = "f8stall._native")]
#[derive(Serialize, Deserialize)]
pub struct EnvCore {
    env: Env,
    trace: Trace,
}

/// The most trace samples kept (a render window is a few hundred pixels wide).
const MAX_TRACE: usize = 100_000;

impl EnvCore {
    fn obs<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f32>> {
        let mut buf = [0f32; 4];
        self.env.observe(&mut buf);
        PyArray1::from_slice(py, &buf[..self.env.rules().obs_dim])
    }
}

#[pymethods]
impl EnvCore {
    /// `trace_len`: how many recent samples of alpha and elevator to keep for
    /// rendering (0: none).
    #[new]
    #[pyo3(signature = (spec, trace_len = 0))]
    fn new(spec: &Spec, trace_len: usize) -> PyResult<EnvCore> {
        if trace_len > MAX_TRACE {
            return Err(pyo3::exceptions::PyValueError::new_err(format!(
                "trace_len = {trace_len}: at most {MAX_TRACE}"
            )));
        }
        Ok(EnvCore {
            env: Env::new(&spec.inner),
            trace: Trace {
                len: trace_len,
                ..Trace::default()
            },
        })
    }

    /// Start an episode at `state` (see `plant_state`), truncating after `max_steps`
    /// steps too (None: at the horizon only), on the plant of `episode_seed` (a spec
    /// with robustness tables; 0 when None); returns the observation.
    #[pyo3(signature = (state, max_steps = None, episode_seed = None))]
    fn reset<'py>(
        &mut self,
        py: Python<'py>,
        state: Vec<f64>,
        max_steps: Option<usize>,
        episode_seed: Option<u64>,
    ) -> PyResult<Bound<'py, PyArray1<f32>>> {
        let s = plant_state(self.env.spec(), &state)?;
        self.env.set_max_steps(max_steps).map_err(env_error)?;
        self.env.reset_seeded(s, episode_seed.unwrap_or(0));
        self.trace.clear();
        self.trace.push(&self.env);
        Ok(self.obs(py))
    }

    /// `(obs, reward, terminated, truncated, info)`.
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        action: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyTuple>> {
        let a = action::scalar(action)?;
        let t = self.env.step(a).map_err(env_error)?;
        self.trace.push(&self.env);
        let info = PyDict::new(py);
        info.set_item(
            pyo3::intern!(py, "elevator_deg"),
            t.elevator_rad.to_degrees(),
        )?;
        info.set_item(pyo3::intern!(py, "altitude_m"), self.env.altitude_m())?;
        if t.terminated || t.truncated {
            add_metrics(&info, &self.env.metrics().map_err(env_error)?)?;
        }
        (self.obs(py), t.reward, t.terminated, t.truncated, info).into_pyobject(py)
    }

    /// The plant state `[alpha, theta, q, elevator]` in float64 (rad, rad, rad/s,
    /// rad; with the ideal actuator the last is the last applied command).
    #[getter]
    fn state<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, self.env.state().as_slice())
    }

    /// The plant the episode drew (`{seed, coefficients, fault}`) as JSON; None for a
    /// spec without robustness tables or before a reset.
    fn plant_json(&self) -> Option<String> {
        self.env
            .plant_draw()
            .map(|d| serde_json::to_string(d).expect("a draw always serialises"))
    }

    /// The state as the agent measures it (the plant state without sensors).
    #[getter]
    fn observed_state<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, self.env.observed_state().as_slice())
    }

    /// The protocol metrics of the episode so far (RuntimeError before a reset).
    fn metrics<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        metrics_dict(py, &self.env.metrics().map_err(env_error)?)
    }

    /// Recent `(alpha_deg, elevator_deg)` samples, oldest first.
    fn trace<'py>(
        &self,
        py: Python<'py>,
    ) -> (Bound<'py, PyArray1<f32>>, Bound<'py, PyArray1<f32>>) {
        let a: Vec<f32> = self.trace.alpha_deg.iter().copied().collect();
        let e: Vec<f32> = self.trace.elevator_deg.iter().copied().collect();
        (PyArray1::from_vec(py, a), PyArray1::from_vec(py, e))
    }

    /// The observation Box's upper bound (the lower is its negative).
    #[getter]
    fn obs_high<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f32>> {
        let r = self.env.rules();
        PyArray1::from_slice(py, &r.obs_high[..r.obs_dim])
    }

    #[getter]
    fn elevator_deg(&self) -> f64 {
        self.env.elevator_rad().to_degrees()
    }

    #[getter]
    fn altitude_m(&self) -> f64 {
        self.env.altitude_m()
    }

    /// Env steps taken in this episode.
    #[getter]
    fn steps(&self) -> usize {
        self.env.steps()
    }

    /// Env steps in the horizon.
    #[getter]
    fn horizon_steps(&self) -> usize {
        self.env.horizon_steps()
    }

    /// The undiscounted return of the episode so far.
    #[getter]
    fn episode_return(&self) -> f64 {
        self.env.episode_return()
    }

    /// The whole core as JSON (floats round-trip exactly): pickling and copies.
    fn to_json(&self) -> String {
        serde_json::to_string(self).expect("an env core always serialises")
    }

    #[staticmethod]
    fn from_json(text: &str) -> PyResult<EnvCore> {
        serde_json::from_str(text).map_err(|e| {
            pyo3::exceptions::PyValueError::new_err(format!("malformed env core state: {e}"))
        })
    }

    fn __reduce__<'py>(
        &self,
        py: Python<'py>,
    ) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyTuple>)> {
        let rebuild = py.get_type::<EnvCore>().getattr("from_json")?;
        Ok((rebuild, PyTuple::new(py, [self.to_json()])?))
    }
}
