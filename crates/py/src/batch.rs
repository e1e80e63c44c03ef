//! N bodies with N designs stepped together in Rust, in parallel and without the GIL: the
//! core of `coadapt.envs.DesignBatchEnv`.

use crate::env::{env_kind, lock};
use crate::errors::{env_error, not_contiguous};
use coadapt_env::{EnvError, EnvKind, VecEnv};
use numpy::{PyArray2, PyReadonlyArray1, PyReadonlyArray2, PyReadwriteArray1, PyReadwriteArray2, PyUntypedArrayMethods};
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::sync::Mutex;

/// The batch and whether it may step.
struct Batch {
    envs: VecEnv,
    /// A design changed (or nothing was reset yet): `reset` must come before `step`.
    needs_reset: bool,
}

/// N bodies of one kind with N (possibly different) designs, stepped in parallel with the
/// GIL released. Results are written into NumPy arrays the caller owns, so a step creates no
/// Python object.
#[pyclass(name = "BatchEnv", module = "coadapt._coadapt", frozen)]
pub struct BatchEnv {
    kind: EnvKind,
    batch: Mutex<Batch>,
}

#[pymethods]
impl BatchEnv {
    /// One body `env` per row of `designs` (`(N, design_dim)`).
    #[new]
    fn new(env: &str, designs: PyReadonlyArray2<'_, f32>) -> PyResult<Self> {
        let kind = env_kind(env).map_err(env_error)?;
        let envs = VecEnv::with_designs(&kind, &rows(&designs)?).map_err(env_error)?;
        Ok(Self { kind, batch: Mutex::new(Batch { envs, needs_reset: true }) })
    }

    /// The body's name (a shipped body's, or the `name` of its spec file).
    #[getter]
    fn name(&self) -> String {
        self.kind.name().to_string()
    }

    /// Number of bodies N.
    #[getter]
    fn num_envs(&self) -> usize {
        lock(&self.batch).envs.len()
    }

    /// Observation length of one body (robot values, then ξ).
    #[getter]
    fn obs_dim(&self) -> usize {
        lock(&self.batch).envs.obs_dim()
    }

    /// Action length of one body.
    #[getter]
    fn action_dim(&self) -> usize {
        lock(&self.batch).envs.action_dim()
    }

    /// Steps after which a body's episode is truncated.
    #[getter]
    fn max_episode_steps(&self) -> usize {
        lock(&self.batch).envs.envs_mut()[0].max_episode_steps()
    }

    /// The designs, one row per body.
    fn designs<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f32>>> {
        let mut batch = lock(&self.batch);
        let designs: Vec<Vec<f32>> = batch.envs.envs_mut().iter().map(|e| e.design().to_vec()).collect();
        Ok(PyArray2::from_vec2(py, &designs)?)
    }

    /// Rebuilds every body for its row of `designs`; the next call must be `reset`. Nothing
    /// changes when a row is rejected.
    fn set_designs(&self, designs: PyReadonlyArray2<'_, f32>) -> PyResult<()> {
        let designs = rows(&designs)?;
        let mut batch = lock(&self.batch);
        check_count(batch.envs.len(), designs.len(), "designs")?;
        let space = batch.envs.envs_mut()[0].design_space().clone();
        for (i, xi) in designs.iter().enumerate() {
            space.check(xi).map_err(|e| in_env(i, e))?;
        }
        for (i, (env, xi)) in batch.envs.envs_mut().iter_mut().zip(&designs).enumerate() {
            env.set_design(xi).map_err(|e| in_env(i, e))?;
        }
        batch.needs_reset = true;
        Ok(())
    }

    /// Resets body i with `seeds[i]`, writing the observations into `obs` (`(N, obs_dim)`).
    fn reset(&self, py: Python<'_>, seeds: Vec<u64>, mut obs: PyReadwriteArray2<'_, f32>) -> PyResult<()> {
        let obs = obs.as_slice_mut().map_err(|_| not_contiguous("obs"))?;
        py.detach(|| {
            let mut batch = lock(&self.batch);
            batch.envs.reset(&seeds, obs)?;
            batch.needs_reset = false;
            Ok(())
        })
        .map_err(env_error)
    }

    /// Steps body i with `actions[i]` (`(N, action_dim)`), or, when its episode ended at the
    /// previous step, resets it with `seeds[i]` (reward 0, not done; its action is ignored).
    /// Writes into `obs`, `rewards`, `terminated` and `truncated`; returns how many episodes
    /// ended at this step.
    #[allow(clippy::too_many_arguments)]
    fn step(
        &self,
        py: Python<'_>,
        actions: PyReadonlyArray2<'_, f32>,
        seeds: PyReadonlyArray1<'_, u64>,
        mut obs: PyReadwriteArray2<'_, f32>,
        mut rewards: PyReadwriteArray1<'_, f64>,
        mut terminated: PyReadwriteArray1<'_, bool>,
        mut truncated: PyReadwriteArray1<'_, bool>,
    ) -> PyResult<usize> {
        // Copied: Python code may write to the arrays while the GIL is released.
        let actions = actions.as_slice().map_err(|_| not_contiguous("actions"))?.to_vec();
        let seeds = seeds.as_slice().map_err(|_| not_contiguous("seeds"))?.to_vec();
        let obs = obs.as_slice_mut().map_err(|_| not_contiguous("obs"))?;
        let rewards = rewards.as_slice_mut().map_err(|_| not_contiguous("rewards"))?;
        let terminated = terminated.as_slice_mut().map_err(|_| not_contiguous("terminated"))?;
        let truncated = truncated.as_slice_mut().map_err(|_| not_contiguous("truncated"))?;
        py.detach(|| {
            let mut batch = lock(&self.batch);
            if batch.needs_reset {
                return Err(env_error(EnvError::NeedsReset));
            }
            let (n, ad) = (batch.envs.len(), batch.envs.action_dim());
            check_count(n * ad, actions.len(), "action values")?;
            check_count(n * batch.envs.obs_dim(), obs.len(), "observation values")?;
            check_finite(&actions, ad)?;
            for (len, what) in [
                (seeds.len(), "seeds"),
                (rewards.len(), "rewards"),
                (terminated.len(), "terminated flags"),
                (truncated.len(), "truncated flags"),
            ] {
                check_count(n, len, what)?;
            }
            let transitions = batch.envs.step_autoreset(&actions, &seeds, obs).map_err(env_error)?;
            for (i, t) in transitions.iter().enumerate() {
                rewards[i] = f64::from(t.reward);
                terminated[i] = t.terminated;
                truncated[i] = t.truncated;
            }
            Ok(transitions.iter().filter(|t| t.done()).count())
        })
    }

    /// For benchmarks: `steps` steps of the whole batch with uniform random actions from
    /// `seed`, entirely in Rust (autoreset as in `step`), to compare the Python-driven rate with.
    fn step_random(&self, py: Python<'_>, steps: usize, seed: u64) -> PyResult<()> {
        py.detach(|| {
            let mut batch = lock(&self.batch);
            if batch.needs_reset {
                return Err(EnvError::NeedsReset);
            }
            let (n, ad) = (batch.envs.len(), batch.envs.action_dim());
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            let (mut actions, mut obs) = (vec![0.0; n * ad], vec![0.0; n * batch.envs.obs_dim()]);
            let seeds: Vec<u64> = (0..n as u64).collect();
            for _ in 0..steps {
                actions.iter_mut().for_each(|a| *a = rng.random_range(-1.0..=1.0));
                batch.envs.step_autoreset(&actions, &seeds, &mut obs)?;
            }
            Ok(())
        })
        .map_err(env_error)
    }
}

/// The rows of a 2-D array as vectors.
fn rows(array: &PyReadonlyArray2<'_, f32>) -> PyResult<Vec<Vec<f32>>> {
    let cols = array.shape()[1];
    let data = array.as_slice().map_err(|_| not_contiguous("designs"))?;
    if data.is_empty() {
        return Err(env_error(EnvError::VecEnvCount { envs: 0, got: 0, what: "designs" }));
    }
    Ok(data.chunks(cols.max(1)).map(<[f32]>::to_vec).collect())
}

fn check_count(expected: usize, got: usize, what: &'static str) -> PyResult<()> {
    if expected == got { Ok(()) } else { Err(PyValueError::new_err(format!("expected {expected} {what}, got {got}"))) }
}

/// Every action value finite, checked before any body moves (a bad row must not leave the
/// batch half-stepped); the error names the env and carries the single env's message.
fn check_finite(actions: &[f32], action_dim: usize) -> PyResult<()> {
    match actions.iter().position(|a| !a.is_finite()) {
        Some(k) => Err(in_env(k / action_dim, EnvError::ActionNotFinite { index: k % action_dim, value: actions[k] })),
        None => Ok(()),
    }
}

/// An env error of body `i`, as a `ValueError` naming it.
fn in_env(i: usize, e: EnvError) -> PyErr {
    match e {
        EnvError::NeedsReset => PyRuntimeError::new_err(format!("env {i}: {e}")),
        other => PyValueError::new_err(format!("env {i}: {other}")),
    }
}
