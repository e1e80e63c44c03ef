//! Rust errors as Python exceptions, with the message the CLI prints.

use coadapt::RunError;
use coadapt_env::EnvError;
use pyo3::PyErr;
use pyo3::exceptions::{PyRuntimeError, PyValueError};

/// A rejected design, action or env name is a `ValueError`; stepping an episode that has
/// ended (or a body whose design just changed) is a `RuntimeError`, as calling a method in the
/// wrong order is in Python.
pub fn env_error(e: EnvError) -> PyErr {
    match e {
        EnvError::NeedsReset => PyRuntimeError::new_err(e.to_string()),
        other => PyValueError::new_err(other.to_string()),
    }
}

/// What the user asked wrong (a bad config, a finished or changed run) is a `ValueError`,
/// everything that failed while running a `RuntimeError`; the message is the CLI's.
pub fn run_error(e: RunError) -> PyErr {
    if e.is_usage() || matches!(e, RunError::Env(_)) {
        PyValueError::new_err(e.to_string())
    } else {
        PyRuntimeError::new_err(e.to_string())
    }
}

/// A NumPy array that is not one contiguous block (a strided view) cannot be read as a slice.
pub fn not_contiguous(what: &str) -> PyErr {
    PyValueError::new_err(format!("{what} must be a C-contiguous float32 array"))
}
