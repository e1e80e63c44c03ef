//! `coadapt run`: one co-adaptation experiment, with a progress bar.

use coadapt::progress::{RunProgress, View};
use coadapt::session::{self, Session};
use coadapt::{Config, RunError};
use coadapt_env::EnvKind;
use signal_hook::consts::{SIGINT, SIGTERM};
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Duration;

/// Arguments of `coadapt run`.
#[derive(clap::Args)]
pub struct RunArgs {
    /// Config file, or the name of a shipped preset (paper, cpu, smoke) [default: cpu; with
    /// --resume: the run's own]. With --resume it must equal the run's config (with --seed if
    /// given, else its own seed) unless --force.
    #[arg(long)]
    config: Option<String>,
    /// Seed of the run; overrides the config's `seed`.
    #[arg(long)]
    seed: Option<u64>,
    /// Body: a shipped one (half-cheetah, half-cheetah-gym, walker2d, walker2d-luck, hopper,
    /// ant) or a path to a body spec (`my-robot.toml`); overrides the config's `env`.
    #[arg(long)]
    env: Option<String>,
    /// Run directory to create.
    #[arg(long, default_value = "runs/cpu-seed0")]
    out: PathBuf,
    /// Continue the unfinished run in this directory from its newest checkpoint.
    #[arg(long, conflicts_with = "out")]
    resume: Option<PathBuf>,
    /// With --resume: continue even if --config/--seed differ from the run's own config.
    #[arg(long, requires = "resume")]
    force: bool,
    /// No progress bar: lines instead (each design's as it starts and finishes, and the episode
    /// count with the ETA every --progress-every seconds), as where stderr is no terminal.
    #[arg(long)]
    quiet: bool,
    /// Seconds between the line view's episode-count lines (0: after every episode).
    #[arg(long, default_value_t = coadapt::progress::DEFAULT_EVERY.as_secs())]
    progress_every: u64,
    /// Do not write the HTML report (DIR/report/index.html) when the run finishes.
    #[arg(long)]
    no_report: bool,
}

/// A failed command: usage errors exit with 2, failures while running with 1.
#[derive(Debug)]
pub enum CliError {
    /// What the user asked cannot be done as asked.
    Usage(anyhow::Error),
    /// Something failed while running.
    Runtime(anyhow::Error),
}

impl CliError {
    /// The process exit code.
    pub fn exit_code(&self) -> ExitCode {
        match self {
            Self::Usage(_) => ExitCode::from(2),
            Self::Runtime(_) => ExitCode::from(1),
        }
    }
}

impl std::fmt::Display for CliError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Usage(e) | Self::Runtime(e) => f.write_str(&one_line(e)),
        }
    }
}

/// The error and its causes on one line. A cause that the message before it already quotes
/// (the library errors read "{path}: {source}") is not repeated.
fn one_line(e: &anyhow::Error) -> String {
    let mut line = e.to_string();
    for cause in e.chain().skip(1).map(ToString::to_string) {
        if !line.contains(&cause) {
            line = format!("{line}: {cause}");
        }
    }
    line
}

impl CliError {
    /// Classifies an `env` subcommand's error: a rejected design or argument is a usage error.
    pub fn from_env(e: anyhow::Error) -> Self {
        if e.downcast_ref::<coadapt_env::EnvError>().is_some() { Self::Usage(e) } else { Self::Runtime(e) }
    }

    /// Classifies a `report` error: an option that cannot be met is a usage error.
    pub fn from_report(e: anyhow::Error) -> Self {
        match e.downcast_ref::<coadapt_report::ReportError>() {
            Some(r) if r.is_usage() => Self::Usage(e),
            _ => Self::Runtime(e),
        }
    }

    /// Classifies a `sweep` error: a bad sweep file or task index is a usage error.
    pub fn from_sweep(e: anyhow::Error) -> Self {
        match e.downcast_ref::<coadapt::sweep::SweepError>() {
            Some(s) if s.is_usage() => Self::Usage(e),
            _ => Self::Runtime(e),
        }
    }
}

impl From<RunError> for CliError {
    fn from(e: RunError) -> Self {
        if e.is_usage() { Self::Usage(e.into()) } else { Self::Runtime(e.into()) }
    }
}

/// The signal that asked the run to stop (0 = none), set by the handlers of [`watch_signals`].
static STOP_SIGNAL: std::sync::OnceLock<Arc<AtomicUsize>> = std::sync::OnceLock::new();

/// SIGINT and SIGTERM only set a flag: the loop finishes the episode (in a design's last
/// episode, the design's end: robust return, μ/σ after training) and the write in flight,
/// checkpoints, and returns. A second signal exits at once.
pub(crate) fn watch_signals() -> Result<(), CliError> {
    let flag = stop_flag();
    for signal in [SIGINT, SIGTERM] {
        let flag = Arc::clone(&flag);
        let handler = move || {
            if flag.swap(signal as usize, Ordering::SeqCst) != 0 {
                signal_hook::low_level::exit(128 + signal);
            }
        };
        // SAFETY: the handler only does an atomic swap and `_exit`, both async-signal-safe.
        unsafe { signal_hook::low_level::register(signal, handler) }
            .map_err(|e| CliError::Runtime(anyhow::anyhow!("cannot install the handler of signal {signal}: {e}")))?;
    }
    Ok(())
}

pub(crate) fn stop_signal() -> usize {
    STOP_SIGNAL.get().map_or(0, |flag| flag.load(Ordering::Relaxed))
}

/// The flag [`watch_signals`]' handlers set, for code that polls it (the sweep's runner).
pub(crate) fn stop_flag() -> Arc<AtomicUsize> {
    Arc::clone(STOP_SIGNAL.get_or_init(|| Arc::new(AtomicUsize::new(0))))
}

/// Runs `coadapt run`.
pub fn run(args: &RunArgs) -> Result<ExitCode, CliError> {
    let session = open_session(args)?;
    watch_signals()?;
    let every = Duration::from_secs(args.progress_every);
    let mut progress = RunProgress::new(&session, View::auto(args.quiet), || stop_signal() != 0).every(every);
    let Session { cfg, mut dir, state } = session;
    let final_state = match coadapt::run(&cfg, &mut dir, state, &mut progress) {
        Err(e @ RunError::Interrupted { .. }) => {
            progress.finish();
            eprintln!("{e}");
            // The shell convention: 128 + signal number (130 for SIGINT, 143 for SIGTERM).
            return Ok(ExitCode::from(128 + stop_signal() as u8));
        }
        other => other?,
    };
    progress.finish();
    if let Some(best) = &final_state.best {
        // What it is the best by: under the median score its median, with its final policy.
        let by = match best.median_return {
            Some(median) => format!("median eval return {median:.2} (its final policy)"),
            None => format!("eval return {:.2}", best.eval_return),
        };
        // Numbered as the progress lines, designs.csv and the report number it: from 1.
        println!(
            "best design {}/{} [{}] {by}; policy in {}",
            best.index + 1,
            cfg.designs().total,
            best.xi.iter().map(|x| format!("{x:.3}")).collect::<Vec<_>>().join(","),
            dir.path("best/policy.safetensors").display()
        );
    }
    println!("run directory: {}", dir.root().display());
    if !args.no_report {
        write_report(dir.root());
    }
    Ok(ExitCode::SUCCESS)
}

/// The finished run's report in `DIR/report/`; a failure here is reported, not fatal: the
/// run's results are complete without it.
fn write_report(run_dir: &std::path::Path) {
    match coadapt_report::generate_for_run(run_dir) {
        Ok(report) => println!("report: {}", report.index.display()),
        Err(e) => eprintln!("warning: the run finished, but its report failed: {e}"),
    }
}

fn open_session(args: &RunArgs) -> Result<Session, CliError> {
    let load = |name: &str| Config::load(name).map_err(|e| CliError::Usage(e.into()));
    let env = match &args.env {
        Some(text) => Some(text.parse::<EnvKind>().map_err(|e| CliError::Usage(anyhow::Error::from(e).context("invalid --env")))?),
        None => None,
    };
    let with_overrides = |mut cfg: Config| {
        cfg.seed = args.seed.unwrap_or(cfg.seed);
        if let Some(env) = &env {
            cfg.env = env.clone();
        }
        cfg
    };
    Ok(match &args.resume {
        None => session::start(with_overrides(load(args.config.as_deref().unwrap_or("cpu"))?), &args.out)?,
        Some(dir) => {
            // What was given is compared with the run's config; --seed or --env alone change
            // the run's own.
            let requested = match (&args.config, args.seed.is_some() || env.is_some()) {
                (None, false) => None,
                (Some(name), _) => Some(with_overrides(load(name)?)),
                (None, true) => Some(with_overrides(session::saved_config(dir)?)),
            };
            session::resume(dir, requested, args.force)?
        }
    })
}
