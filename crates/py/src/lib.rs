//! `coadapt._coadapt`, the Python extension of coadapt (PyO3, abi3 for CPython ≥ 3.9):
//! one body ([`env::PyEnv`]), a batch of bodies with their own designs stepped in parallel
//! ([`batch::BatchEnv`]), trained policies ([`policy::PyPolicy`]) and the run API
//! ([`run::run`], [`run::resume`], [`run::load_config`]). `python/coadapt/` wraps them in
//! Gymnasium's classes; every long call releases the GIL.
#![warn(missing_docs)]

mod batch;
mod env;
mod errors;
mod policy;
mod run;

use pyo3::prelude::*;

#[pymodule]
fn _coadapt(m: &Bound<'_, PyModule>) -> PyResult<()> {
    // SAFETY: module initialisation runs before this module has built any MuJoCo model; it
    // keeps MuJoCo from writing MUJOCO_LOG.TXT into the user's working directory.
    unsafe { coadapt_env::route_mujoco_log_to_log_crate() };
    m.add_class::<env::PyEnv>()?;
    m.add_class::<batch::BatchEnv>()?;
    m.add_class::<policy::PyPolicy>()?;
    m.add_function(wrap_pyfunction!(env::design_space, m)?)?;
    m.add_function(wrap_pyfunction!(env::random_rollout, m)?)?;
    m.add_function(wrap_pyfunction!(env::mjcf, m)?)?;
    m.add_function(wrap_pyfunction!(env::geometry, m)?)?;
    m.add_function(wrap_pyfunction!(run::run, m)?)?;
    m.add_function(wrap_pyfunction!(run::resume, m)?)?;
    m.add_function(wrap_pyfunction!(run::load_config, m)?)?;
    Ok(())
}
