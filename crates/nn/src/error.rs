//! The one error type of the crate.

use coadapt_params::Invalid;
use std::path::PathBuf;

/// Everything that can go wrong when loading, saving or configuring networks.
#[derive(Debug, thiserror::Error)]
pub enum NnError {
    /// Reading or writing a file failed.
    #[error("{op} {path}: {source}")]
    Io {
        /// What was being done ("read", "write", "rename", ...).
        op: &'static str,
        /// The file concerned.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// The bytes are not a valid safetensors file (truncated, bad header, ...).
    #[error("invalid safetensors data: {0}")]
    Format(String),
    /// A tensor has a dtype other than F32.
    #[error("tensor `{name}` has dtype {dtype}, expected F32")]
    Dtype {
        /// Tensor name.
        name: String,
        /// The dtype found, as safetensors names it.
        dtype: String,
    },
    /// A tensor that a network or optimiser needs is not in the map.
    #[error("tensor `{name}` is missing")]
    Missing {
        /// Tensor name.
        name: String,
    },
    /// A tensor's shape differs from the parameter's (or its data length from its shape).
    #[error("tensor `{name}` has shape {found:?}, expected {expected:?}")]
    Shape {
        /// Tensor name.
        name: String,
        /// Shape the parameter has.
        expected: Vec<usize>,
        /// Shape found.
        found: Vec<usize>,
    },
    /// Two tensors given for saving share one name.
    #[error("tensor name `{name}` appears twice")]
    Duplicate {
        /// Tensor name.
        name: String,
    },
    /// A parameter is outside its allowed range.
    #[error(transparent)]
    Invalid(#[from] Invalid),
}
