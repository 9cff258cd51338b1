//! The numpy arrays and the info dict a vector step returns, recycled once nobody
//! else holds them.
//!
//! Making and freeing seven numpy arrays and the info dict cost about 0.8 us (measured
//! from Python), a quarter of a 64-env step. The core keeps the outputs of its last two
//! steps. An array of two steps ago that only the core still references (reference
//! count 1, no weak reference, and still writeable, C-contiguous, aligned, owning its
//! data, of its shape and dtype) cannot be observed by anyone, so the step writes into
//! it and returns it again. Any array the caller kept, viewed, exported or wrapped (a
//! view or a `torch.from_numpy` tensor holds a reference) is left alone and a new one
//! made. The info dict likewise, when only the core holds it and it still maps its
//! four keys, and only them, to the arrays it was given: it is returned again with its
//! values set to this step's arrays. Two steps, not one: in
//! `obs, ... = env.step(a)` the names still hold the previous step's outputs while the
//! next step runs. numpy recycles its temporaries on the same test (reference count 1).
//! Up to [`RECYCLE_UP_TO`] sub-envs: above, every step makes its outputs anew.

use numpy::npyffi::flags::{
    NPY_ARRAY_ALIGNED, NPY_ARRAY_C_CONTIGUOUS, NPY_ARRAY_OWNDATA, NPY_ARRAY_WRITEABLE,
};
use numpy::{Element, PyArray1, PyArray2, PyArrayDescr, PyUntypedArrayMethods};
use pyo3::prelude::*;
use pyo3::types::PyDict;

/// One step's outputs: observations `(n, d)` float32, the N-long columns and the
/// info dict. `T` is `Bound` for the step's use, `Py` for the core's keeping.
pub struct Set<O, F, B, D> {
    pub obs: O,
    /// rewards, elevator_deg, altitude_m.
    pub floats: [F; 3],
    /// terminated, truncated, stepped.
    pub flags: [B; 3],
    /// `{elevator_deg, _elevator_deg: stepped, altitude_m, _altitude_m: stepped}`.
    pub info: D,
}

pub type Outputs<'py> = Set<
    Bound<'py, PyArray2<f32>>,
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<bool>>,
    Bound<'py, PyDict>,
>;

/// The outputs of one earlier step, held by the core.
type Held = Set<Py<PyArray2<f32>>, Py<PyArray1<f64>>, Py<PyArray1<bool>>, Py<PyDict>>;

/// Sub-envs up to which outputs are recycled: holding two steps' outputs costs about
/// 80 bytes a sub-env (5 MB here), and above this size making them is a small part of
/// a step.
pub const RECYCLE_UP_TO: usize = 1 << 16;

/// The outputs of the core's last two steps.
pub struct Recycler {
    /// Whether outputs are held and recycled at all (`RECYCLE_UP_TO`).
    enabled: bool,
    held: [Option<Held>; 2],
    /// Which of `held` is the older step's.
    older: usize,
    /// numpy's descriptors of float32, float64 and bool, held to compare by address.
    dtypes: [Py<PyArrayDescr>; 3],
}

/// The reference count of `object`.
fn count(object: &Bound<'_, PyAny>) -> isize {
    // SAFETY: reads the count of a live object while the GIL is held.
    unsafe { pyo3::ffi::Py_REFCNT(object.as_ptr()) }
}

/// Whether nobody but the core (and `others` references it knows of) can reach
/// `array`, and it is still the array the step made: shape, dtype and flags as made.
fn unobserved<T: Element, D: numpy::ndarray::Dimension>(
    array: &Bound<'_, numpy::PyArray<T, D>>,
    others: isize,
    shape: &[usize],
    dtype: &Py<PyArrayDescr>,
) -> bool {
    const AS_MADE: i32 =
        NPY_ARRAY_WRITEABLE | NPY_ARRAY_C_CONTIGUOUS | NPY_ARRAY_ALIGNED | NPY_ARRAY_OWNDATA;
    // SAFETY: reads three fields of a live array object while the GIL is held.
    let (flags, weakrefs, descr) = unsafe {
        let fields = &(*array.as_array_ptr()).fields;
        (fields.flags, fields.weakreflist, fields.descr)
    };
    // `array` is the core's own reference. The dtype as made: numpy's one descriptor
    // of `T`, `dtype` (an in-place `a.dtype = ..` sets another).
    count(array.as_any()) == 1 + others
        && weakrefs.is_null()
        && flags & AS_MADE == AS_MADE
        && array.shape() == shape
        && descr == dtype.as_ptr().cast()
}

/// `old` when nobody else holds it, else a new uninitialised array of `shape`.
fn reuse_or_make<'py, T: Element, D: numpy::ndarray::Dimension>(
    old: Option<Bound<'py, numpy::PyArray<T, D>>>,
    others: isize,
    shape: &[usize],
    dtype: &Py<PyArrayDescr>,
    make: impl FnOnce() -> Bound<'py, numpy::PyArray<T, D>>,
) -> Bound<'py, numpy::PyArray<T, D>> {
    match old {
        Some(o) if unobserved(&o, others, shape, dtype) => o,
        _ => make(),
    }
}

/// The info dict's keys, in the order they are set.
fn keys(py: Python<'_>) -> [&Bound<'_, pyo3::types::PyString>; 4] {
    [
        pyo3::intern!(py, "elevator_deg"),
        pyo3::intern!(py, "_elevator_deg"),
        pyo3::intern!(py, "altitude_m"),
        pyo3::intern!(py, "_altitude_m"),
    ]
}

/// What the info dict maps its keys to: elevator_deg, stepped, altitude_m, stepped.
fn info_values<'a, 'py>(
    floats: &'a [Bound<'py, PyArray1<f64>>; 3],
    flags: &'a [Bound<'py, PyArray1<bool>>; 3],
) -> [&'a Bound<'py, PyAny>; 4] {
    let stepped = flags[2].as_any();
    [floats[1].as_any(), stepped, floats[2].as_any(), stepped]
}

/// Whether only the core holds `info` and it maps its four keys, and nothing else, to
/// `values`.
fn info_untouched(info: &Bound<'_, PyDict>, values: [&Bound<'_, PyAny>; 4]) -> bool {
    count(info.as_any()) == 1
        && info.len() == 4
        && keys(info.py()).iter().zip(values).all(|(k, v)| {
            // Comparing with a key of the caller's own type may run its `__eq__`,
            // which cannot reach this dict: only the core holds it.
            matches!(info.get_item(k), Ok(Some(got)) if got.is(v))
        })
}

impl Recycler {
    /// For a core of `num_envs` sub-envs.
    pub fn new(py: Python<'_>, num_envs: usize) -> Recycler {
        Recycler {
            enabled: num_envs <= RECYCLE_UP_TO,
            held: [None, None],
            older: 0,
            dtypes: [
                f32::get_dtype(py).unbind(),
                f64::get_dtype(py).unbind(),
                bool::get_dtype(py).unbind(),
            ],
        }
    }

    /// The outputs for the next step: the older held step's where nobody else holds
    /// them, new ones otherwise. The arrays' contents are unspecified (the step writes
    /// every element); the info dict maps its keys to these arrays.
    pub fn outputs<'py>(&mut self, py: Python<'py>, n: usize, d: usize) -> Outputs<'py> {
        let old = self.held[self.older].take().map(|h| Set {
            obs: h.obs.into_bound(py),
            floats: h.floats.map(|a| a.into_bound(py)),
            flags: h.flags.map(|a| a.into_bound(py)),
            info: h.info.into_bound(py),
        });
        // A dict still as made holds one reference to each info array and two to
        // `stepped`; any other is dropped here, which frees it if only the core held it
        // (a wrapper may add keys to a dict it then lets go).
        let (old, info) = match old {
            Some(Set {
                obs,
                floats,
                flags,
                info,
            }) => {
                let info = info_untouched(&info, info_values(&floats, &flags)).then_some(info);
                (Some((obs, floats, flags)), info)
            }
            None => (None, None),
        };
        let in_info = isize::from(info.is_some());
        // What the info dict holds of each column besides the core's own reference.
        let float_refs = [0, in_info, in_info];
        let flag_refs = [0, 0, 2 * in_info];
        let [f32_, f64_, bool_] = &self.dtypes;
        let (o, mut fs, mut bs) = match old {
            Some((o, fs, bs)) => (Some(o), fs.map(Some), bs.map(Some)),
            None => (None, [None, None, None], [None, None, None]),
        };
        // SAFETY (each `new`): an uninitialised array is only handed to the step, which
        // writes every element before anything reads it.
        let obs = reuse_or_make(o, 0, &[n, d], f32_, || unsafe {
            PyArray2::new(py, [n, d], false)
        });
        let floats = std::array::from_fn(|i| {
            reuse_or_make(fs[i].take(), float_refs[i], &[n], f64_, || unsafe {
                PyArray1::new(py, n, false)
            })
        });
        let flags = std::array::from_fn(|i| {
            reuse_or_make(bs[i].take(), flag_refs[i], &[n], bool_, || unsafe {
                PyArray1::new(py, n, false)
            })
        });
        // The old dict, when kept, maps the same keys: set, its values are these arrays
        // again (the same objects where they were reused).
        let info = info.unwrap_or_else(|| PyDict::new(py));
        for (k, v) in keys(py).iter().zip(info_values(&floats, &flags)) {
            info.set_item(k, v)
                .expect("a str key into a dict of str keys");
        }
        Set {
            obs,
            floats,
            flags,
            info,
        }
    }

    /// Keeps a step's outputs (after the step wrote them) as the newest held step's.
    pub fn keep(&mut self, out: &Outputs<'_>) {
        if !self.enabled {
            return;
        }
        let slot = self.older;
        self.held[slot] = Some(Set {
            obs: out.obs.clone().unbind(),
            floats: out.floats.each_ref().map(|a| a.clone().unbind()),
            flags: out.flags.each_ref().map(|a| a.clone().unbind()),
            info: out.info.clone().unbind(),
        });
        self.older = 1 - slot;
    }
}
