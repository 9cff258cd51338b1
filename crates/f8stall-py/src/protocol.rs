//! The stall-recovery protocol and the envelope search of `f8-plant` for Python: a
//! `NativeController` is flown natively (GIL released), any other policy with an
//! SB3-style `predict` through the same batched flights, its actions from the
//! observations the env shows.

use f8_plant::env::{fly_batch_seeded, BatchPolicy, ControllerPolicy, FlyError, PolicyInput};
use f8_plant::{Criterion, EnvelopeOptions, PlantState, StatefulPolicy};
use numpy::{PyArray1, PyArray2};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

use crate::action;
use crate::adapt::AdaptingController;
use crate::controller::NativeController;
use crate::errors::{env_error, envelope_error};
use crate::metrics::{flight_dict, metrics_dict};
use crate::spec::{plant_state, Spec};

/// A Python object with `predict(obs, state=, episode_start=, deterministic=True)`,
/// flown in batches: one observation `(d,)` when a single flight is flown (as an
/// env would give it), `(n, d)` for more.
pub(crate) struct PyPolicy<'py> {
    policy: Bound<'py, PyAny>,
    state: Py<PyAny>,
    actions: Vec<f64>,
}

impl<'py> PyPolicy<'py> {
    pub(crate) fn new(policy: Bound<'py, PyAny>) -> PyResult<PyPolicy<'py>> {
        if !policy.hasattr("predict")? {
            return Err(pyo3::exceptions::PyTypeError::new_err(format!(
                "policy {} has no predict(observation, state=None, episode_start=None, \
                 deterministic=True): give an SB3 model, an f8stall policy or an object with one",
                f8_plant::spec::cut(&policy.repr()?.to_string())
            )));
        }
        let py = policy.py();
        Ok(PyPolicy {
            policy,
            state: py.None(),
            actions: Vec::new(),
        })
    }
}

impl BatchPolicy for PyPolicy<'_> {
    type Error = PyErr;

    fn commands(&mut self, input: &PolicyInput<'_>, out: &mut [f64]) -> PyResult<()> {
        let py = self.policy.py();
        let (n, d) = (input.states.len(), input.obs_dim);
        let obs = numpy::ndarray::Array2::from_shape_vec((n, d), input.observations.to_vec())
            .expect("n rows of obs_dim");
        let starts = PyArray1::from_slice(py, input.episode_start);
        let obs_py = if n == 1 {
            PyArray2::from_owned_array(py, obs).call_method1("reshape", (d,))?
        } else {
            PyArray2::from_owned_array(py, obs).into_any()
        };
        let kwargs = PyDict::new(py);
        kwargs.set_item("state", self.state.bind(py))?;
        kwargs.set_item("episode_start", starts)?;
        kwargs.set_item("deterministic", true)?;
        let answer = self
            .policy
            .call_method("predict", (obs_py,), Some(&kwargs))?;
        let (actions, state): (Bound<'_, PyAny>, Bound<'_, PyAny>) =
            answer.extract().map_err(|_| {
                PyValueError::new_err("predict() must return (action, state), as SB3's does")
            })?;
        self.state = state.unbind();
        self.actions.resize(n, 0.0);
        action::batch(&actions, &mut self.actions)?;
        for (i, ((c, &a), &flying)) in out
            .iter_mut()
            .zip(&self.actions)
            .zip(input.flying)
            .enumerate()
        {
            if !flying {
                *c = 0.0;
                continue;
            }
            if !a.is_finite() {
                return Err(PyValueError::new_err(format!(
                    "predict() gave action {a} for flight {i}: actions must be finite"
                )));
            }
            *c = input.rules.command(a);
        }
        Ok(())
    }
}

pub(crate) fn fly_error(e: FlyError<PyErr>) -> PyErr {
    match e {
        FlyError::Policy(e) => e,
        FlyError::Env(e) => env_error(e),
    }
}

pub(crate) fn never(e: FlyError<std::convert::Infallible>) -> PyErr {
    match e {
        FlyError::Policy(never) => match never {},
        FlyError::Env(e) => env_error(e),
    }
}

fn initial_states(spec: &Spec, states: Vec<Vec<f64>>) -> PyResult<Vec<PlantState>> {
    states.iter().map(|s| plant_state(&spec.inner, s)).collect()
}

/// The protocol's metrics and `return` for `policy` (a `NativeController` or any
/// object with `predict`) from each of `states`: a list of dicts. `seeds`: flight k
/// on the plant of episode seed `seeds[k]` (a spec with robustness tables; all 0 when
/// None).
#[pyfunction]
#[pyo3(signature = (spec, policy, states, seeds = None))]
pub fn run_protocol<'py>(
    py: Python<'py>,
    spec: &Spec,
    policy: &Bound<'py, PyAny>,
    states: Vec<Vec<f64>>,
    seeds: Option<Vec<u64>>,
) -> PyResult<Bound<'py, PyList>> {
    let seeds = seeds.unwrap_or_default();
    if !seeds.is_empty() && seeds.len() != states.len() {
        return Err(PyValueError::new_err(format!(
            "{} seeds for {} states: one each, or none",
            seeds.len(),
            states.len()
        )));
    }
    let initial = initial_states(spec, states)?;
    let flights = if let Ok(c) = policy.cast::<NativeController>() {
        let c = c.get().clone();
        let spec = &spec.inner;
        py.detach(|| {
            fly_batch_seeded(
                spec,
                &initial,
                &seeds,
                &mut ControllerPolicy(c.controller()),
            )
        })
        .map_err(never)?
    } else if let Ok(a) = policy.cast::<AdaptingController>() {
        let mut flown = StatefulPolicy::new(a.get().prototype().clone());
        let spec = &spec.inner;
        py.detach(|| fly_batch_seeded(spec, &initial, &seeds, &mut flown))
            .map_err(never)?
    } else {
        fly_batch_seeded(
            &spec.inner,
            &initial,
            &seeds,
            &mut PyPolicy::new(policy.clone())?,
        )
        .map_err(fly_error)?
    };
    let out = PyList::empty(py);
    for f in &flights {
        out.append(flight_dict(py, f)?)?;
    }
    Ok(out)
}

/// The metrics and the time history: a dict of arrays `t_s, alpha, theta, q,
/// elevator_rad, altitude_m, cost` (one sample per env step and the final state).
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

/// The envelope search's options, checked against `spec`.
fn search_options(
    spec: &Spec,
    max_alpha0_deg: f64,
    scan_step_deg: f64,
    resolution_deg: f64,
    criterion: &str,
) -> PyResult<EnvelopeOptions> {
    let options = EnvelopeOptions {
        max_alpha0_deg,
        scan_step_deg,
        resolution_deg,
        criterion: Criterion::from_name(criterion).map_err(envelope_error)?,
    };
    options.validate(&spec.inner).map_err(envelope_error)?;
    Ok(options)
}

/// The recovery envelope (see `f8_plant::envelope_of`) of `policy` (a
/// `NativeController` or any object with `predict`) under `criterion` ("strict",
/// "practical" or "no_departure"): `{alpha0_deg, first_failure_deg, islands_deg,
/// criterion}`.
#[pyfunction]
#[pyo3(signature = (spec, policy, max_alpha0_deg = 45.0, scan_step_deg = 0.05, resolution_deg = 0.01, criterion = "strict"))]
pub fn envelope<'py>(
    py: Python<'py>,
    spec: &Spec,
    policy: &Bound<'py, PyAny>,
    max_alpha0_deg: f64,
    scan_step_deg: f64,
    resolution_deg: f64,
    criterion: &str,
) -> PyResult<Bound<'py, PyDict>> {
    let options = search_options(
        spec,
        max_alpha0_deg,
        scan_step_deg,
        resolution_deg,
        criterion,
    )?;
    let e = if let Ok(c) = policy.cast::<NativeController>() {
        let c = c.get().clone();
        let s = &spec.inner;
        py.detach(|| f8_plant::envelope_of(s, &mut ControllerPolicy(c.controller()), &options))
            .map_err(never)?
    } else if let Ok(a) = policy.cast::<AdaptingController>() {
        let mut flown = StatefulPolicy::new(a.get().prototype().clone());
        let s = &spec.inner;
        py.detach(|| f8_plant::envelope_of(s, &mut flown, &options))
            .map_err(never)?
    } else {
        f8_plant::envelope_of(&spec.inner, &mut PyPolicy::new(policy.clone())?, &options)
            .map_err(fly_error)?
    };
    let d = PyDict::new(py);
    d.set_item("alpha0_deg", e.alpha0_deg)?;
    d.set_item("first_failure_deg", e.first_failure_deg)?;
    d.set_item("islands_deg", e.islands_deg)?;
    d.set_item("criterion", e.criterion.name())?;
    Ok(d)
}

/// The recovery envelope on the plant of each of `seeds` (see
/// `f8_plant::robust::envelope`): `{plants: [{seed, alpha0_deg, first_failure_deg,
/// islands_deg}], median_deg, p5_deg, alpha0_deg, recovery_probability, criterion}`.
#[pyfunction]
#[pyo3(signature = (spec, policy, seeds, max_alpha0_deg = 45.0, scan_step_deg = 0.25, resolution_deg = 0.01, criterion = "practical"))]
#[allow(clippy::too_many_arguments)]
pub fn robust_envelope<'py>(
    py: Python<'py>,
    spec: &Spec,
    policy: &Bound<'py, PyAny>,
    seeds: Vec<u64>,
    max_alpha0_deg: f64,
    scan_step_deg: f64,
    resolution_deg: f64,
    criterion: &str,
) -> PyResult<Bound<'py, PyDict>> {
    let options = search_options(
        spec,
        max_alpha0_deg,
        scan_step_deg,
        resolution_deg,
        criterion,
    )?;
    let s = &spec.inner;
    let r = if let Ok(c) = policy.cast::<NativeController>() {
        let c = c.get().clone();
        py.detach(|| {
            f8_plant::robust::envelope::robust_envelope_of(
                s,
                &mut ControllerPolicy(c.controller()),
                &seeds,
                &options,
            )
        })
        .map_err(never)?
    } else if let Ok(a) = policy.cast::<AdaptingController>() {
        let mut flown = StatefulPolicy::new(a.get().prototype().clone());
        py.detach(|| {
            f8_plant::robust::envelope::robust_envelope_of(s, &mut flown, &seeds, &options)
        })
        .map_err(never)?
    } else {
        f8_plant::robust::envelope::robust_envelope_of(
            s,
            &mut PyPolicy::new(policy.clone())?,
            &seeds,
            &options,
        )
        .map_err(fly_error)?
    };
    let plants = PyList::empty(py);
    for p in &r.plants {
        let d = PyDict::new(py);
        d.set_item("seed", p.seed)?;
        d.set_item("alpha0_deg", p.envelope.alpha0_deg)?;
        d.set_item("first_failure_deg", p.envelope.first_failure_deg)?;
        d.set_item("islands_deg", p.envelope.islands_deg.clone())?;
        plants.append(d)?;
    }
    let d = PyDict::new(py);
    d.set_item("criterion", options.criterion.name())?;
    d.set_item("median_deg", r.median_deg)?;
    d.set_item("p5_deg", r.p5_deg)?;
    d.set_item("plants", plants)?;
    d.set_item("alpha0_deg", PyArray1::from_vec(py, r.alpha0_deg))?;
    d.set_item(
        "recovery_probability",
        PyArray1::from_vec(py, r.recovery_probability),
    )?;
    Ok(d)
}
