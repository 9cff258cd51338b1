//! `Spec`: an `f8_plant::spec::EnvSpec` seen from Python. Overrides arrive as a JSON
//! object so that Rust, not Python, validates every value.

use f8_plant::spec::BUILTIN_SPEC_SOURCES;
use f8_plant::{EnvSpec, PlantState};
use pyo3::prelude::*;
use pyo3::types::PyTuple;

use crate::errors::{spec_error, state_error};

#[pyclass(module = "f8stall._native", frozen)]
#[derive(Clone)]
pub struct Spec {
    pub inner: EnvSpec,
}

#[pymethods]
impl Spec {
    /// The built-in spec `id` (one of `builtin_spec_ids()`).
    #[staticmethod]
    fn builtin(id: &str) -> PyResult<Spec> {
        EnvSpec::builtin(id)
            .map(|inner| Spec { inner })
            .map_err(spec_error)
    }

    /// A spec from the text of an `envs/*.toml` file.
    #[staticmethod]
    fn from_toml(text: &str) -> PyResult<Spec> {
        EnvSpec::from_toml_str(text)
            .map(|inner| Spec { inner })
            .map_err(spec_error)
    }

    /// This spec with top-level keys replaced by those of a JSON object.
    fn with_overrides(&self, overrides_json: &str) -> PyResult<Spec> {
        self.inner
            .with_overrides_json(overrides_json)
            .map(|inner| Spec { inner })
            .map_err(spec_error)
    }

    /// A spec from `to_json()`'s text, checked as a file is.
    #[staticmethod]
    fn from_json(text: &str) -> PyResult<Spec> {
        EnvSpec::from_json_str(text)
            .map(|inner| Spec { inner })
            .map_err(spec_error)
    }

    /// Pickles as its JSON text.
    fn __reduce__<'py>(
        &self,
        py: Python<'py>,
    ) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyTuple>)> {
        let rebuild = py.get_type::<Spec>().getattr("from_json")?;
        Ok((rebuild, PyTuple::new(py, [self.to_json()])?))
    }

    fn __eq__(&self, other: &Spec) -> bool {
        self.inner == other.inner
    }

    fn to_json(&self) -> String {
        serde_json::to_string(&self.inner).expect("a spec always serialises")
    }

    fn to_toml(&self) -> String {
        self.inner.to_toml_string()
    }

    #[getter]
    fn id(&self) -> &str {
        &self.inner.id
    }
    #[getter]
    fn description(&self) -> &str {
        &self.inner.description
    }
    #[getter]
    fn model(&self) -> &'static str {
        self.inner.model.name()
    }
    #[getter]
    fn dt_s(&self) -> f64 {
        self.inner.dt_s
    }
    #[getter]
    fn substeps(&self) -> u32 {
        self.inner.substeps
    }
    /// Control intervals of `dt_s` one env step holds the command over.
    #[getter]
    fn action_repeat(&self) -> u32 {
        self.inner.action_repeat
    }
    #[getter]
    fn horizon_s(&self) -> f64 {
        self.inner.horizon_s
    }
    #[getter]
    fn elevator_limit_deg(&self) -> f64 {
        self.inner.elevator_limit_deg
    }
    #[getter]
    fn divergence_penalty(&self) -> f64 {
        self.inner.divergence_penalty
    }
    /// Env steps in the horizon (`horizon_s / (dt_s * action_repeat)`, rounded up).
    #[getter]
    fn max_episode_steps(&self) -> usize {
        self.inner.horizon_steps()
    }
    /// Control intervals of `dt_s` in the horizon.
    #[getter]
    fn horizon_intervals(&self) -> usize {
        self.inner.max_episode_steps()
    }
    /// 3, or 4 with a lagged actuator (its position is then a state).
    #[getter]
    fn state_dim(&self) -> usize {
        self.inner.plant().state_dim()
    }
    /// Some robustness table is given: each episode draws its plant from a seed.
    #[getter]
    fn stochastic(&self) -> bool {
        self.inner.is_stochastic()
    }
    #[getter]
    fn has_lag(&self) -> bool {
        self.inner.elevator().has_lag()
    }
    /// `(low, high)` of the initial alpha, theta (deg) and pitch rate (deg/s).
    #[getter]
    fn initial_state_deg(&self) -> ([f64; 3], [f64; 3]) {
        let s = &self.inner.initial_state;
        (
            [s.alpha_deg[0], s.theta_deg[0], s.pitch_rate_deg_s[0]],
            [s.alpha_deg[1], s.theta_deg[1], s.pitch_rate_deg_s[1]],
        )
    }
    /// Divergence bounds on |alpha|, |theta| (rad) and |q| (rad/s).
    #[getter]
    fn divergence_bounds_rad(&self) -> [f64; 3] {
        let b = self.inner.divergence.bounds_rad();
        [b[0], b[1], b[2]]
    }

    fn __repr__(&self) -> String {
        format!("Spec({})", self.to_json())
    }
}

/// The ids of the specs shipped inside the extension.
#[pyfunction]
pub fn builtin_spec_ids() -> Vec<&'static str> {
    BUILTIN_SPEC_SOURCES.iter().map(|(id, _)| *id).collect()
}

/// A plant state from `[alpha, theta, q]` (rad, rad, rad/s), or with a lagged
/// actuator optionally `[alpha, theta, q, elevator]`; checked against the spec.
pub fn plant_state(spec: &EnvSpec, values: &[f64]) -> PyResult<PlantState> {
    f8_plant::env::initial_state(spec, values).map_err(state_error)
}
