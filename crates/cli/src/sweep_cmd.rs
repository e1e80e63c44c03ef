//! `coadapt sweep`: many runs from one sweep file, as local processes or a Slurm job array.

use crate::run_cmd::{stop_flag, stop_signal, watch_signals};
use anyhow::Context;
use coadapt::sweep::{Calibration, Outcome, Run, RunStatus, Runner, SlurmOptions, Sweep, SweepError, SweepObserver, SweepSummary};
use coadapt_params::Invalid;
use indicatif::{ProgressBar, ProgressStyle};
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// Arguments of `coadapt sweep`.
#[derive(clap::Args)]
pub struct SweepArgs {
    /// Sweep file (TOML): methods × seeds (× envs); see configs/sweeps/.
    #[arg(long)]
    config: PathBuf,
    /// Output folder; run k lands in OUT/<method>/<env>/seed-<n>/.
    #[arg(long)]
    out: PathBuf,
    /// Runs at once (default: the number of cores).
    #[arg(long, value_parser = at_least_one())]
    jobs: Option<usize>,
    /// Run only the run with this task index (default: $SLURM_ARRAY_TASK_ID when set).
    #[arg(long)]
    task_index: Option<usize>,
    /// List every run with its task index, directory and status; run nothing.
    #[arg(long, conflicts_with_all = ["emit", "task_index"])]
    list: bool,
    /// Print each run's expected hours on one core, from a short calibration of each method
    /// here (a few episodes, updates and swarm iterations at its sizes); run nothing. Sizes a
    /// Slurm allocation (--time) before --emit slurm.
    #[arg(long, conflicts_with_all = ["emit", "task_index", "list"])]
    estimate: bool,
    /// Write a job script instead of running: `slurm` writes OUT/sweep.sbatch, a job array.
    #[arg(long, value_enum, conflicts_with = "task_index")]
    emit: Option<Emit>,
    /// Train every run's presets alone, instead of once per seed for the methods whose
    /// training on the presets is identical (the runs end bit for bit the same either way).
    #[arg(long)]
    no_share_presets: bool,
    /// With --emit slurm: the partition (#SBATCH --partition).
    #[arg(long, requires = "emit")]
    partition: Option<String>,
    /// With --emit slurm: time limit per run (#SBATCH --time), e.g. 02:00:00.
    #[arg(long, requires = "emit")]
    time: Option<String>,
    /// With --emit slurm: CPUs per run (#SBATCH --cpus-per-task; also its thread count).
    #[arg(long, requires = "emit", default_value_t = 1, value_parser = at_least_one())]
    cpus_per_task: usize,
    /// With --emit slurm: at most this many runs at once (#SBATCH --array=…%N).
    #[arg(long, requires = "emit", value_parser = at_least_one())]
    array_limit: Option<usize>,
    /// With --emit slurm: a further #SBATCH option as written, repeatable (--sbatch-arg=--mem=4G).
    #[arg(long = "sbatch-arg", requires = "emit", allow_hyphen_values = true)]
    sbatch_args: Vec<String>,
}

/// A count of at least 1; clap answers anything else as a usage error (exit code 2).
fn at_least_one() -> clap::builder::RangedU64ValueParser<usize> {
    clap::builder::RangedU64ValueParser::new().range(1..)
}

/// What `--emit` writes.
#[derive(Clone, Copy, clap::ValueEnum)]
enum Emit {
    /// An sbatch job-array script, one array task per run.
    Slurm,
}

/// Runs `coadapt sweep`: exit code 0 when every selected run is finished, 1 otherwise.
pub fn run(args: &SweepArgs) -> anyhow::Result<ExitCode> {
    let sweep = Sweep::load(&args.config)?;
    if args.list {
        list(&sweep, &args.out);
        return Ok(ExitCode::SUCCESS);
    }
    if args.estimate {
        estimate(&sweep, &args.out)?;
        return Ok(ExitCode::SUCCESS);
    }
    if let Some(Emit::Slurm) = args.emit {
        emit_slurm(&sweep, args)?;
        return Ok(ExitCode::SUCCESS);
    }
    let indices = match task_index(args)? {
        Some(k) => vec![sweep.task(k)?.index],
        None => (0..sweep.runs().len()).collect(),
    };
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let jobs = args.jobs.unwrap_or(cores);
    let exe = std::env::current_exe().context("cannot find the coadapt executable")?;
    // SIGINT and SIGTERM reach the runs through the runner, which forwards them: a terminal's
    // Ctrl-C reaches them anyway, a `kill` of this process or a scheduler's SIGTERM would not.
    watch_signals().map_err(|e| anyhow::anyhow!("{e}"))?;
    let runner = Runner::new(exe, jobs)
        .threads_per_run(cores / jobs.min(indices.len()).max(1))
        .share_presets(!args.no_share_presets)
        .stop_on(stop_flag());
    let mut progress = Progress::new(&sweep, &args.out, &indices, jobs);
    let summary = runner.run(&sweep, &args.out, &indices, &mut progress)?;
    progress.bar.finish_and_clear();
    print_summary(&sweep, &summary);
    Ok(match stop_signal() {
        0 if summary.all_ok() => ExitCode::SUCCESS,
        0 => ExitCode::from(1),
        signal => ExitCode::from(128 + signal as u8),
    })
}

/// `--task-index`, else `$SLURM_ARRAY_TASK_ID`, else none (the whole sweep).
fn task_index(args: &SweepArgs) -> anyhow::Result<Option<usize>> {
    if args.task_index.is_some() {
        return Ok(args.task_index);
    }
    match std::env::var("SLURM_ARRAY_TASK_ID") {
        Ok(id) => match id.trim().parse() {
            Ok(index) => Ok(Some(index)),
            Err(_) => Err(SweepError::from(Invalid::because("SLURM_ARRAY_TASK_ID", format!("{id:?}"), "a task index (0, 1, …)")).into()),
        },
        Err(_) => Ok(None),
    }
}

fn list(sweep: &Sweep, out: &Path) {
    let width = sweep.runs().iter().map(|r| r.rel_dir().as_os_str().len()).max().unwrap_or(0);
    println!("{:>5}  {:<width$}  status", "task", "run");
    for run in sweep.runs() {
        let status = match run.status(out) {
            Ok(RunStatus::Fresh) => "not started".to_string(),
            Ok(RunStatus::Unfinished) => "unfinished".to_string(),
            Ok(RunStatus::Done) => "done".to_string(),
            Err(e) => format!("error: {e}"),
        };
        println!("{:>5}  {:<width$}  {status}", run.index, run.rel_dir().display().to_string());
    }
}

/// `--estimate`: one calibration per method and body (seeds cost alike), then every run's hours.
fn estimate(sweep: &Sweep, out: &Path) -> anyhow::Result<()> {
    let scratch_root = out.join(".sweep/calibration");
    let mut calibrations: BTreeMap<(&str, &str), Calibration> = BTreeMap::new();
    for run in sweep.runs() {
        let key = (run.method.as_str(), run.env.name());
        if let std::collections::btree_map::Entry::Vacant(slot) = calibrations.entry(key) {
            eprintln!("calibrating {} on {} (one core) ...", key.0, key.1);
            let scratch = scratch_root.join(key.0).join(key.1);
            let _ = std::fs::remove_dir_all(&scratch); // a calibration cut short before
            slot.insert(Calibration::measure(&run.config, &scratch).with_context(|| format!("calibrating {}", run.rel_dir().display()))?);
        }
    }
    let _ = std::fs::remove_dir_all(&scratch_root);
    let width = sweep.runs().iter().map(|r| r.rel_dir().as_os_str().len()).max().unwrap_or(0);
    println!("{:>5}  {:<width$}  {:>9}  on one core (--time)", "task", "run", "hours");
    let mut hours = Vec::new();
    for run in sweep.runs() {
        let h = calibrations[&(run.method.as_str(), run.env.name())].hours(&run.config);
        println!("{:>5}  {:<width$}  {h:>9.2}  {}", run.index, run.rel_dir().display().to_string(), slurm_time(h));
        hours.push(h);
    }
    let longest = hours.iter().copied().fold(0.0, f64::max);
    let total = hours.iter().sum::<f64>();
    println!(
        "total {total:.1} core-hours over {} runs; the longest run {} (--time for --cpus-per-task 1; searches counted in full, an early stop only shortens them)",
        hours.len(),
        slurm_time(longest)
    );
    let all: Vec<usize> = (0..sweep.runs().len()).collect();
    let saved: f64 = sweep
        .preset_groups(&all)
        .iter()
        .map(|group| {
            let lead = &sweep.runs()[group[0]];
            (group.len() - 1) as f64 * calibrations[&(lead.method.as_str(), lead.env.name())].preset_hours(&lead.config)
        })
        .sum();
    if saved > 0.0 {
        println!(
            "a local sweep trains each seed's shared presets once (the default): about {:.1} core-hours, {:.0} % less (array tasks do not share)",
            total - saved,
            100.0 * saved / total
        );
    }
    Ok(())
}

/// `hours` as Slurm's `HH:MM:SS`, rounded up to the next second.
fn slurm_time(hours: f64) -> String {
    let seconds = (hours * 3600.0).ceil() as u64;
    format!("{:02}:{:02}:{:02}", seconds / 3600, seconds / 60 % 60, seconds % 60)
}

fn emit_slurm(sweep: &Sweep, args: &SweepArgs) -> anyhow::Result<()> {
    let logs = args.out.join(".sweep/slurm");
    std::fs::create_dir_all(&logs).with_context(|| format!("cannot create {}", logs.display()))?;
    // The job starts wherever Slurm puts it: every path in the script is absolute.
    let absolute = |p: &Path| std::fs::canonicalize(p).with_context(|| format!("cannot resolve {}", p.display()));
    let (out, sweep_file) = (absolute(&args.out)?, absolute(&args.config)?);
    let exe = std::env::current_exe().context("cannot find the coadapt executable")?;
    let stem = sweep_file.file_stem().map_or("sweep".into(), |s| s.to_string_lossy().into_owned());
    let opts = SlurmOptions {
        job_name: format!("coadapt-{stem}"),
        partition: args.partition.clone(),
        time: args.time.clone(),
        cpus_per_task: args.cpus_per_task,
        array_limit: args.array_limit,
        extra: args.sbatch_args.clone(),
    };
    let script = out.join("sweep.sbatch");
    coadapt::fsio::write_atomic(&script, sweep.slurm_script(&opts, &exe, &sweep_file, &out).as_bytes())
        .with_context(|| format!("cannot write {}", script.display()))?;
    println!("wrote {} ({} array tasks); submit it with: sbatch {}", script.display(), sweep.runs().len(), script.display());
    Ok(())
}

fn print_summary(sweep: &Sweep, summary: &SweepSummary) {
    let failed: Vec<_> = summary.failures().collect();
    let ran = summary.outcomes.len() - summary.already_done() - failed.len() - summary.stopped();
    println!("sweep: {ran} finished now, {} already finished, {} failed", summary.already_done(), failed.len());
    if stop_signal() != 0 {
        println!("  stopped by a signal: {} runs checkpointed; the same command resumes the sweep", summary.stopped());
    }
    for (index, reason, log) in failed {
        println!("  FAILED task {index} {}: {reason}\n    log: {}", sweep.runs()[index].rel_dir().display(), log.display());
    }
}

/// One bar over the selected runs: finished ones (already finished included), failures and the
/// runs in flight.
struct Progress {
    bar: ProgressBar,
    running: BTreeSet<usize>,
    failed: usize,
}

impl Progress {
    fn new(sweep: &Sweep, out: &Path, indices: &[usize], jobs: usize) -> Self {
        let bar = ProgressBar::new(indices.len() as u64);
        bar.set_style(
            ProgressStyle::with_template("sweep [{bar:30}] {pos}/{len} runs, {elapsed} | {msg}")
                .expect("valid template")
                .progress_chars("=> "),
        );
        let done = indices.iter().filter(|&&i| matches!(sweep.runs()[i].status(out), Ok(RunStatus::Done))).count();
        let progress = Self { bar, running: BTreeSet::new(), failed: 0 };
        let (n, at_once) = (indices.len(), jobs.min(indices.len()));
        let plural = if n == 1 { "" } else { "s" };
        progress.line(format!("sweep: {n} run{plural} ({done} already finished), {at_once} at once, in {}", out.display()));
        progress
    }

    /// A line above the bar; on stderr when there is no bar (not a terminal, e.g. under Slurm).
    fn line(&self, text: String) {
        if self.bar.is_hidden() { eprintln!("{text}") } else { self.bar.println(text) }
    }

    fn refresh(&self) {
        let running: Vec<String> = self.running.iter().map(|i| i.to_string()).collect();
        self.bar.set_message(format!("{} failed | running tasks {}", self.failed, running.join(",")));
    }
}

impl SweepObserver for Progress {
    fn started(&mut self, run: &Run, resumed: bool) {
        self.running.insert(run.index);
        self.line(format!("{} task {} {}", if resumed { "resume" } else { "start " }, run.index, run.rel_dir().display()));
        self.refresh();
    }

    fn finished(&mut self, run: &Run, outcome: &Outcome) {
        self.running.remove(&run.index);
        self.bar.inc(1);
        match outcome {
            Outcome::AlreadyDone => {}
            Outcome::Stopped => self.line(format!("stop   task {} {} (checkpointed)", run.index, run.rel_dir().display())),
            Outcome::Finished { elapsed, .. } => {
                self.line(format!("done   task {} {} in {:.1} s", run.index, run.rel_dir().display(), elapsed.as_secs_f64()))
            }
            Outcome::Failed { reason, log } => {
                self.failed += 1;
                self.line(format!("FAILED task {} {}: {reason} (log: {})", run.index, run.rel_dir().display(), log.display()));
            }
        }
        self.refresh();
    }

    fn presets_finished(&mut self, runs: &[&Run], result: &Result<String, String>) {
        let tasks: Vec<String> = runs.iter().map(|r| r.index.to_string()).collect();
        let head = format!("seed {} of {}, tasks {}", runs[0].seed, runs[0].env.name(), tasks.join(","));
        match result {
            Err(_) if stop_signal() != 0 => self.line(format!("{head}: presets stopped (checkpointed)")),
            Ok(said) => self.line(format!("{head}: {said}")),
            Err(why) => self.line(format!("{head}: presets not shared ({why}); each run trains its own")),
        }
    }
}
