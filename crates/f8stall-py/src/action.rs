//! Actions from Python: validated (shape, finiteness) before they reach the plant.

use numpy::{PyArrayDyn, PyArrayMethods, PyUntypedArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::{PyFloat, PyInt};

fn not_finite(value: f64) -> PyErr {
    PyValueError::new_err(format!(
        "action {value} is not a finite number: the elevator command must be finite"
    ))
}

fn wrong_shape(shape: &[usize], expected: &str) -> PyErr {
    PyValueError::new_err(format!(
        "action has shape {}: expected {expected}",
        shape_str(shape)
    ))
}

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

/// `np.asarray(action, dtype=np.float64)`, for lists and arrays of other dtypes.
fn as_f64_array<'py>(action: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
    let py = action.py();
    let np = py.import(pyo3::intern!(py, "numpy"))?;
    let kwargs = pyo3::types::PyDict::new(py);
    kwargs.set_item("dtype", np.getattr("float64")?)?;
    let arr = np
        .call_method("asarray", (action,), Some(&kwargs))
        .map_err(|e| {
            PyValueError::new_err(format!(
                "action {action} is not a number or an array of numbers: {e}"
            ))
        })?;
    Ok(arr.cast_into::<PyArrayDyn<f64>>()?)
}

/// The one value of a single env's action: shape (1,) (a 0-d array or a number is
/// taken too).
pub fn scalar(action: &Bound<'_, PyAny>) -> PyResult<f64> {
    let value = if let Ok(a) = action.cast::<PyArrayDyn<f32>>() {
        one_element(a)? as f64
    } else if let Ok(a) = action.cast::<PyArrayDyn<f64>>() {
        one_element(a)?
    } else if action.is_exact_instance_of::<PyFloat>() || action.is_exact_instance_of::<PyInt>() {
        action.extract::<f64>()?
    } else {
        one_element(&as_f64_array(action)?)?
    };
    if value.is_finite() {
        Ok(value)
    } else {
        Err(not_finite(value))
    }
}

fn one_element<T: numpy::Element + Copy>(a: &Bound<'_, PyArrayDyn<T>>) -> PyResult<T> {
    let shape = a.shape();
    if !(shape == [1] || shape.is_empty()) {
        return Err(wrong_shape(
            shape,
            "(1,), the elevator command as a fraction of its limit",
        ));
    }
    // SAFETY: the array holds exactly one element, which `data()` points at whatever
    // the strides; the GIL is held, so nothing writes it meanwhile.
    Ok(unsafe { *a.data() })
}

/// A vector env's actions, shape (n, 1) or (n,), into `out` (length n).
pub fn batch(action: &Bound<'_, PyAny>, out: &mut [f64]) -> PyResult<()> {
    if let Ok(a) = action.cast::<PyArrayDyn<f32>>() {
        fill(a, out)
    } else if let Ok(a) = action.cast::<PyArrayDyn<f64>>() {
        fill(a, out)
    } else {
        fill(&as_f64_array(action)?, out)
    }
}

fn fill<T: numpy::Element + Copy + Into<f64>>(
    a: &Bound<'_, PyArrayDyn<T>>,
    out: &mut [f64],
) -> PyResult<()> {
    let n = out.len();
    let shape = a.shape();
    if !(shape == [n, 1] || shape == [n]) {
        return Err(wrong_shape(
            shape,
            &format!("({n}, 1), one elevator command (fraction of its limit) per sub-env"),
        ));
    }
    let view = a.readonly();
    for (o, v) in out.iter_mut().zip(view.as_array().iter()) {
        *o = (*v).into();
    }
    if let Some((i, bad)) = out.iter().enumerate().find(|(_, v)| !v.is_finite()) {
        return Err(PyValueError::new_err(format!(
            "action of sub-env {i} is {bad}, not a finite number: the elevator command must be finite"
        )));
    }
    Ok(())
}
