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

pub use estimate::Calibration;

use crate::config::{merge, Config, ConfigError};
use crate::session::config_diff;
use coadapt_env::EnvKind;
use serde::Deserialize;
use std::collections::BTreeSet;
use std::ffi::OsString;
use std::fs::{File, OpenOptions};
use std::io::{self, Write};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::mpsc;
use std::time::{Duration, Instant};

/// A sweep file, as written: what to compare. [`SweepFile::check`] expands it into a [`Sweep`].
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SweepFile {
    /// The methods to compare, in report order. At least one; names unique.
    pub methods: Vec<MethodSpec>,
    /// The seeds every method runs with.
    pub seeds: Seeds,
    /// Bodies every method runs on (unique, at least one); absent = each method's config's env.
    #[serde(default)]
    pub envs: Option<Vec<EnvKind>>,
    /// Overrides applied to every method's config before its own `set` (a shared budget),
    /// nested as in a config file (`[set.designs]`).
    #[serde(default)]
    pub set: toml::Table,
}

/// One method of a sweep: a base config and the fields it changes.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MethodSpec {
    /// Label in reports and name of its directory: letters, digits, `.`, `_`, `-`.
    pub name: String,
    /// A config file, relative to the sweep file's folder, or a preset name (paper, cpu, smoke).
    pub config: String,
    /// Fields to override in that config, nested as in a config file (`set.designs.total = 10`).
    /// `name` and `seed` are set by the sweep and cannot be overridden.
    #[serde(default)]
    pub set: toml::Table,
}

/// Which seeds every method runs with.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(untagged, expecting = "a number of seeds (`seeds = 5` for 0..5) or a list of seeds (`seeds = [0, 3]`)")]
pub enum Seeds {
    /// `seeds = n`: the seeds 0, 1, …, n−1. At least 1.
    Count(u64),
    /// `seeds = [a, b, …]`: these seeds, in this order. Non-empty, unique.
    List(Vec<u64>),
}

impl Seeds {
    fn expand(&self) -> Vec<u64> {
        match self {
            Self::Count(n) => (0..*n).collect(),
            Self::List(seeds) => seeds.clone(),
        }
    }
}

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
    /// A field's value is outside its allowed range.
    #[error("{field} = {value}: {allowed}")]
    Range {
        /// Dotted path of the field, as in the file.
        field: String,
        /// The rejected value.
        value: String,
        /// The allowed range, in words.
        allowed: String,
    },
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
        matches!(self, Self::Parse { .. } | Self::Range { .. } | Self::Method { .. } | Self::TaskIndex { .. })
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

impl SweepFile {
    /// Parses a sweep file's text; `path` only names it in errors.
    pub fn from_toml(text: &str, path: &Path) -> Result<Self, SweepError> {
        toml::from_str(text).map_err(|e| SweepError::Parse { path: path.to_path_buf(), message: e.to_string().trim_end().to_string() })
    }

    /// Validates every field and resolves every run's config; config files are looked up
    /// relative to `base` (the sweep file's folder) before preset names.
    pub fn check(self, base: &Path) -> Result<Sweep, SweepError> {
        if self.methods.is_empty() {
            return Err(range("methods", "[]", "must list at least one method"));
        }
        for (i, method) in self.methods.iter().enumerate() {
            check_name(&format!("methods[{i}].name"), &method.name)?;
        }
        unique("methods.name", self.methods.iter().map(|m| m.name.clone()))?;
        let seeds = self.seeds.expand();
        if seeds.is_empty() {
            return Err(range("seeds", "0", "must be at least 1 (or a non-empty list)"));
        }
        unique("seeds", seeds.iter().copied())?;
        if let Some(envs) = &self.envs {
            if envs.is_empty() {
                return Err(range("envs", "[]", "must list at least one env, or be left out"));
            }
            unique("envs", envs.iter().map(|e| e.name()))?;
        }
        let mut runs = Vec::new();
        for method in &self.methods {
            let base_cfg = method.resolve(base, &self.set)?;
            let envs = self.envs.clone().unwrap_or_else(|| vec![base_cfg.env]);
            for env in envs {
                for &seed in &seeds {
                    let config = Config { env, seed, ..base_cfg.clone() };
                    config.clone().check().map_err(|source| SweepError::Method { method: method.name.clone(), source })?;
                    runs.push(Run { index: runs.len(), method: method.name.clone(), env, seed, config });
                }
            }
        }
        Ok(Sweep { runs })
    }
}

impl MethodSpec {
    /// The base config with the sweep's `shared` overrides, then the method's, applied and the
    /// method's name set.
    fn resolve(&self, base: &Path, shared: &toml::Table) -> Result<Config, SweepError> {
        let err = |source| SweepError::Method { method: self.name.clone(), source };
        for field in ["name", "seed"] {
            if let Some(value) = self.set.get(field).or(shared.get(field)) {
                return Err(err(ConfigError::Range {
                    field: format!("set.{field}"),
                    value: value.to_string(),
                    allowed: "set by the sweep (method name, seeds), not overridable".into(),
                }));
            }
        }
        let file = base.join(&self.config);
        let cfg = if file.is_file() { Config::load(&file.to_string_lossy()) } else { Config::load(&self.config) };
        let cfg = cfg.map_err(|e| match e {
            ConfigError::UnknownPreset(_) => {
                err(ConfigError::Parse(format!("config = '{}': no file {} and no preset of that name", self.config, file.display())))
            }
            other => err(other),
        })?;
        let toml::Value::Table(mut table) = toml::Value::try_from(&cfg).expect("a Config always serializes") else {
            unreachable!("a Config serializes to a table")
        };
        merge(&mut table, shared);
        merge(&mut table, &self.set);
        let mut cfg: Config = toml::Value::Table(table)
            .try_into()
            .map_err(|e: toml::de::Error| err(ConfigError::Parse(format!("set: {}", e.to_string().trim_end()))))?;
        cfg.name = self.name.clone();
        Ok(cfg)
    }
}

fn range(field: &str, value: impl ToString, allowed: &str) -> SweepError {
    SweepError::Range { field: field.into(), value: value.to_string(), allowed: allowed.into() }
}

/// A method name must be one path component that every file system and shell takes as is.
fn check_name(field: &str, name: &str) -> Result<(), SweepError> {
    let ok_char = |c: char| c.is_ascii_alphanumeric() || matches!(c, '.' | '_' | '-');
    if name.is_empty() || name.starts_with('.') || !name.chars().all(ok_char) {
        return Err(range(field, format!("{name:?}"), "letters, digits, '.', '_', '-', not starting with '.'"));
    }
    Ok(())
}

fn unique<T: Ord + std::fmt::Display>(field: &str, values: impl Iterator<Item = T>) -> Result<(), SweepError> {
    let mut seen = BTreeSet::new();
    for value in values {
        if seen.contains(&value) {
            return Err(range(field, &value, "appears twice; every entry must be unique"));
        }
        seen.insert(value);
    }
    Ok(())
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

    /// The task index of the run of `method` on `env` with `seed`, if the sweep has it.
    pub fn index_of(&self, method: &str, env: EnvKind, seed: u64) -> Option<usize> {
        self.runs.iter().position(|r| r.method == method && r.env == env && r.seed == seed)
    }
}

/// What became of one run.
#[derive(Clone, Debug, PartialEq)]
pub enum Outcome {
    /// It had finished before (`DONE`): not run again.
    AlreadyDone,
    /// It ran to the end: started fresh, or resumed.
    Finished {
        /// Whether it continued an unfinished run.
        resumed: bool,
        /// Wall time of this attempt.
        elapsed: Duration,
    },
    /// It could not run or did not finish.
    Failed {
        /// Why, in one line (the child's last error line where there is one).
        reason: String,
        /// The run's log.
        log: PathBuf,
    },
}

/// Hooks for progress display; called on the thread that called [`Runner::run`].
pub trait SweepObserver {
    /// A child process for the run started.
    fn started(&mut self, _run: &Run, _resumed: bool) {}
    /// The run reached its outcome (every selected run reaches exactly one).
    fn finished(&mut self, _run: &Run, _outcome: &Outcome) {}
}

/// The outcome of every selected run, in task-index order.
#[derive(Clone, Debug, PartialEq)]
pub struct SweepSummary {
    /// `(task index, outcome)`.
    pub outcomes: Vec<(usize, Outcome)>,
}

impl SweepSummary {
    /// True when every selected run is finished.
    pub fn all_ok(&self) -> bool {
        self.failures().next().is_none()
    }

    /// The failed runs: `(task index, reason, log)`.
    pub fn failures(&self) -> impl Iterator<Item = (usize, &str, &Path)> {
        self.outcomes.iter().filter_map(|(i, o)| match o {
            Outcome::Failed { reason, log } => Some((*i, reason.as_str(), log.as_path())),
            _ => None,
        })
    }

    /// How many runs had finished before this sweep.
    pub fn already_done(&self) -> usize {
        self.outcomes.iter().filter(|(_, o)| *o == Outcome::AlreadyDone).count()
    }
}

/// Runs sweep runs as `coadapt run` child processes, a bounded number at once.
#[derive(Clone, Debug)]
pub struct Runner {
    exe: PathBuf,
    jobs: usize,
    threads_per_run: Option<usize>,
}

enum Event {
    Started(usize, bool),
    Finished(usize, Outcome),
}

impl Runner {
    /// Children are `exe run …` (the `coadapt` binary), at most `jobs` (≥ 1) at once.
    pub fn new(exe: impl Into<PathBuf>, jobs: usize) -> Self {
        Self { exe: exe.into(), jobs: jobs.max(1), threads_per_run: None }
    }

    /// Sets `RAYON_NUM_THREADS` for every child, so that `jobs` runs share the cores instead of
    /// each spawning one thread per core.
    pub fn threads_per_run(mut self, threads: usize) -> Self {
        self.threads_per_run = Some(threads.max(1));
        self
    }

    /// Runs the runs with these task indices (each ≤ the sweep's last) to their outcomes. A failed
    /// run does not stop the others.
    pub fn run(&self, sweep: &Sweep, out: &Path, indices: &[usize], obs: &mut dyn SweepObserver) -> Result<SweepSummary, SweepError> {
        let runs: Vec<&Run> = indices.iter().map(|&i| sweep.task(i)).collect::<Result<_, _>>()?;
        let next = AtomicUsize::new(0);
        let (tx, rx) = mpsc::channel();
        let mut outcomes = Vec::with_capacity(runs.len());
        std::thread::scope(|scope| {
            for _ in 0..self.jobs.min(runs.len()) {
                let tx = tx.clone();
                let (next, runs) = (&next, &runs);
                scope.spawn(move || {
                    while let Some(run) = runs.get(next.fetch_add(1, Ordering::Relaxed)) {
                        let outcome = self.execute(run, out, &tx);
                        let _ = tx.send(Event::Finished(run.index, outcome));
                    }
                });
            }
            drop(tx);
            for event in rx {
                match event {
                    Event::Started(i, resumed) => obs.started(&sweep.runs[i], resumed),
                    Event::Finished(i, outcome) => {
                        obs.finished(&sweep.runs[i], &outcome);
                        outcomes.push((i, outcome));
                    }
                }
            }
        });
        outcomes.sort_by_key(|(i, _)| *i);
        Ok(SweepSummary { outcomes })
    }

    /// Takes one run to its outcome, holding a lock on its log throughout.
    fn execute(&self, run: &Run, out: &Path, tx: &mpsc::Sender<Event>) -> Outcome {
        let log_path = run.log(out);
        let failed = |reason: String| Outcome::Failed { reason, log: log_path.clone() };
        let log = match open_locked_log(run, out) {
            Ok(log) => log,
            Err(e) => return failed(e.to_string()),
        };
        let status = match run.status(out) {
            Ok(RunStatus::Done) => return Outcome::AlreadyDone,
            Ok(status) => status,
            Err(e) => return failed(e.to_string()),
        };
        let resumed = status == RunStatus::Unfinished;
        let _ = tx.send(Event::Started(run.index, resumed));
        let start = Instant::now();
        match self.run_child(run, out, resumed, log) {
            Ok(()) if run.dir(out).join("DONE").exists() => Outcome::Finished { resumed, elapsed: start.elapsed() },
            Ok(()) => failed("the run exited successfully but wrote no DONE".into()),
            Err(reason) => failed(reason),
        }
    }

    /// Runs the child to its exit; `Err` says why it failed.
    fn run_child(&self, run: &Run, out: &Path, resume: bool, mut log: File) -> Result<(), String> {
        if !resume {
            write_config(run, out).map_err(|e| e.to_string())?;
        }
        let args = run.child_args(out, resume);
        let line = args.iter().map(|a| a.to_string_lossy()).collect::<Vec<_>>().join(" ");
        writeln!(log, "== coadapt sweep, task {}: {} {line}", run.index, self.exe.display()).map_err(|e| e.to_string())?;
        let stderr = log.try_clone().map_err(|e| e.to_string())?;
        let mut cmd = Command::new(&self.exe);
        cmd.args(&args).stdin(Stdio::null()).stdout(log).stderr(stderr);
        if let Some(threads) = self.threads_per_run.filter(|_| std::env::var_os("RAYON_NUM_THREADS").is_none()) {
            cmd.env("RAYON_NUM_THREADS", threads.to_string());
        }
        let status = cmd.status().map_err(|e| format!("cannot start {}: {e}", self.exe.display()))?;
        if status.success() {
            return Ok(());
        }
        let why = last_error_line(&run.log(out)).unwrap_or_default();
        Err(format!("{status}{}{why}", if why.is_empty() { "" } else { ": " }))
    }
}

/// Opens (appends to) the run's log and locks it: the lock is held, through the child's copies
/// of the file, until the child exits, so two sweeps never run the same run at once.
fn open_locked_log(run: &Run, out: &Path) -> Result<File, SweepError> {
    let dir = run.dir(out);
    std::fs::create_dir_all(&dir).map_err(io_at(&dir))?;
    let path = run.log(out);
    let log = OpenOptions::new().create(true).append(true).open(&path).map_err(io_at(&path))?;
    match log.try_lock() {
        Ok(()) => Ok(log),
        Err(std::fs::TryLockError::WouldBlock) => Err(SweepError::Busy(dir)),
        Err(std::fs::TryLockError::Error(e)) => Err(io_at(&path)(e)),
    }
}

fn write_config(run: &Run, out: &Path) -> Result<(), SweepError> {
    let path = run.config_path(out);
    let parent = path.parent().expect("config path has a folder");
    std::fs::create_dir_all(parent).map_err(io_at(parent))?;
    std::fs::write(&path, run.config.to_toml()).map_err(io_at(&path))
}

/// The child's last `error:` line (how `coadapt run` reports a failure), if any.
fn last_error_line(log: &Path) -> Option<String> {
    let text = std::fs::read_to_string(log).ok()?;
    text.lines().rev().find(|l| l.starts_with("error:")).map(|l| l.trim_start_matches("error:").trim().to_string())
}

/// Options of the emitted Slurm job-array script.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SlurmOptions {
    /// `--job-name`.
    pub job_name: String,
    /// `--partition`, if any.
    pub partition: Option<String>,
    /// `--time` (Slurm's formats: `MM`, `HH:MM:SS`, `D-HH`), if any.
    pub time: Option<String>,
    /// `--cpus-per-task`; also each run's `RAYON_NUM_THREADS`. At least 1.
    pub cpus_per_task: usize,
    /// At most this many tasks at once (`--array=0-N%limit`), if any.
    pub array_limit: Option<usize>,
    /// Further `#SBATCH` options, passed as written (e.g. `--mem=4G`, `--account=rl`).
    pub extra: Vec<String>,
}

impl Sweep {
    /// An `sbatch` script whose array task `k` runs task `k` of this sweep: `exe sweep --config
    /// sweep_file --out out --task-index $SLURM_ARRAY_TASK_ID`. Paths should be absolute, since
    /// the job starts wherever Slurm puts it; Slurm's own output goes to `out/.sweep/slurm/`.
    pub fn slurm_script(&self, opts: &SlurmOptions, exe: &Path, sweep_file: &Path, out: &Path) -> String {
        let last = self.runs.len().saturating_sub(1);
        let limit = opts.array_limit.map(|l| format!("%{l}")).unwrap_or_default();
        let mut lines = vec![
            "#!/bin/bash".to_string(),
            format!("# {} runs of the sweep {}; task k = run k of `coadapt sweep --list`.", self.runs.len(), sweep_file.display()),
            format!("#SBATCH --job-name={}", opts.job_name),
            format!("#SBATCH --array=0-{last}{limit}"),
            format!("#SBATCH --cpus-per-task={}", opts.cpus_per_task.max(1)),
            "#SBATCH --ntasks=1".to_string(),
            format!("#SBATCH --output={}/%A_%a.out", out.join(".sweep/slurm").display()),
        ];
        lines.extend(opts.partition.iter().map(|p| format!("#SBATCH --partition={p}")));
        lines.extend(opts.time.iter().map(|t| format!("#SBATCH --time={t}")));
        lines.extend(opts.extra.iter().map(|x| format!("#SBATCH {x}")));
        lines.extend([
            "set -euo pipefail".to_string(),
            "export RAYON_NUM_THREADS=\"${SLURM_CPUS_PER_TASK:-1}\"".to_string(),
            format!(
                "exec {} sweep --config {} --out {} --task-index \"$SLURM_ARRAY_TASK_ID\"",
                shell_quote(exe),
                shell_quote(sweep_file),
                shell_quote(out)
            ),
        ]);
        lines.join("\n") + "\n"
    }
}

/// `path` in single quotes for a POSIX shell.
fn shell_quote(path: &Path) -> String {
    format!("'{}'", path.to_string_lossy().replace('\'', r"'\''"))
}
