//! `load_policy`: the adaptive critic's trained policy (an `ac-train` policy file) as a
//! native controller, with the spec it was trained for.

use std::path::PathBuf;

use pyo3::exceptions::{PyFileNotFoundError, PyValueError};
use pyo3::prelude::*;

use crate::controller::NativeController;
use crate::spec::Spec;

/// `(controller, spec)` of the policy file at `path`; a missing file raises
/// `FileNotFoundError`, a malformed, truncated or mismatched one `ValueError` naming
/// the problem, and so does an unfinished run's (a checkpoint) unless
/// `allow_incomplete`.
#[pyfunction]
#[pyo3(signature = (path, allow_incomplete = false))]
pub fn load_policy(path: PathBuf, allow_incomplete: bool) -> PyResult<(NativeController, Spec)> {
    if !path.exists() {
        return Err(PyFileNotFoundError::new_err(format!(
            "no policy file at {}",
            path.display()
        )));
    }
    let policy = ac_train::Policy::load_with(&path, allow_incomplete)
        .map_err(|e| PyValueError::new_err(e.to_string()))?;
    let spec = Spec {
        inner: policy.spec().clone(),
    };
    Ok((NativeController::adaptive_critic(policy), spec))
}
