//! `AdaptingController`: the adaptive critic's policy adapting online
//! (`ac_train::AdaptingPolicy`) for Python, one controller per row of the observation
//! batches it is given, each reset at its row's episode start.

use std::path::PathBuf;
use std::sync::{Arc, Mutex};

use ac_train::{AdaptConfig, AdaptingPolicy};
use f8_plant::StatefulController;
use numpy::{PyArray2, PyArrayDyn};
use pyo3::exceptions::{PyFileNotFoundError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyTuple;

use crate::controller::{checked_batch, fill_actions};
use crate::spec::Spec;

#[pyclass(module = "f8stall._native", frozen)]
pub struct AdaptingController {
    prototype: AdaptingPolicy,
    /// The controller of each row of the last batch.
    rows: Mutex<Vec<AdaptingPolicy>>,
    /// What a pickle rebuilds it from: the policy file's JSON and the adaptation's.
    policy_json: Arc<str>,
    adaptation_json: String,
}

impl AdaptingController {
    pub fn new(policy: &ac_train::Policy, config: AdaptConfig) -> PyResult<AdaptingController> {
        let prototype = AdaptingPolicy::new(policy, config)
            .map_err(|e| PyValueError::new_err(e.to_string()))?;
        Ok(AdaptingController {
            prototype,
            rows: Mutex::new(Vec::new()),
            policy_json: policy.file().to_json().into(),
            adaptation_json: serde_json::to_string(&config).expect("a config serialises"),
        })
    }

    /// A fresh controller (the trained networks, the prior model) for a native flight.
    pub fn prototype(&self) -> &AdaptingPolicy {
        &self.prototype
    }
}

fn config_from(adaptation: Option<&str>) -> PyResult<AdaptConfig> {
    match adaptation {
        None => Ok(AdaptConfig::default()),
        Some(text) => {
            AdaptConfig::from_json(text).map_err(|e| PyValueError::new_err(e.to_string()))
        }
    }
}

#[pymethods]
impl AdaptingController {
    /// From the JSON text of a policy file and of the adaptation's parameters (None:
    /// the defaults).
    #[staticmethod]
    #[pyo3(signature = (text, adaptation = None))]
    fn from_policy_json(text: &str, adaptation: Option<&str>) -> PyResult<AdaptingController> {
        let file = ac_train::PolicyFile::from_json(text)
            .map_err(|e| PyValueError::new_err(e.to_string()))?;
        let policy =
            ac_train::Policy::from_file(file).map_err(|e| PyValueError::new_err(e.to_string()))?;
        AdaptingController::new(&policy, config_from(adaptation)?)
    }

    fn __reduce__<'py>(
        &self,
        py: Python<'py>,
    ) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyTuple>)> {
        let ty = py.get_type::<AdaptingController>();
        Ok((
            ty.getattr("from_policy_json")?,
            PyTuple::new(py, [&*self.policy_json, self.adaptation_json.as_str()])?,
        ))
    }

    #[getter]
    fn name(&self) -> &str {
        self.prototype.name()
    }

    /// The adaptation's parameters, as JSON.
    #[getter]
    fn adaptation(&self) -> &str {
        &self.adaptation_json
    }

    /// Forget every row's episode.
    fn reset(&self) {
        self.rows.lock().expect("not poisoned").clear();
    }

    /// Actions in the env's units (command / limit, clipped to [-1, 1]) for a batch of
    /// observations `(n, 3)` or `(n, 4)`, row i by its own controller, reset first
    /// where `episode_start[i]` (a new row count resets them all); returns `(n, 1)`
    /// float32.
    #[pyo3(signature = (obs, elevator_limit_rad, episode_start = None))]
    fn actions<'py>(
        &self,
        py: Python<'py>,
        obs: &Bound<'py, PyAny>,
        elevator_limit_rad: f64,
        episode_start: Option<Vec<bool>>,
    ) -> PyResult<Bound<'py, PyArray2<f32>>> {
        let n = checked_batch(obs, elevator_limit_rad)?;
        if let Some(s) = &episode_start {
            if s.len() != n {
                return Err(PyValueError::new_err(format!(
                    "episode_start has {} entries for {n} observations",
                    s.len()
                )));
            }
        }
        let mut rows = self.rows.lock().expect("not poisoned");
        if rows.len() != n {
            rows.clear();
            rows.resize(n, self.prototype.clone());
        }
        if let Some(s) = &episode_start {
            for (c, &start) in rows.iter_mut().zip(s) {
                if start {
                    c.reset();
                }
            }
        }
        let mut out = vec![0f32; n];
        if let Ok(a) = obs.cast::<PyArrayDyn<f32>>() {
            fill_actions(a, elevator_limit_rad, &mut out, "the controller", |i, x| {
                rows[i].command(x)
            })?;
        } else if let Ok(a) = obs.cast::<PyArrayDyn<f64>>() {
            fill_actions(a, elevator_limit_rad, &mut out, "the controller", |i, x| {
                rows[i].command(x)
            })?;
        }
        let arr = numpy::ndarray::Array2::from_shape_vec((n, 1), out)
            .expect("one action per observation");
        Ok(PyArray2::from_owned_array(py, arr))
    }

    fn __repr__(&self) -> String {
        format!("AdaptingController({:?})", self.prototype.name())
    }
}

/// `(controller, spec)` of the policy file at `path`, adapting online with the
/// parameters of the JSON object `adaptation` (None: the defaults); the errors as
/// `load_policy`'s, and a bad parameter a `ValueError` naming it.
#[pyfunction]
#[pyo3(signature = (path, allow_incomplete = false, adaptation = None))]
pub fn load_adapting_policy(
    path: PathBuf,
    allow_incomplete: bool,
    adaptation: Option<&str>,
) -> PyResult<(AdaptingController, Spec)> {
    if !path.exists() {
        return Err(PyFileNotFoundError::new_err(format!(
            "no policy file at {}",
            path.display()
        )));
    }
    let config = config_from(adaptation)?;
    let policy = ac_train::Policy::load_with(&path, allow_incomplete)
        .map_err(|e| PyValueError::new_err(e.to_string()))?;
    let spec = Spec {
        inner: policy.spec().clone(),
    };
    Ok((AdaptingController::new(&policy, config)?, spec))
}
