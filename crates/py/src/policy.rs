//! A trained policy (`best/policy.safetensors`) as a deterministic Python callable.

use crate::env::lock;
use crate::errors::not_contiguous;
use coadapt_nn::Matrix;
use coadapt_sac::{Policy, PolicySample};
use numpy::{PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use std::path::PathBuf;
use std::sync::Mutex;

/// The deterministic action tanh(mean) of a policy saved by a run, for rows of
/// (robot observation, design).
#[pyclass(name = "Policy", module = "coadapt._coadapt", frozen)]
pub struct PyPolicy {
    policy: Policy,
    design: Vec<f32>,
    /// Input rows and the network's scratch, reused between calls.
    scratch: Mutex<(Matrix, PolicySample)>,
}

#[pymethods]
impl PyPolicy {
    /// Loads a policy file written by a run (`best/policy.safetensors`).
    #[new]
    fn new(path: PathBuf) -> PyResult<Self> {
        let (policy, design) = Policy::load(&path).map_err(|e| PyRuntimeError::new_err(format!("{}: {e}", path.display())))?;
        Ok(Self { policy, design, scratch: Mutex::new((Matrix::zeros(0, 0), PolicySample::default())) })
    }

    /// The design the policy was trained on.
    #[getter]
    fn design(&self) -> Vec<f32> {
        self.design.clone()
    }

    /// Values per input row: robot observation, then design.
    #[getter]
    fn input_dim(&self) -> usize {
        self.policy.obs_dim()
    }

    /// Action length.
    #[getter]
    fn action_dim(&self) -> usize {
        self.policy.act_dim()
    }

    /// Actions `(rows, action_dim)` for observations `obs` (`(rows, robot_dim)`, without ξ)
    /// and designs `design` (`(rows, design_dim)`, one per observation).
    fn act<'py>(
        &self,
        py: Python<'py>,
        obs: PyReadonlyArray2<'py, f32>,
        design: PyReadonlyArray2<'py, f32>,
    ) -> PyResult<Bound<'py, PyArray2<f32>>> {
        let ([rows, od], [design_rows, dd]) = ([obs.shape()[0], obs.shape()[1]], [design.shape()[0], design.shape()[1]]);
        if od + dd != self.policy.obs_dim() || design_rows != rows {
            return Err(PyValueError::new_err(format!(
                "the policy takes rows of {} values (robot observation, then design) and one design per observation row; got obs {:?} and design {:?}",
                self.policy.obs_dim(),
                [rows, od],
                [design_rows, dd]
            )));
        }
        let obs = obs.as_slice().map_err(|_| not_contiguous("obs"))?;
        let design = design.as_slice().map_err(|_| not_contiguous("design"))?;
        let mut scratch = lock(&self.scratch);
        let (input, sample) = &mut *scratch;
        input.resize(rows, od + dd);
        for (i, row) in input.data.chunks_exact_mut(od + dd).enumerate() {
            row[..od].copy_from_slice(&obs[i * od..(i + 1) * od]);
            row[od..].copy_from_slice(&design[i * dd..(i + 1) * dd]);
        }
        let mut actions = Matrix::zeros(0, 0);
        self.policy.deterministic(input, &mut actions, sample);
        PyArray1::from_vec(py, actions.data).reshape([rows, self.policy.act_dim()])
    }
}
