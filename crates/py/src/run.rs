//! The run API: `coadapt.run` and `coadapt.resume` drive the CLI's loop (`coadapt::run`)
//! with the GIL released; Ctrl-C (and SIGTERM, through `coadapt.run`) checkpoints first, as in
//! the CLI, and a finished run writes its HTML report as the CLI does.

use crate::errors::run_error;
use coadapt::progress::{RunProgress, View};
use coadapt::session::{self, Session};
use coadapt::{Config, RunError};
use pyo3::exceptions::{PyKeyboardInterrupt, PyRuntimeWarning, PyValueError};
use pyo3::prelude::*;
use std::path::{Path, PathBuf};

/// Starts a run of `config` (a file or a preset name) in `out` and runs it to the end;
/// returns the run directory. `seed` overrides the config's seed; `out` defaults to
/// `runs/<config>-seed<seed>`.
#[pyfunction]
#[pyo3(signature = (config = "cpu", seed = None, out = None, progress = true, report = true))]
pub fn run(py: Python<'_>, config: &str, seed: Option<u64>, out: Option<PathBuf>, progress: bool, report: bool) -> PyResult<PathBuf> {
    let mut cfg = Config::load(config).map_err(|e| PyValueError::new_err(e.to_string()))?;
    if let Some(seed) = seed {
        cfg.seed = seed;
    }
    let out = out.unwrap_or_else(|| default_out(config, cfg.seed));
    let session = session::start(cfg, &out).map_err(run_error)?;
    drive(py, session, progress, report)
}

/// Continues the unfinished run in `run_dir` from its newest checkpoint, with its own config.
#[pyfunction]
#[pyo3(signature = (run_dir, progress = true, report = true))]
pub fn resume(py: Python<'_>, run_dir: PathBuf, progress: bool, report: bool) -> PyResult<PathBuf> {
    let session = session::resume(&run_dir, None, false).map_err(run_error)?;
    drive(py, session, progress, report)
}

/// The resolved config of the run in `run_dir` (its `config.toml`), as JSON.
#[pyfunction]
pub fn load_config(run_dir: PathBuf) -> PyResult<String> {
    let cfg = session::saved_config(&run_dir).map_err(run_error)?;
    serde_json::to_string(&cfg).map_err(|e| PyValueError::new_err(format!("{}: {e}", run_dir.display())))
}

/// `runs/<config name>-seed<seed>`, the name of a file config without its extension.
fn default_out(config: &str, seed: u64) -> PathBuf {
    let name = Path::new(config).file_stem().map_or(config.into(), |s| s.to_string_lossy());
    PathBuf::from("runs").join(format!("{name}-seed{seed}"))
}

/// Runs the session to its end without the GIL, then (with `report`) writes its HTML report
/// to `RUN/report/`; a report that fails is a warning, since the run's results are complete.
/// A signal that Python turns into an exception (Ctrl-C: `KeyboardInterrupt`; SIGTERM:
/// `SystemExit`, see `coadapt.run`) stops the loop at the end of the episode (of the design,
/// when it is the design's last), after a checkpoint, and is raised; the way to continue is in a `KeyboardInterrupt`'s message, and
/// printed to stderr for any other exception.
fn drive(py: Python<'_>, session: Session, progress: bool, report: bool) -> PyResult<PathBuf> {
    let mut interrupt: Option<PyErr> = None;
    let view = if progress { View::auto(false) } else { View::Hidden };
    let mut observer = RunProgress::new(&session, view, || {
        if let Err(err) = Python::attach(|py| py.check_signals()) {
            interrupt = Some(err);
        }
        interrupt.is_some()
    });
    let Session { cfg, mut dir, state } = session;
    let result = py.detach(|| coadapt::run(&cfg, &mut dir, state, &mut observer));
    observer.finish();
    drop(observer);
    match (result, interrupt) {
        (Err(RunError::Interrupted { dir }), Some(err)) => {
            let hint = format!("stopped after a checkpoint; continue with coadapt.resume('{}')", dir.display());
            if err.is_instance_of::<PyKeyboardInterrupt>(py) {
                return Err(PyKeyboardInterrupt::new_err(hint));
            }
            eprintln!("{hint}");
            Err(err)
        }
        (Ok(_), _) if report => {
            if let Err(e) = py.detach(|| coadapt_report::generate_for_run(dir.root())) {
                let warning = py.get_type::<PyRuntimeWarning>();
                PyErr::warn(py, &warning, &std::ffi::CString::new(format!("the run finished, but its report failed: {e}"))?, 1)?;
            }
            Ok(dir.root().to_path_buf())
        }
        (result, _) => result.map(|_| dir.root().to_path_buf()).map_err(run_error),
    }
}
