//! `VectorCore`: `f8_plant::env::VectorEnv` for Python. The core writes a step's
//! outputs straight into numpy arrays (recycled when nobody holds them: `outputs`);
//! the GIL is released while a large vector steps.

use f8_plant::env::{Autoreset, Ending, StepViews, VectorEnv};
use f8_plant::PlantState;
use std::mem::MaybeUninit;

use numpy::ndarray::{ArrayViewMut1, ArrayViewMut2};
use numpy::{PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray2, PyReadonlyArray3};
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyTuple};
use pyo3::{PyTraverseError, PyVisit};

use crate::action;
use crate::errors::env_error;
use crate::metrics::{MASKED_METRIC_NAMES, METRIC_NAMES};
use crate::outputs::{Outputs, Recycler};
use crate::spec::{plant_state, Spec};

/// Sub-envs from which a step releases the GIL: below, releasing and taking it back
/// costs more than the step.
const DETACH_FROM: usize = 256;

#[pyclass(module = "f8stall._native")]
pub struct VectorCore {
    env: VectorEnv,
    actions: Vec<f64>,
    recycler: Recycler,
    /// `step_whole`'s refill of emptied queues (Python's draws).
    refill: Option<Py<PyAny>>,
}

fn autoreset_from(name: &str) -> PyResult<Autoreset> {
    match name {
        "NextStep" => Ok(Autoreset::NextStep),
        "SameStep" => Ok(Autoreset::SameStep),
        "Disabled" => Ok(Autoreset::Disabled),
        other => Err(PyValueError::new_err(format!(
            "autoreset mode {:?}: expected \"NextStep\", \"SameStep\" or \"Disabled\" (gymnasium.vector.AutoresetMode)",
            f8_plant::spec::cut(other)
        ))),
    }
}

/// A view of a new array's memory as slots to write.
///
/// # Safety
/// `array` is C-contiguous and aligned with `n` elements, and no other view of its
/// memory lives while the returned one does.
unsafe fn slots1<'a, T: numpy::Element>(
    array: &'a Bound<'_, PyArray1<T>>,
    n: usize,
) -> ArrayViewMut1<'a, MaybeUninit<T>> {
    // SAFETY: as the caller promises.
    unsafe { ArrayViewMut1::from_shape_ptr(n, array.data() as *mut MaybeUninit<T>) }
}

/// `slots1` for an `(n, d)` array.
///
/// # Safety
/// As `slots1`.
unsafe fn slots2<'a, T: numpy::Element>(
    array: &'a Bound<'_, PyArray2<T>>,
    n: usize,
    d: usize,
) -> ArrayViewMut2<'a, MaybeUninit<T>> {
    // SAFETY: as the caller promises.
    unsafe { ArrayViewMut2::from_shape_ptr((n, d), array.data() as *mut MaybeUninit<T>) }
}

/// Sub-envs from which the endings' arrays are zeroed on the pool's threads (the
/// chunks step there from the same size).
const ZERO_IN_PARALLEL_FROM: usize = 2048;

/// An uninitialised N-long array for an endings' column.
fn column<'py, T: numpy::Element>(py: Python<'py>, n: usize) -> Bound<'py, PyArray1<T>> {
    // SAFETY: `endings_dict` zeroes it before anything reads it.
    unsafe { PyArray1::<T>::new(py, n, false) }
}

/// The bytes of `array`.
///
/// # Safety
/// The array was just made, is C-contiguous, and nothing else holds it while the
/// slice lives.
// A mutable slice from a shared borrow, as numpy's own `as_slice_mut` gives: the
// caller's promise, not the borrow, makes it exclusive.
#[allow(clippy::mut_from_ref)]
unsafe fn bytes<'a, T: numpy::Element, D: numpy::ndarray::Dimension>(
    array: &'a Bound<'_, numpy::PyArray<T, D>>,
) -> &'a mut [MaybeUninit<u8>] {
    use numpy::PyUntypedArrayMethods;
    let len = array.len() * std::mem::size_of::<T>();
    // SAFETY: as the caller promises.
    unsafe { std::slice::from_raw_parts_mut(array.data() as *mut MaybeUninit<u8>, len) }
}

/// `array[e.index] = value(e)` for each ending, in an array zeroed already.
fn scatter<'py, T: numpy::Element + Copy>(
    array: Bound<'py, PyArray1<T>>,
    endings: &[Ending],
    value: impl Fn(&Ending) -> T,
) -> Bound<'py, PyAny> {
    // SAFETY: the array was made and zeroed by `endings_dict`, and nothing else holds it.
    let slots = unsafe { array.as_slice_mut() }.expect("a new array is contiguous");
    for e in endings {
        slots[e.index] = value(e);
    }
    array.into_any()
}

/// What ended: `{mask, metrics: {name: N-long array, "_" + name: mask}}`, the metrics
/// already in the batched info's form (each with its mask, in `METRIC_NAMES`' order;
/// `recovery_time_s` NaN where there is none); with `same_step`, also `final_obs` (N,
/// d), `episode_return` and `episode_steps`, which only SAME_STEP's info reports.
///
/// Every array is N long and zero but at the endings, so an ending step of 4096
/// sub-envs zeroes about 300 KB here (480 KB with `same_step`): the arrays a mode does
/// not report are not made, and from `ZERO_IN_PARALLEL_FROM` sub-envs the zeroing runs
/// on the pool's threads with the GIL released.
fn endings_dict<'py>(
    py: Python<'py>,
    n: usize,
    d: usize,
    endings: &[Ending],
    same_step: bool,
) -> PyResult<Bound<'py, PyDict>> {
    let mask = column::<bool>(py, n);
    let flags: [Bound<'py, PyArray1<bool>>; 2] = std::array::from_fn(|_| column(py, n));
    let floats: [Bound<'py, PyArray1<f64>>; 8] = std::array::from_fn(|_| column(py, n));
    let steps = column::<i64>(py, n);
    let whole = same_step.then(|| {
        // SAFETY: as `column`'s.
        let obs = unsafe { PyArray2::<f32>::new(py, [n, d], false) };
        (obs, column::<f64>(py, n), column::<i64>(py, n))
    });
    {
        // SAFETY: every array was made just above, C-contiguous, and nothing else holds
        // them; the slices end with this block, before any array is read.
        let mut buffers = unsafe { vec![bytes(&mask), bytes(&steps)] };
        for a in &flags {
            buffers.push(unsafe { bytes(a) });
        }
        for a in &floats {
            buffers.push(unsafe { bytes(a) });
        }
        if let Some((obs, ret, len)) = &whole {
            buffers.extend(unsafe { [bytes(obs), bytes(ret), bytes(len)] });
        }
        if n >= ZERO_IN_PARALLEL_FROM {
            py.detach(move || f8_plant::env::zero_all(buffers));
        } else {
            for b in buffers {
                b.fill(MaybeUninit::new(0));
            }
        }
    }
    let mask = scatter(mask, endings, |_| true);
    let [recovered, diverged] = flags;
    let [cost, recovery, peak_alpha, above_stall, altitude_loss, peak_elevator, at_limit, final_alpha] =
        floats;
    let columns: [Bound<'py, PyAny>; 11] = [
        scatter(recovered, endings, |e| e.metrics.recovered),
        scatter(diverged, endings, |e| e.metrics.diverged),
        scatter(cost, endings, |e| e.metrics.cost),
        scatter(recovery, endings, |e| {
            e.metrics.recovery_time_s.unwrap_or(f64::NAN)
        }),
        scatter(peak_alpha, endings, |e| e.metrics.peak_alpha_deg),
        scatter(above_stall, endings, |e| e.metrics.time_above_stall_s),
        scatter(altitude_loss, endings, |e| e.metrics.altitude_loss_m),
        scatter(peak_elevator, endings, |e| e.metrics.peak_elevator_deg),
        scatter(at_limit, endings, |e| e.metrics.time_at_elevator_limit_s),
        scatter(steps, endings, |e| e.metrics.steps as i64),
        scatter(final_alpha, endings, |e| e.metrics.final_alpha_deg),
    ];
    let m = PyDict::new(py);
    for (i, values) in columns.into_iter().enumerate() {
        m.set_item(METRIC_NAMES[i], values)?;
        m.set_item(MASKED_METRIC_NAMES[i], &mask)?;
    }
    let out = PyDict::new(py);
    out.set_item(pyo3::intern!(py, "mask"), &mask)?;
    out.set_item(pyo3::intern!(py, "metrics"), m)?;
    let Some((final_obs, ret, len)) = whole else {
        return Ok(out);
    };
    {
        // SAFETY: made and zeroed above; nothing else holds it yet.
        let rows = unsafe { final_obs.as_slice_mut() }.expect("a new array is contiguous");
        for e in endings {
            rows[e.index * d..(e.index + 1) * d].copy_from_slice(&e.final_observation[..d]);
        }
    }
    out.set_item(pyo3::intern!(py, "final_obs"), final_obs)?;
    out.set_item(
        pyo3::intern!(py, "episode_return"),
        scatter(ret, endings, |e| e.episode_return),
    )?;
    out.set_item(
        pyo3::intern!(py, "episode_steps"),
        scatter(len, endings, |e| e.steps as i64),
    )?;
    Ok(out)
}

/// One step's results, before they are packed for Python.
struct StepParts<'py> {
    obs: Bound<'py, PyArray2<f32>>,
    rewards: Bound<'py, PyArray1<f64>>,
    terminated: Bound<'py, PyArray1<bool>>,
    truncated: Bound<'py, PyArray1<bool>>,
    info: Bound<'py, PyDict>,
    /// The sub-envs whose queue of initial states ran empty, if any.
    hungry: Option<Bound<'py, PyArray1<i64>>>,
    /// The dict of `endings_dict`, if some episode ended.
    ended: Option<Bound<'py, PyDict>>,
}

impl VectorCore {
    fn step_parts<'py>(
        &mut self,
        py: Python<'py>,
        actions: &Bound<'py, PyAny>,
    ) -> PyResult<StepParts<'py>> {
        action::batch(actions, &mut self.actions)?;
        let (n, d) = (self.env.num_envs(), self.env.rules().obs_dim);
        let out = self.recycler.outputs(py, n, d);
        // SAFETY: the arrays are C-contiguous, aligned and of these shapes (new, or
        // checked by the recycler), and nothing else holds them, so these are the only
        // views of their memory while the core writes; `MaybeUninit<T>` has `T`'s
        // layout and no validity requirement.
        let views = unsafe {
            let [rewards, elevator_deg, altitude_m] = &out.floats;
            let [terminated, truncated, stepped] = &out.flags;
            StepViews {
                observations: slots2(&out.obs, n, d),
                rewards: slots1(rewards, n),
                terminated: slots1(terminated, n),
                truncated: slots1(truncated, n),
                elevator_deg: slots1(elevator_deg, n),
                altitude_m: slots1(altitude_m, n),
                stepped: slots1(stepped, n),
            }
        };
        let result = if n >= DETACH_FROM {
            let (env, actions) = (&mut self.env, &self.actions);
            py.detach(move || env.step_into(actions, views))
        } else {
            self.env.step_into(&self.actions, views)
        };
        let ends = result.map_err(env_error)?;
        self.recycler.keep(&out);
        let Outputs {
            obs,
            floats: [rewards, ..],
            flags: [terminated, truncated, _],
            info,
        } = out;
        let ended = if ends.endings.is_empty() {
            None
        } else {
            let same_step = self.env.autoreset() == Autoreset::SameStep;
            Some(endings_dict(py, n, d, &ends.endings, same_step)?)
        };
        let hungry = (!ends.hungry.is_empty()).then(|| {
            let hungry: Vec<i64> = ends.hungry.iter().map(|&i| i as i64).collect();
            PyArray1::from_vec(py, hungry)
        });
        Ok(StepParts {
            obs,
            rewards,
            terminated,
            truncated,
            info,
            hungry,
            ended,
        })
    }
}

#[pymethods]
impl VectorCore {
    /// `max_steps`: truncation after that many steps too (None: at the spec's horizon
    /// only); `autoreset`: an AutoresetMode value, "NextStep", "SameStep" or
    /// "disabled".
    #[new]
    #[pyo3(signature = (spec, num_envs, max_steps, autoreset))]
    fn new(
        py: Python<'_>,
        spec: &Spec,
        num_envs: usize,
        max_steps: Option<usize>,
        autoreset: &str,
    ) -> PyResult<VectorCore> {
        let env = VectorEnv::new(&spec.inner, num_envs, max_steps, autoreset_from(autoreset)?)
            .map_err(env_error)?;
        Ok(VectorCore {
            env,
            actions: vec![0.0; num_envs],
            recycler: Recycler::new(py, num_envs),
            refill: None,
        })
    }

    /// Append initial states to the queues: `states[r]` (shape `(k, 3)` or `(k, 4)`,
    /// validated as `reset` states are) to sub-env `indices[r]`'s, with the episode
    /// seeds `seeds[r]` (shape `(k,)` each; 0 when None).
    #[pyo3(signature = (indices, states, seeds = None))]
    fn push_initial_states(
        &mut self,
        indices: Vec<usize>,
        states: PyReadonlyArray3<'_, f64>,
        seeds: Option<PyReadonlyArray2<'_, u64>>,
    ) -> PyResult<()> {
        let s = states.as_array();
        if s.shape()[0] != indices.len() {
            return Err(PyValueError::new_err(format!(
                "{} index(es) for {} blocks of states",
                indices.len(),
                s.shape()[0]
            )));
        }
        let seeds = seeds.map(|a| a.as_array().to_owned());
        if let Some(a) = &seeds {
            if a.shape() != [s.shape()[0], s.shape()[1]] {
                return Err(PyValueError::new_err(format!(
                    "seeds of shape {:?} for states of shape {:?}: one per state",
                    a.shape(),
                    s.shape()
                )));
            }
        }
        let spec = &self.env.rules().spec;
        let mut parsed: Vec<(usize, Vec<PlantState>)> = Vec::with_capacity(indices.len());
        for (r, &i) in indices.iter().enumerate() {
            self.env.queue_len(i).map_err(env_error)?;
            let block = s
                .index_axis(numpy::ndarray::Axis(0), r)
                .rows()
                .into_iter()
                .map(|row| plant_state(spec, &row.to_vec()))
                .collect::<PyResult<Vec<_>>>()?;
            parsed.push((i, block));
        }
        for (r, (i, block)) in parsed.into_iter().enumerate() {
            let row: Vec<u64> = seeds
                .as_ref()
                .map(|a| a.row(r).to_vec())
                .unwrap_or_default();
            self.env
                .push_initial_draws(i, &block, &row)
                .map_err(env_error)?;
        }
        Ok(())
    }

    /// Checks a state as `reset_env` would, changing nothing.
    fn check_state(&self, state: Vec<f64>) -> PyResult<()> {
        plant_state(&self.env.rules().spec, &state).map(|_| ())
    }

    /// Forget sub-env `i`'s queued initial states (it was seeded anew).
    fn clear_queue(&mut self, i: usize) -> PyResult<()> {
        self.env.clear_queue(i).map_err(env_error)
    }

    /// Queued initial states of sub-env `i`.
    fn queue_len(&self, i: usize) -> PyResult<usize> {
        self.env.queue_len(i).map_err(env_error)
    }

    /// Reset sub-env `i` now: to `state`, or to the next of its queue when None.
    #[pyo3(signature = (i, state = None))]
    fn reset_env(&mut self, i: usize, state: Option<Vec<f64>>) -> PyResult<()> {
        let s = state
            .map(|v| plant_state(&self.env.rules().spec, &v))
            .transpose()?;
        self.env.reset_env(i, s).map_err(env_error)
    }

    /// The plant sub-env `i` drew (`{seed, coefficients, fault}`) as JSON; None for a
    /// spec without robustness tables.
    fn plant_json(&self, i: usize) -> PyResult<Option<String>> {
        Ok(self
            .env
            .plant_draw(i)
            .map_err(env_error)?
            .map(|d| serde_json::to_string(&d).expect("a draw always serialises")))
    }

    /// The observations of every sub-env, (N, obs_dim) float32.
    fn observations<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f32>> {
        PyArray2::from_owned_array(py, self.env.observations())
    }

    /// The plant states, (N, 4) float64.
    fn states<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        PyArray2::from_owned_array(py, self.env.states())
    }

    /// The protocol metrics of sub-env `i`'s episode so far.
    fn metrics<'py>(&self, py: Python<'py>, i: usize) -> PyResult<Bound<'py, PyDict>> {
        crate::metrics::metrics_dict(py, &self.env.metrics(i).map_err(env_error)?)
    }

    /// Step every sub-env. Returns `(obs, rewards, terminated, truncated, info,
    /// extra)`: `info` the step's batched info (`elevator_deg`, `altitude_m` and their
    /// masks), `extra` None, or `(hungry, ended)` when some queue of initial states ran
    /// empty (`hungry`, the sub-envs, an int64 array) or some episode ended (`ended`,
    /// None or the dict of `endings_dict`).
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        actions: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyTuple>> {
        let s = self.step_parts(py, actions)?;
        let extra: Bound<'py, PyAny> = match (s.hungry, s.ended) {
            (None, None) => py.None().into_bound(py),
            (hungry, ended) => {
                let hungry = hungry.unwrap_or_else(|| PyArray1::from_vec(py, Vec::<i64>::new()));
                (hungry, ended).into_pyobject(py)?.into_any()
            }
        };
        (s.obs, s.rewards, s.terminated, s.truncated, s.info, extra).into_pyobject(py)
    }

    /// `step` for a nominal spec without SAME_STEP, whole: `(obs, rewards, terminated,
    /// truncated, info)`, the ended episodes' metrics in `info`, and the emptied queues
    /// refilled by the callable given to `set_refill` (called with the sub-envs, an int64
    /// array). `F8StallVectorEnv` installs it as its instance's `step`, so that the common
    /// step runs no Python at all.
    fn step_whole<'py>(
        slf: &Bound<'py, Self>,
        actions: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyTuple>> {
        let py = slf.py();
        let (s, refill) = {
            let mut core = slf.borrow_mut();
            if !core.env.started(0).map_err(env_error)? {
                return Err(PyRuntimeError::new_err(
                    "step() before reset(): call reset() first",
                ));
            }
            let s = core.step_parts(py, actions)?;
            let refill = core.refill.as_ref().map(|r| r.clone_ref(py));
            (s, refill)
        };
        // The core is no longer borrowed: the callable pushes states into it.
        if let Some(hungry) = s.hungry {
            let refill = refill.ok_or_else(|| {
                PyRuntimeError::new_err("step_whole: no refill callable set (set_refill)")
            })?;
            refill.call1(py, (hungry,))?;
        }
        if let Some(ended) = s.ended {
            let metrics = ended.get_item(pyo3::intern!(py, "metrics"))?;
            if let Some(metrics) = metrics {
                s.info.update(metrics.cast::<pyo3::types::PyMapping>()?)?;
            }
        }
        (s.obs, s.rewards, s.terminated, s.truncated, s.info).into_pyobject(py)
    }

    /// The callable `step_whole` refills emptied queues with (None: none).
    fn set_refill(&mut self, refill: Option<Py<PyAny>>) {
        self.refill = refill;
    }

    fn __traverse__(&self, visit: PyVisit<'_>) -> Result<(), PyTraverseError> {
        if let Some(r) = &self.refill {
            visit.call(r)?;
        }
        Ok(())
    }

    fn __clear__(&mut self) {
        self.refill = None;
    }

    #[getter]
    fn num_envs(&self) -> usize {
        self.env.num_envs()
    }

    #[getter]
    fn max_steps(&self) -> Option<usize> {
        self.env.max_steps()
    }

    #[getter]
    fn autoreset(&self) -> &'static str {
        match self.env.autoreset() {
            Autoreset::NextStep => "NextStep",
            Autoreset::SameStep => "SameStep",
            Autoreset::Disabled => "Disabled",
        }
    }

    #[getter]
    fn obs_high<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f32>> {
        let r = self.env.rules();
        PyArray1::from_slice(py, &r.obs_high[..r.obs_dim])
    }
}
