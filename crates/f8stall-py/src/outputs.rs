//! The numpy arrays a vector step returns, recycled once nobody else holds them.
//!
//! Making and freeing seven numpy arrays costs about 0.65 us (measured from Python),
//! a fifth of a 64-env step. The core keeps the arrays of its last two steps; an array
//! of two steps ago that only the core still references (reference count 1, no weak
//! reference, and still writeable, C-contiguous, aligned, owning its data, of its
//! shape and dtype) cannot be observed by anyone, so the step writes into it and
//! returns it again. Any array the caller kept, viewed, exported or wrapped (a view or
//! a `torch.from_numpy` tensor holds a reference) is left alone and a new one made.
//! Two steps, not one: in `obs, ... = env.step(a)` the names still hold the previous
//! step's arrays while the next step runs. numpy recycles its temporaries on the same
//! test (reference count 1).

use numpy::npyffi::flags::{
    NPY_ARRAY_ALIGNED, NPY_ARRAY_C_CONTIGUOUS, NPY_ARRAY_OWNDATA, NPY_ARRAY_WRITEABLE,
};
use numpy::{Element, PyArray1, PyArray2, PyArrayDescrMethods, PyUntypedArrayMethods};
use pyo3::prelude::*;

/// One step's arrays: observations `(n, d)` float32, then the N-long rewards,
/// terminated, truncated, elevator_deg, altitude_m and stepped.
pub struct Outputs<'py> {
    pub obs: Bound<'py, PyArray2<f32>>,
    pub rewards: Bound<'py, PyArray1<f64>>,
    pub terminated: Bound<'py, PyArray1<bool>>,
    pub truncated: Bound<'py, PyArray1<bool>>,
    pub elevator_deg: Bound<'py, PyArray1<f64>>,
    pub altitude_m: Bound<'py, PyArray1<f64>>,
    pub stepped: Bound<'py, PyArray1<bool>>,
}

/// The arrays of one earlier step, held by the core.
struct Held {
    obs: Py<PyArray2<f32>>,
    rewards: Py<PyArray1<f64>>,
    terminated: Py<PyArray1<bool>>,
    truncated: Py<PyArray1<bool>>,
    elevator_deg: Py<PyArray1<f64>>,
    altitude_m: Py<PyArray1<f64>>,
    stepped: Py<PyArray1<bool>>,
}

/// The arrays of the core's last two steps.
#[derive(Default)]
pub struct Recycler {
    held: [Option<Held>; 2],
    /// Which of `held` is the older step's.
    older: usize,
}

/// Whether nobody but the core can reach `array`, and it is still the array the step
/// made: its only reference is the core's, and its shape, dtype and flags are as made.
fn unobserved<T: Element, D: numpy::ndarray::Dimension>(
    array: &Bound<'_, numpy::PyArray<T, D>>,
    shape: &[usize],
) -> bool {
    const AS_MADE: i32 =
        NPY_ARRAY_WRITEABLE | NPY_ARRAY_C_CONTIGUOUS | NPY_ARRAY_ALIGNED | NPY_ARRAY_OWNDATA;
    // SAFETY: reads the reference count and three fields of a live array object
    // while the GIL is held.
    let (count, flags, weakrefs, descr) = unsafe {
        let fields = &(*array.as_array_ptr()).fields;
        let count = pyo3::ffi::Py_REFCNT(array.as_ptr());
        (count, fields.flags, fields.weakreflist, fields.descr)
    };
    // `array` is the core's own reference, so a count of 1 is the core's alone. The
    // dtype as made: numpy's one descriptor of `T` (an in-place `a.dtype = ..` sets
    // another).
    count == 1
        && weakrefs.is_null()
        && flags & AS_MADE == AS_MADE
        && array.shape() == shape
        && descr == T::get_dtype(array.py()).as_dtype_ptr()
}

/// `old` when nobody else holds it, else a new uninitialised array of `shape`.
fn reuse_or_make<'py, T: Element, D: numpy::ndarray::Dimension>(
    py: Python<'py>,
    old: Option<Py<numpy::PyArray<T, D>>>,
    shape: &[usize],
    make: impl FnOnce() -> Bound<'py, numpy::PyArray<T, D>>,
) -> Bound<'py, numpy::PyArray<T, D>> {
    match old.map(|o| o.into_bound(py)) {
        Some(o) if unobserved(&o, shape) => o,
        _ => make(),
    }
}

impl Recycler {
    /// The arrays for the next step: the older held step's where nobody else holds
    /// them, new ones otherwise. Their contents are unspecified: the step writes every
    /// element.
    pub fn outputs<'py>(&mut self, py: Python<'py>, n: usize, d: usize) -> Outputs<'py> {
        let old = self.held[self.older].take();
        let (o, r, te, tr, e, a, s) = match old {
            Some(h) => (
                Some(h.obs),
                Some(h.rewards),
                Some(h.terminated),
                Some(h.truncated),
                Some(h.elevator_deg),
                Some(h.altitude_m),
                Some(h.stepped),
            ),
            None => (None, None, None, None, None, None, None),
        };
        // SAFETY (each `new`): an uninitialised array is only handed to the step, which
        // writes every element before anything reads it.
        unsafe {
            Outputs {
                obs: reuse_or_make(py, o, &[n, d], || PyArray2::new(py, [n, d], false)),
                rewards: reuse_or_make(py, r, &[n], || PyArray1::new(py, n, false)),
                terminated: reuse_or_make(py, te, &[n], || PyArray1::new(py, n, false)),
                truncated: reuse_or_make(py, tr, &[n], || PyArray1::new(py, n, false)),
                elevator_deg: reuse_or_make(py, e, &[n], || PyArray1::new(py, n, false)),
                altitude_m: reuse_or_make(py, a, &[n], || PyArray1::new(py, n, false)),
                stepped: reuse_or_make(py, s, &[n], || PyArray1::new(py, n, false)),
            }
        }
    }

    /// Keeps a step's arrays (after the step wrote them) as the newest held step's.
    pub fn keep(&mut self, out: &Outputs<'_>) {
        let slot = self.older;
        self.held[slot] = Some(Held {
            obs: out.obs.clone().unbind(),
            rewards: out.rewards.clone().unbind(),
            terminated: out.terminated.clone().unbind(),
            truncated: out.truncated.clone().unbind(),
            elevator_deg: out.elevator_deg.clone().unbind(),
            altitude_m: out.altitude_m.clone().unbind(),
            stepped: out.stepped.clone().unbind(),
        });
        self.older = 1 - slot;
    }
}
