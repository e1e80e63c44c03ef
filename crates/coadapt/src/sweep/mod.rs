//! Sweeps: many runs (methods × bodies × seeds) from one file, run as local processes or as a
//! Slurm job array, into one directory layout.
//!
//! A sweep file (TOML):
//!
//! ```toml
//! seeds = 5                    # seeds 0..5; or a list: seeds = [0, 3, 7]
//! envs = ["half-cheetah"]      # optional: every method on each body; absent = each config's env
//!
//! [[methods]]
//! name = "baseline"            # the method label (Config.name) and its directory
//! config = "cpu"               # a config file (relative to this file) or a preset name
//!
//! [[methods]]
//! name = "ratio-2"
//! config = "cpu"
//! set.method.schedule = { ratio = { explore = 2 } }   # field overrides, as in a config file
//!
//! [set.designs]                # overrides for every method, applied before each method's own
//! total = 20
//! ```
//!
//! Expansion is row-major in file order: methods, then envs, then seeds, so the run with task
//! index `k` (0-based) is `methods[k / (E·S)]`, `envs[(k / S) % E]`, `seeds[k % S]`. Appending a
//! method keeps every earlier index. Each run lives in
//!
//! ```text
//! OUT/<method>/<env>/seed-<n>/          a run directory (see crate::rundir), plus run.log
//! OUT/.sweep/configs/<method>/<env>/seed-<n>.toml   the resolved config it was started with
//! ```
//!
//! The env level is there even with one body, so that adding a body never moves a result.

mod estimate;
mod file;
mod local;
mod slurm;

pub use estimate::Calibration;
pub use file::{MethodSpec, Seeds, SweepFile};
pub use local::{Outcome, Runner, SweepObserver, SweepSummary};
pub use slurm::SlurmOptions;

use crate::config::{Config, ConfigError};
use crate::session::config_diff;
use coadapt_env::EnvKind;
use coadapt_params::Invalid;
use std::ffi::OsString;
use std::io;
use std::path::{Path, PathBuf};

/// Why a sweep cannot be expanded or one of its runs cannot be run.
#[derive(Debug, thiserror::Error)]
pub enum SweepError {
    /// The file does not parse or does not match the schema.
    #[error("{path}: {message}")]
    Parse {
        /// The sweep file.
        path: PathBuf,
        /// What the parser said.
        message: String,
    },
    /// A field of the sweep file is not allowed.
    #[error(transparent)]
    Invalid(#[from] Invalid),
    /// A method's resolved config is invalid.
    #[error("method '{method}': {source}")]
    Method {
        /// The method's name.
        method: String,
        /// What is wrong with its config.
        source: ConfigError,
    },
    /// A task index past the last run.
    #[error("task index {index} is out of range: the sweep has {count} runs (0..={last})", last = count.saturating_sub(1))]
    TaskIndex {
        /// The requested index.
        index: usize,
        /// Number of runs.
        count: usize,
    },
    /// A run directory holds a run of a different config than the sweep now asks for.
    #[error("{dir} was run with another config than the sweep's (changed sweep file?):\n{diff}")]
    ConfigChanged {
        /// The run directory.
        dir: PathBuf,
        /// The fields that differ, `field: run's -> sweep's`.
        diff: String,
    },
    /// Another process holds the run (its `run.log` is locked).
    #[error("{0} is being run by another process (its run.log is locked)")]
    Busy(PathBuf),
    /// A file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// What the OS said.
        source: io::Error,
    },
}

impl SweepError {
    /// True for errors in what the user asked (exit code 2), false for failures while running.
    pub fn is_usage(&self) -> bool {
        matches!(self, Self::Parse { .. } | Self::Invalid(_) | Self::Method { .. } | Self::TaskIndex { .. })
    }
}

fn io_at(path: &Path) -> impl FnOnce(io::Error) -> SweepError + '_ {
    move |source| SweepError::Io { path: path.to_path_buf(), source }
}

/// One run of a sweep: its place in the task array and its resolved config.
#[derive(Clone, Debug, PartialEq)]
pub struct Run {
    /// Task index (0-based, = `SLURM_ARRAY_TASK_ID`).
    pub index: usize,
    /// The method's name.
    pub method: String,
    /// The body.
    pub env: EnvKind,
    /// The seed.
    pub seed: u64,
    /// The checked config the run is started with (name, env and seed set).
    pub config: Config,
}

impl Run {
    /// The run's directory relative to the sweep's output: `<method>/<env>/seed-<n>`.
    pub fn rel_dir(&self) -> PathBuf {
        [self.method.as_str(), self.env.name(), &format!("seed-{}", self.seed)].iter().collect()
    }

    /// The run's directory under `out`.
    pub fn dir(&self, out: &Path) -> PathBuf {
        out.join(self.rel_dir())
    }

    /// The log of the shared preset phase of this run's body and seed (`coadapt presets`).
    pub fn presets_log(&self, out: &Path) -> PathBuf {
        out.join(".sweep/presets").join(self.env.name()).join(format!("seed-{}.log", self.seed))
    }

    /// The run's log (its child process's stdout and stderr).
    pub fn log(&self, out: &Path) -> PathBuf {
        self.dir(out).join("run.log")
    }

    /// Where the resolved config is written for `coadapt run --config`.
    pub fn config_path(&self, out: &Path) -> PathBuf {
        out.join(".sweep/configs").join(self.method.as_str()).join(self.env.name()).join(format!("seed-{}.toml", self.seed))
    }

    /// Where the run stands in `out`; an error if its directory holds a run of another config.
    pub fn status(&self, out: &Path) -> Result<RunStatus, SweepError> {
        let dir = self.dir(out);
        let path = dir.join("config.toml");
        let text = match std::fs::read_to_string(&path) {
            Ok(text) => text,
            Err(e) if e.kind() == io::ErrorKind::NotFound => return Ok(RunStatus::Fresh),
            Err(e) => return Err(io_at(&path)(e)),
        };
        let saved = Config::from_toml(&text).map_err(|e| SweepError::Parse { path: path.clone(), message: e.to_string() })?;
        if saved != self.config {
            return Err(SweepError::ConfigChanged { diff: config_diff(&saved, &self.config), dir });
        }
        Ok(if dir.join("DONE").exists() { RunStatus::Done } else { RunStatus::Unfinished })
    }

    /// The arguments of the `coadapt run` child that starts the run, or resumes it.
    pub fn child_args(&self, out: &Path, resume: bool) -> Vec<OsString> {
        let mut args: Vec<OsString> = vec!["run".into(), "--quiet".into()];
        if resume {
            args.extend(["--resume".into(), self.dir(out).into()]);
        } else {
            args.extend([
                "--config".into(),
                self.config_path(out).into(),
                "--seed".into(),
                self.seed.to_string().into(),
                "--out".into(),
                self.dir(out).into(),
            ]);
        }
        args
    }
}

/// Where a run stands on disk.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RunStatus {
    /// Not started (no `config.toml`).
    Fresh,
    /// Started, not finished: it is resumed from its newest checkpoint.
    Unfinished,
    /// Finished (`DONE`): skipped.
    Done,
}

/// A checked, expanded sweep: its runs in task-index order.
#[derive(Clone, Debug, PartialEq)]
pub struct Sweep {
    runs: Vec<Run>,
}

impl Sweep {
    /// Reads, validates and expands the sweep file at `path`.
    pub fn load(path: &Path) -> Result<Self, SweepError> {
        let text = std::fs::read_to_string(path).map_err(io_at(path))?;
        let base = path.parent().unwrap_or(Path::new("."));
        SweepFile::from_toml(&text, path)?.check(base)
    }

    /// Every run, in task-index order.
    pub fn runs(&self) -> &[Run] {
        &self.runs
    }

    /// The run with task index `index`.
    pub fn task(&self, index: usize) -> Result<&Run, SweepError> {
        self.runs.get(index).ok_or(SweepError::TaskIndex { index, count: self.runs.len() })
    }

    /// The runs among `indices` that can train their presets once, in groups of two or more
    /// (task indices, ascending): runs of one body and seed whose preset phases are equal
    /// ([`crate::presets::preset_phase`]).
    pub fn preset_groups(&self, indices: &[usize]) -> Vec<Vec<usize>> {
        let mut groups: Vec<(Config, Vec<usize>)> = Vec::new();
        for &i in indices {
            let Some(phase) = self.runs.get(i).and_then(|r| crate::presets::preset_phase(&r.config)) else { continue };
            match groups.iter_mut().find(|(p, _)| *p == phase) {
                Some((_, members)) => members.push(i),
                None => groups.push((phase, vec![i])),
            }
        }
        groups.into_iter().map(|(_, members)| members).filter(|m| m.len() >= 2).collect()
    }

    /// `indices` in the order a local sweep runs them: seed by seed, in the file's order of seeds,
    /// each seed's runs in task order. A sweep cut short then leaves whole seeds, each with every
    /// method, which is what a paired comparison of methods needs; task indices do not change.
    pub fn seed_major(&self, indices: &[usize]) -> Vec<usize> {
        let seed_rank = |seed: u64| self.runs.iter().position(|r| r.seed == seed);
        let mut order = indices.to_vec();
        order.sort_by_key(|&i| (self.runs.get(i).and_then(|r| seed_rank(r.seed)), i));
        order
    }

    /// The task index of the run of `method` on `env` with `seed`, if the sweep has it.
    pub fn index_of(&self, method: &str, env: &EnvKind, seed: u64) -> Option<usize> {
        self.runs.iter().position(|r| r.method == method && &r.env == env && r.seed == seed)
    }
}
