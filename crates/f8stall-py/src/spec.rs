//! `Spec`: an `f8_plant::spec::EnvSpec` seen from Python. Overrides arrive as a JSON
//! object so that Rust, not Python, validates every value.

use f8_plant::spec::BUILTIN_SPEC_SOURCES;
use f8_plant::{EnvSpec, PlantState};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

#[pyclass(module = "f8stall._native", frozen)]
#[derive(Clone)]
pub struct Spec {
    pub inner: EnvSpec,
}

fn value_error(e: f8_plant::SpecError) -> PyErr {
    PyValueError::new_err(e.to_string())
}

#[pymethods]
impl Spec {
    /// The built-in spec `id` (one of `builtin_spec_ids()`).
    #[staticmethod]
    fn builtin(id: &str) -> PyResult<Spec> {
        EnvSpec::builtin(id)
            .map(|inner| Spec { inner })
            .map_err(value_error)
    }

    /// A spec from the text of an `envs/*.toml` file.
    #[staticmethod]
    fn from_toml(text: &str) -> PyResult<Spec> {
        EnvSpec::from_toml_str(text)
            .map(|inner| Spec { inner })
            .map_err(value_error)
    }

    /// This spec with top-level keys replaced by those of a JSON object.
    fn with_overrides(&self, overrides_json: &str) -> PyResult<Spec> {
        self.inner
            .with_overrides_json(overrides_json)
            .map(|inner| Spec { inner })
            .map_err(value_error)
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
    #[getter]
    fn max_episode_steps(&self) -> usize {
        self.inner.max_episode_steps()
    }
    /// 3, or 4 with a lagged actuator (its position is then a state).
    #[getter]
    fn state_dim(&self) -> usize {
        self.inner.plant().state_dim()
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
    let lag = spec.elevator().has_lag();
    let ok_len = values.len() == 3 || (lag && values.len() == 4);
    if !ok_len {
        let expected = if lag {
            "3 values [alpha, theta, q] or 4 [alpha, theta, q, elevator]"
        } else {
            "3 values [alpha, theta, q]"
        };
        return Err(PyValueError::new_err(format!(
            "state {values:?} has {} values: expected {expected} (rad, rad, rad/s)",
            values.len()
        )));
    }
    if let Some(bad) = values.iter().find(|v| !v.is_finite()) {
        return Err(PyValueError::new_err(format!(
            "state {values:?}: {bad} is not a finite number"
        )));
    }
    let mut state = PlantState::new(values[0], values[1], values[2], 0.0);
    if values.len() == 4 {
        let limit = spec.elevator_limit_deg.to_radians();
        if values[3].abs() > limit {
            return Err(PyValueError::new_err(format!(
                "state {values:?}: elevator {} rad is past the limit {limit} rad ({} deg)",
                values[3], spec.elevator_limit_deg
            )));
        }
        state[3] = values[3];
    }
    if spec.divergence.diverged(&state) {
        let d = &spec.divergence;
        return Err(PyValueError::new_err(format!(
            "state {values:?} is past the divergence bound of {} (|alpha| <= {} deg, |theta| <= {} deg, |q| <= {} deg/s)",
            spec.id, d.alpha_deg, d.theta_deg, d.pitch_rate_deg_s
        )));
    }
    Ok(state)
}
