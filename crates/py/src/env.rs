//! One body as a Python object: the core of `coadapt.envs.CoadaptEnv`.

use crate::errors::{env_error, not_contiguous};
use coadapt_env::{BodyEnv, Env, EnvError, EnvKind, random_policy, render, rollout};
use numpy::{PyArray1, PyArray2, PyArray3, PyArrayMethods, PyReadonlyArrayDyn};
use pyo3::exceptions::PyRuntimeError;
use pyo3::prelude::*;
use std::sync::{Mutex, MutexGuard};

/// The body `name` names as a config's `env = "…"` does: a shipped body's name or a path to a
/// spec file (whose errors name the bad field).
pub fn env_kind(name: &str) -> Result<EnvKind, EnvError> {
    name.parse()
}

/// Locks `env`; a panic in an earlier call (raised in Python as `PanicException`) leaves the
/// env valid, at worst wanting a reset, so a poisoned lock is taken over.
pub fn lock<T>(env: &Mutex<T>) -> MutexGuard<'_, T> {
    env.lock().unwrap_or_else(|poisoned| poisoned.into_inner())
}

/// One design-parametrised body (`coadapt_env::Env`). Observations end with ξ unless it was
/// made `with_design=False`; stepping releases the GIL.
#[pyclass(name = "Env", module = "coadapt._coadapt", frozen)]
pub struct PyEnv {
    kind: EnvKind,
    /// Observation values returned: the robot's, then (with the design) ξ.
    obs_len: usize,
    env: Mutex<Box<dyn Env>>,
}

#[pymethods]
impl PyEnv {
    /// The body `env` (`"half-cheetah"`, `"walker2d"`, …) with `design`, or its default design;
    /// `with_design=False` drops ξ from the observations it returns.
    #[new]
    #[pyo3(signature = (env, design = None, with_design = true))]
    fn new(env: &str, design: Option<Vec<f32>>, with_design: bool) -> PyResult<Self> {
        let kind = env_kind(env).map_err(env_error)?;
        let env = match design {
            Some(xi) => kind.build_with(&xi).map_err(env_error)?,
            None => kind.build(),
        };
        let obs_len = if with_design { env.obs_dim() } else { env.obs_dim() - env.design().len() };
        Ok(Self { kind, obs_len, env: Mutex::new(env) })
    }

    /// The body's name (a shipped body's, or the `name` of its spec file).
    #[getter]
    fn name(&self) -> String {
        self.kind.name().to_string()
    }

    /// Observation length (robot values, then ξ unless made `with_design=False`).
    #[getter]
    fn obs_dim(&self) -> usize {
        self.obs_len
    }

    /// Action length.
    #[getter]
    fn action_dim(&self) -> usize {
        lock(&self.env).action_dim()
    }

    /// Simulated seconds per step.
    #[getter]
    fn dt(&self) -> f32 {
        lock(&self.env).dt()
    }

    /// Steps after which an episode is truncated.
    #[getter]
    fn max_episode_steps(&self) -> usize {
        lock(&self.env).max_episode_steps()
    }

    /// Episodes truncated because the simulation became unstable, since creation.
    #[getter]
    fn instabilities(&self) -> u64 {
        lock(&self.env).instabilities()
    }

    /// The current design ξ.
    #[getter]
    fn design(&self) -> Vec<f32> {
        lock(&self.env).design().to_vec()
    }

    /// Rebuilds the body for design `xi`; the next call must be `reset`.
    fn set_design(&self, xi: Vec<f32>) -> PyResult<()> {
        lock(&self.env).set_design(&xi).map_err(env_error)
    }

    /// Starts an episode; the same seed gives the same initial state.
    fn reset<'py>(&self, py: Python<'py>, seed: u64) -> Bound<'py, PyArray1<f32>> {
        let mut obs = py.detach(|| lock(&self.env).reset(seed));
        obs.truncate(self.obs_len);
        PyArray1::from_vec(py, obs)
    }

    /// One step: `(obs, reward, terminated, truncated, instabilities)`, with a fresh
    /// observation array; `action` is any contiguous `float32` array of `action_dim` values.
    fn step<'py>(&self, py: Python<'py>, action: PyReadonlyArrayDyn<'py, f32>) -> PyResult<Step<'py>> {
        // Copied: Python code may write to the array while the GIL is released.
        let action = action.as_slice().map_err(|_| not_contiguous("action"))?.to_vec();
        // The lock is taken without the GIL: a thread holding it may be waiting for the GIL.
        let (obs, t, instabilities) = py
            .detach(|| {
                let mut env = lock(&self.env);
                let mut obs = vec![0.0; env.obs_dim()];
                env.step_into(&action, &mut obs).map(|t| (obs, t, env.instabilities()))
            })
            .map_err(env_error)?;
        Ok((PyArray1::from_slice(py, &obs[..self.obs_len]), t.reward, t.terminated, t.truncated, instabilities))
    }

    /// The body drawn by the env's rasteriser (camera on the torso), as a `(height, width, 3)`
    /// `uint8` RGB array.
    fn render_rgb<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray3<u8>>> {
        let frame = lock(&self.env).frame();
        let failed = |e: String| PyRuntimeError::new_err(format!("cannot draw the frame: {e}"));
        let png = render::frame_png(&frame).map_err(|e| failed(e.to_string()))?;
        let pixmap = tiny_skia::Pixmap::decode_png(&png).map_err(|e| failed(e.to_string()))?;
        // The picture is opaque, so premultiplied RGBA is plain RGBA: drop the alpha.
        let rgb: Vec<u8> = pixmap.data().chunks_exact(4).flat_map(|p| [p[0], p[1], p[2]]).collect();
        let shape = [pixmap.height() as usize, pixmap.width() as usize, 3];
        PyArray1::from_vec(py, rgb).reshape(shape)
    }
}

/// A step as Python gets it: observation, reward, terminated, truncated, instabilities so far.
type Step<'py> = (Bound<'py, PyArray1<f32>>, f32, bool, bool, u64);

/// A design space as Python gets it: names, lower bounds, upper bounds, default.
type SpaceParts = (Vec<String>, Vec<f32>, Vec<f32>, Vec<f32>);

/// A rollout as Python gets it: observations, actions, rewards.
type Trajectory<'py> = (Bound<'py, PyArray2<f32>>, Bound<'py, PyArray2<f32>>, Bound<'py, PyArray1<f32>>);

/// The names, lower bounds, upper bounds and default of env `env`'s design space.
#[pyfunction]
pub fn design_space(env: &str) -> PyResult<SpaceParts> {
    let space = env_kind(env).map_err(env_error)?.design_space();
    Ok((space.names().to_vec(), space.lower().to_vec(), space.upper().to_vec(), space.default_design().to_vec()))
}

/// `coadapt_env::rollout` of the uniform random policy of `policy_seed` (what
/// `coadapt env rollout --policy random` draws) on body `env` with `design`, from
/// `reset(seed)`, for at most `steps` steps: `(obs, actions, rewards)`, where row t of `obs`
/// is what the policy saw before action t. A trajectory computed by the Rust library alone,
/// for checking other drivers of the same env against.
#[pyfunction]
pub fn random_rollout<'py>(
    py: Python<'py>,
    env: &str,
    design: Vec<f32>,
    seed: u64,
    steps: usize,
    policy_seed: u64,
) -> PyResult<Trajectory<'py>> {
    let mut body = env_kind(env).and_then(|k| k.build_with(&design)).map_err(env_error)?;
    let (od, ad) = (body.obs_dim(), body.action_dim());
    let (mut seen, mut actions) = (Vec::new(), Vec::new());
    let mut policy = random_policy(policy_seed);
    let run = rollout(body.as_mut(), seed, steps, |obs, action| {
        policy(obs, action);
        seen.extend_from_slice(obs);
        actions.extend_from_slice(action);
    })
    .map_err(env_error)?;
    let rows = run.steps();
    Ok((
        PyArray1::from_vec(py, seen).reshape([rows, od])?,
        PyArray1::from_vec(py, actions).reshape([rows, ad])?,
        PyArray1::from_vec(py, run.rewards),
    ))
}

/// The MJCF model of body `env` with `design`, as MuJoCo compiles it for the env.
#[pyfunction]
pub fn mjcf(env: &str, design: Vec<f32>) -> PyResult<String> {
    env_kind(env).and_then(|k| k.mjcf(&design)).map_err(env_error)
}

/// The geometry of body `env`'s compiled model at `design`: per geom `(size, pos)`, per body
/// `(pos, mass)`, in model order (for checking an exported MJCF against the env).
#[pyfunction]
pub fn geometry(env: &str, design: Vec<f32>) -> PyResult<Geometry> {
    let env = env_kind(env).and_then(|k| BodyEnv::new(k.body(), &design)).map_err(env_error)?;
    let m = env.model();
    Ok((m.geom_size().to_vec(), m.geom_pos().to_vec(), m.body_pos().to_vec(), m.body_mass().to_vec()))
}

/// Geom sizes and positions, body positions and masses.
type Geometry = (Vec<[f64; 3]>, Vec<[f64; 3]>, Vec<[f64; 3]>, Vec<f64>);
