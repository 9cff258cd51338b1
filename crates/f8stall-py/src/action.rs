//! Actions from Python: validated (type, shape, finiteness) before they reach the
//! core. Arrays are read in place only when aligned and C-contiguous; an unaligned or
//! strided array is copied by numpy first.

use numpy::{PyArrayDyn, PyArrayMethods, PyUntypedArrayMethods};
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyFloat, PyInt};

fn shape_str(shape: &[usize]) -> String {
    match shape {
        [n] => format!("({n},)"),
        _ => format!(
            "({})",
            shape
                .iter()
                .map(|d| d.to_string())
                .collect::<Vec<_>>()
                .join(", ")
        ),
    }
}

fn wrong_shape(shape: &[usize], expected: &str) -> PyErr {
    PyValueError::new_err(format!(
        "action has shape {}: expected {expected}",
        shape_str(shape)
    ))
}

/// At most about 80 characters of the action's repr.
fn describe(action: &Bound<'_, PyAny>) -> String {
    let repr = action
        .repr()
        .map(|r| r.to_string())
        .unwrap_or_else(|_| "<unprintable>".into());
    f8_plant::spec::cut(&repr).into_owned()
}

/// `np.require(action, float64, "CA")`: an aligned, C-contiguous float64 array of
/// real numbers (TypeError naming the action otherwise).
fn as_f64_array<'py>(action: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
    let py = action.py();
    if action.is_none() {
        return Err(PyTypeError::new_err(
            "action None is not a number: give the elevator command as an array of shape (1,)",
        ));
    }
    let np = py.import(pyo3::intern!(py, "numpy"))?;
    let arr = np
        .call_method1(pyo3::intern!(py, "asarray"), (action,))
        .map_err(|e| {
            PyTypeError::new_err(format!(
                "action {} is not a number or an array of numbers: {e}",
                describe(action)
            ))
        })?;
    let kind: String = arr.getattr("dtype")?.getattr("kind")?.extract()?;
    // b: bool, i/u: integers, f: floats; complex, objects and strings are refused
    // rather than cast (numpy would drop an imaginary part with only a warning).
    if !matches!(kind.as_str(), "b" | "i" | "u" | "f") {
        return Err(PyTypeError::new_err(format!(
            "action {} has dtype {}: expected real numbers (float32)",
            describe(action),
            arr.getattr("dtype")?.str()?
        )));
    }
    let out = np.call_method1(
        pyo3::intern!(py, "require"),
        (arr, np.getattr(pyo3::intern!(py, "float64"))?, "CA"),
    )?;
    Ok(out.cast_into::<PyArrayDyn<f64>>()?)
}

fn aligned_contiguous<T: numpy::Element>(a: &Bound<'_, PyArrayDyn<T>>) -> bool {
    // SAFETY: reads the flags field of a live array object, nothing else.
    let flags = unsafe { (*a.as_array_ptr()).fields.flags };
    a.is_c_contiguous() && (flags & numpy::npyffi::flags::NPY_ARRAY_ALIGNED) != 0
}

/// The values of an aligned, C-contiguous array, widened to f64, checked for shape
/// (`expected` says which, made only for the error).
fn read<T: numpy::Element + Copy + Into<f64>>(
    a: &Bound<'_, PyArrayDyn<T>>,
    ok_shape: impl Fn(&[usize]) -> bool,
    expected: &dyn Fn() -> String,
    out: &mut [f64],
) -> PyResult<()> {
    let shape = a.shape();
    if !ok_shape(shape) {
        return Err(wrong_shape(shape, &expected()));
    }
    if !aligned_contiguous(a) {
        return Err(PyTypeError::new_err(
            "internal: an action array reached the reader unaligned or strided",
        ));
    }
    // Not `readonly()`: its borrow registry (a capsule lookup, a hash map insert and
    // removal) costs more than reading the actions of a 64-env step. It guards
    // against other Rust code holding the array mutably, and this crate never borrows
    // a caller's action array.
    // SAFETY: the array is aligned and C-contiguous (just checked); the GIL is held
    // and no Python code runs while `values` lives, so nothing writes it meanwhile.
    let values = unsafe { a.as_slice() }?;
    for (o, &v) in out.iter_mut().zip(values) {
        *o = v.into();
    }
    Ok(())
}

/// Dispatches on the array's dtype: float32 and float64 arrays that are aligned and
/// contiguous are read in place, anything else through `as_f64_array`.
fn read_any(
    action: &Bound<'_, PyAny>,
    ok_shape: impl Fn(&[usize]) -> bool,
    expected: &dyn Fn() -> String,
    out: &mut [f64],
) -> PyResult<()> {
    if let Ok(a) = action.cast::<PyArrayDyn<f32>>() {
        if aligned_contiguous(a) {
            return read(a, ok_shape, expected, out);
        }
    } else if let Ok(a) = action.cast::<PyArrayDyn<f64>>() {
        if aligned_contiguous(a) {
            return read(a, ok_shape, expected, out);
        }
    }
    read(&as_f64_array(action)?, ok_shape, expected, out)
}

/// The one value of a single env's action: shape (1,) (a 0-d array or a number is
/// taken too). Finiteness is the core's to check.
pub fn scalar(action: &Bound<'_, PyAny>) -> PyResult<f64> {
    if (action.is_exact_instance_of::<PyFloat>() || action.is_exact_instance_of::<PyInt>())
        && !action.is_instance_of::<PyBool>()
    {
        return action.extract::<f64>().map_err(|_| {
            PyValueError::new_err(format!(
                "action {} is out of the range of a float",
                describe(action)
            ))
        });
    }
    let mut value = [0.0];
    read_any(
        action,
        |s| s == [1] || s.is_empty(),
        &|| "(1,), the elevator command as a fraction of its limit".into(),
        &mut value,
    )?;
    Ok(value[0])
}

/// A vector env's actions, shape (n, 1) or (n,), into `out` (length n).
pub fn batch(action: &Bound<'_, PyAny>, out: &mut [f64]) -> PyResult<()> {
    let n = out.len();
    read_any(
        action,
        |s| s == [n, 1] || s == [n] || (n == 1 && s.is_empty()),
        &|| format!("({n}, 1), one elevator command (fraction of its limit) per sub-env"),
        out,
    )
}
