//! The run API: `coadapt.run` and `coadapt.resume` drive the CLI's loop (`coadapt::run`)
//! with the GIL released; Ctrl-C checkpoints first, as in the CLI.

use crate::errors::run_error;
use coadapt::session::{self, Session};
use coadapt::{Config, DesignRecord, Observer, RunError};
use indicatif::{ProgressBar, ProgressStyle};
use pyo3::exceptions::{PyKeyboardInterrupt, PyValueError};
use pyo3::prelude::*;
use std::path::{Path, PathBuf};

/// Starts a run of `config` (a file or a preset name) in `out` and runs it to the end;
/// returns the run directory. `seed` overrides the config's seed; `out` defaults to
/// `runs/<config>-seed<seed>`.
#[pyfunction]
#[pyo3(signature = (config = "cpu", seed = None, out = None, progress = true))]
pub fn run(py: Python<'_>, config: &str, seed: Option<u64>, out: Option<PathBuf>, progress: bool) -> PyResult<PathBuf> {
    let mut cfg = Config::load(config).map_err(|e| PyValueError::new_err(e.to_string()))?;
    if let Some(seed) = seed {
        cfg.seed = seed;
    }
    let out = out.unwrap_or_else(|| default_out(config, cfg.seed));
    let session = session::start(cfg, &out).map_err(run_error)?;
    drive(py, session, progress)
}

/// Continues the unfinished run in `run_dir` from its newest checkpoint, with its own config.
#[pyfunction]
#[pyo3(signature = (run_dir, progress = true))]
pub fn resume(py: Python<'_>, run_dir: PathBuf, progress: bool) -> PyResult<PathBuf> {
    let session = session::resume(&run_dir, None, false).map_err(run_error)?;
    drive(py, session, progress)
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

/// Runs the session to its end without the GIL. A signal that Python turns into an exception
/// (Ctrl-C: `KeyboardInterrupt`) stops the loop at the end of the episode, after a checkpoint,
/// and is raised with the way to continue.
fn drive(py: Python<'_>, session: Session, progress: bool) -> PyResult<PathBuf> {
    let mut observer = Progress::new(&session, progress);
    let Session { cfg, mut dir, state } = session;
    let result = py.detach(|| coadapt::run(&cfg, &mut dir, state, &mut observer));
    observer.bar.finish();
    match (result, observer.interrupt) {
        (Err(RunError::Interrupted { dir }), Some(err)) if err.is_instance_of::<PyKeyboardInterrupt>(py) => {
            Err(PyKeyboardInterrupt::new_err(format!("stopped after a checkpoint; continue with coadapt.resume('{}')", dir.display())))
        }
        (Err(RunError::Interrupted { .. }), Some(err)) => Err(err),
        (result, _) => result.map(|_| dir.root().to_path_buf()).map_err(run_error),
    }
}

/// A progress bar over all training episodes of the run (hidden without `progress`), and the
/// check for Python signals after every episode.
struct Progress {
    bar: ProgressBar,
    total_designs: usize,
    /// The exception a signal handler raised; the loop then stops.
    interrupt: Option<PyErr>,
}

impl Progress {
    fn new(session: &Session, progress: bool) -> Self {
        let budget = &session.cfg.designs();
        let total: usize = (0..budget.total).map(|i| budget.episodes_for(i)).sum();
        let done: usize = session.state.history.iter().map(|r| r.returns.len()).sum();
        let bar = if progress { ProgressBar::new(total as u64) } else { ProgressBar::hidden() };
        bar.set_style(
            ProgressStyle::with_template("{prefix} [{bar:30}] {pos}/{len} episodes, ETA {eta} | {msg}")
                .expect("valid template")
                .progress_chars("=> "),
        );
        bar.set_position(done as u64);
        Self { bar, total_designs: budget.total, interrupt: None }
    }
}

impl Observer for Progress {
    fn design_started(&mut self, record: &DesignRecord, _episodes: usize, _episode: usize) {
        self.bar.set_prefix(format!("design {}/{} ({})", record.index + 1, self.total_designs, record.kind.as_str()));
    }

    fn episode_finished(&mut self, _design: usize, _episode: usize, eval_return: f32) {
        self.bar.inc(1);
        self.bar.set_message(format!("eval return {eval_return:.1}"));
    }

    fn stop_requested(&mut self) -> bool {
        if let Err(err) = Python::attach(|py| py.check_signals()) {
            self.interrupt = Some(err);
        }
        self.interrupt.is_some()
    }
}
