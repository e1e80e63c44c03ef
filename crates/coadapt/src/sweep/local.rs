//! Local sweeps: the runs as child processes of this one, a few at a time, each logging to its
//! own run.log; a restart skips finished runs and resumes unfinished ones. First, the methods
//! of each seed train their presets once (`coadapt presets`), where they can; then the runs go
//! seed by seed, so that a sweep cut short leaves whole seeds.

use super::{Run, RunStatus, Sweep, SweepError, io_at};
use std::fs::{File, OpenOptions};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::mpsc;
use std::time::{Duration, Instant};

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
    /// A signal stopped the sweep; the run got it too and checkpointed (it resumes next time).
    Stopped,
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
    /// The shared preset phase of `runs` (one seed) ended: `Ok` holds what `coadapt presets`
    /// said of it (trained once, not shared and why, already past, or parted), `Err` why it failed. Each run
    /// goes on alone either way.
    fn presets_finished(&mut self, _runs: &[&Run], _result: &Result<String, String>) {}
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

    /// How many runs a stop signal interrupted (each checkpointed).
    pub fn stopped(&self) -> usize {
        self.outcomes.iter().filter(|(_, o)| *o == Outcome::Stopped).count()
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
    share_presets: bool,
    stop: Arc<AtomicUsize>,
}

enum Event {
    Started(usize, bool),
    Finished(usize, Outcome),
    PresetsFinished(Vec<usize>, Result<String, String>),
}

impl Runner {
    /// Children are `exe run …` (the `coadapt` binary), at most `jobs` (≥ 1) at once.
    pub fn new(exe: impl Into<PathBuf>, jobs: usize) -> Self {
        Self { exe: exe.into(), jobs: jobs.max(1), threads_per_run: None, share_presets: true, stop: Arc::default() }
    }

    /// The signal number the caller's handler sets when the sweep is asked to stop (0 = go
    /// on): the runner then sends that signal to every child it runs, so that each
    /// checkpoints, and starts no more.
    pub fn stop_on(mut self, signal: Arc<AtomicUsize>) -> Self {
        self.stop = signal;
        self
    }

    fn stop_signal(&self) -> usize {
        self.stop.load(Ordering::Relaxed)
    }

    /// Whether the methods of a seed train their presets once before the runs (default: yes;
    /// the runs end bit for bit as without it).
    pub fn share_presets(mut self, share: bool) -> Self {
        self.share_presets = share;
        self
    }

    /// Sets `RAYON_NUM_THREADS` for every child, so that `jobs` runs share the cores instead of
    /// each spawning one thread per core.
    pub fn threads_per_run(mut self, threads: usize) -> Self {
        self.threads_per_run = Some(threads.max(1));
        self
    }

    /// Runs the runs with these task indices (each ≤ the sweep's last) to their outcomes, seed by
    /// seed ([`Sweep::seed_major`]). A failed run does not stop the others.
    pub fn run(&self, sweep: &Sweep, out: &Path, indices: &[usize], obs: &mut dyn SweepObserver) -> Result<SweepSummary, SweepError> {
        indices.iter().try_for_each(|&i| sweep.task(i).map(drop))?;
        let runs: Vec<&Run> = sweep.seed_major(indices).into_iter().map(|i| &sweep.runs[i]).collect();
        let mut outcomes = Vec::with_capacity(runs.len());
        let mut on_event = |event| match event {
            Event::Started(i, resumed) => obs.started(&sweep.runs[i], resumed),
            Event::Finished(i, outcome) => {
                obs.finished(&sweep.runs[i], &outcome);
                outcomes.push((i, outcome));
            }
            Event::PresetsFinished(group, result) => {
                let runs: Vec<&Run> = group.iter().map(|&i| &sweep.runs[i]).collect();
                obs.presets_finished(&runs, &result);
            }
        };
        if self.share_presets {
            let groups: Vec<Vec<&Run>> =
                sweep.preset_groups(indices).into_iter().map(|g| g.iter().map(|&i| &sweep.runs[i]).collect()).collect();
            self.each(&groups, &mut on_event, |group, tx| {
                if let Some(result) = self.execute_presets(group, out) {
                    let _ = tx.send(Event::PresetsFinished(group.iter().map(|r| r.index).collect(), result));
                }
            });
        }
        self.each(&runs, &mut on_event, |run, tx| {
            let outcome = self.execute(run, out, tx);
            let _ = tx.send(Event::Finished(run.index, outcome));
        });
        outcomes.sort_by_key(|(i, _)| *i);
        Ok(SweepSummary { outcomes })
    }

    /// `work` on every item, at most `jobs` at once; the events the workers send are handled
    /// here, on the calling thread.
    fn each<T: Sync>(&self, items: &[T], on_event: &mut dyn FnMut(Event), work: impl Fn(&T, &mpsc::Sender<Event>) + Sync) {
        let next = AtomicUsize::new(0);
        let (tx, rx) = mpsc::channel();
        std::thread::scope(|scope| {
            for _ in 0..self.jobs.min(items.len()) {
                let (tx, next, work) = (tx.clone(), &next, &work);
                scope.spawn(move || {
                    while let Some(item) = items.get(next.fetch_add(1, Ordering::Relaxed)).filter(|_| self.stop_signal() == 0) {
                        work(item, &tx);
                    }
                });
            }
            drop(tx);
            rx.into_iter().for_each(on_event);
        });
    }

    /// The shared preset phase of `group` (one seed's runs), among those not finished, holding
    /// their logs' locks: `None` when fewer than two are left, else what the child said.
    fn execute_presets(&self, group: &[&Run], out: &Path) -> Option<Result<String, String>> {
        let open: Vec<&Run> =
            group.iter().copied().filter(|r| matches!(r.status(out), Ok(RunStatus::Fresh | RunStatus::Unfinished))).collect();
        if open.len() < 2 {
            return None;
        }
        let locks = match open.iter().map(|r| open_locked_log(r, out)).collect::<Result<Vec<File>, _>>() {
            Ok(locks) => locks,
            Err(e) => return Some(Err(e.to_string())),
        };
        Some(self.presets_child(&open, out, locks).map_err(|e| e.to_string()))
    }

    /// Runs `coadapt presets` for `runs` to its exit, its output in their presets log, and
    /// returns its closing line; lines in each run's log point there and say how it ended.
    fn presets_child(&self, runs: &[&Run], out: &Path, mut run_logs: Vec<File>) -> Result<String, Box<dyn std::error::Error>> {
        let mut args: Vec<std::ffi::OsString> = vec!["presets".into(), "--quiet".into()];
        for run in runs {
            write_config(run, out)?;
            args.extend(["--config".into(), run.config_path(out).into(), "--out".into(), run.dir(out).into()]);
        }
        let path = runs[0].presets_log(out);
        std::fs::create_dir_all(path.parent().expect("a folder")).map_err(io_at(&path))?;
        let names: Vec<&str> = runs.iter().map(|r| r.method.as_str()).collect();
        for log in &mut run_logs {
            writeln!(log, "== coadapt sweep: presets with {} (log: {})", names.join(", "), path.display())?;
        }
        let log = OpenOptions::new().create(true).append(true).open(&path).map_err(io_at(&path))?;
        let status = self.wait(self.command(&args, log)?.spawn()?)?;
        if !status.success() {
            return Err(format!("coadapt presets: {status}, see {}", path.display()).into());
        }
        // The child's closing line says whether the presets were shared: on a resume past them
        // they were not, and the sweep must not say they were.
        let said = last_line_starting(&path, "presets ").unwrap_or_else(|| "presets: the child said nothing".into());
        for log in &mut run_logs {
            writeln!(log, "== coadapt sweep: {said}")?;
        }
        Ok(said)
    }

    /// Waits for `child` to exit, passing on the stop signal when it comes.
    fn wait(&self, mut child: std::process::Child) -> std::io::Result<std::process::ExitStatus> {
        let mut forwarded = false;
        loop {
            if let Some(status) = child.try_wait()? {
                return Ok(status);
            }
            let signal = self.stop_signal();
            if signal != 0 && !forwarded {
                let pid = rustix::process::Pid::from_raw(child.id() as i32).expect("a child's pid is positive");
                if let Some(signal) = rustix::process::Signal::from_named_raw(signal as i32) {
                    // It may have exited since try_wait: then there is nothing to stop.
                    let _ = rustix::process::kill_process(pid, signal);
                }
                forwarded = true;
            }
            std::thread::sleep(Duration::from_millis(50));
        }
    }

    /// `exe args…`, its stdout and stderr into `log`, with the per-run thread count. The child
    /// has its own process group, so that a terminal's Ctrl-C reaches it once, through
    /// [`Runner::stop_on`], and not a second time directly (which would end it unsaved).
    fn command(&self, args: &[std::ffi::OsString], log: File) -> std::io::Result<Command> {
        use std::os::unix::process::CommandExt;
        let stderr = log.try_clone()?;
        let mut cmd = Command::new(&self.exe);
        cmd.args(args).stdin(Stdio::null()).stdout(log).stderr(stderr).process_group(0);
        if let Some(threads) = self.threads_per_run.filter(|_| std::env::var_os("RAYON_NUM_THREADS").is_none()) {
            cmd.env("RAYON_NUM_THREADS", threads.to_string());
        }
        Ok(cmd)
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
            Err(_) if self.stop_signal() != 0 => Outcome::Stopped,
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
        let mut cmd = self.command(&args, log).map_err(|e| e.to_string())?;
        let child = cmd.spawn().map_err(|e| format!("cannot start {}: {e}", self.exe.display()))?;
        let status = self.wait(child).map_err(|e| e.to_string())?;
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
    crate::fsio::write_atomic(&path, run.config.to_toml().as_bytes()).map_err(io_at(&path))
}

/// The child's last `error:` line (how `coadapt run` reports a failure), if any.
fn last_error_line(log: &Path) -> Option<String> {
    last_line_starting(log, "error:").map(|l| l.trim_start_matches("error:").trim().to_string())
}

/// The last line of the file at `log` that starts with `prefix`, if any.
fn last_line_starting(log: &Path, prefix: &str) -> Option<String> {
    let text = std::fs::read_to_string(log).ok()?;
    text.lines().rev().find(|l| l.starts_with(prefix)).map(str::to_string)
}
