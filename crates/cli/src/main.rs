//! `coadapt`: data-efficient co-adaptation of robot morphology and controller.

mod analyze_cmd;
mod env_cmd;
mod fidelity_cmd;
mod presets_cmd;
mod report_cmd;
mod run_cmd;
mod sweep_cmd;

use clap::{Parser, Subcommand};
use std::process::ExitCode;

/// Co-adapt a robot's morphology (limb lengths ξ) and its controller (SAC) with few designs.
#[derive(Parser)]
#[command(name = "coadapt", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run one co-adaptation experiment (or resume one with --resume DIR).
    Run(run_cmd::RunArgs),
    /// Draw every figure of one or more runs or sweeps into one HTML report.
    Report(report_cmd::ReportArgs),
    /// Run many experiments (methods × seeds × envs) locally or as a Slurm job array.
    Sweep(sweep_cmd::SweepArgs),
    /// Look at the design-parametrised bodies: draw one, or roll out a policy.
    Env(env_cmd::EnvArgs),
    /// Analyse a run directory (the start-state-variance analysis); the report draws it.
    Analyze(analyze_cmd::AnalyzeArgs),
    /// Measure a protocol's fidelity: does its per-design budget rank designs (presets and
    /// random ones) as a longer training of each does? (Spearman ρ; fit at >= 0.8)
    Fidelity(fidelity_cmd::FidelityArgs),
    /// Train the preset phase of several runs of one seed once (methods whose SAC training
    /// on the presets is identical); each then continues alone (`run --resume`). `sweep` does
    /// this itself for every seed.
    Presets(presets_cmd::PresetsArgs),
}

/// Prints the library crates' (MuJoCo's among them) log lines to stderr: warnings and errors,
/// or down to the level `RUST_LOG` names (`info`, `debug`: one line as each episode, design
/// choice and checkpoint write starts; `trace`).
struct StderrLogger;

impl log::Log for StderrLogger {
    fn enabled(&self, metadata: &log::Metadata<'_>) -> bool {
        // Our crates and MuJoCo only: the SVG rasteriser warns about harmless empty shapes.
        let ours = ["coadapt", "mujoco"].iter().any(|p| metadata.target().starts_with(p));
        ours && metadata.level() <= log::max_level()
    }

    fn log(&self, record: &log::Record<'_>) {
        if self.enabled(record.metadata()) {
            // One write per line: a reader of the pipe never sees half a line of a process
            // that was killed, nor two threads' lines interleaved.
            let line = format!("{}: {}\n", record.level().as_str().to_lowercase(), record.args());
            let _ = std::io::Write::write_all(&mut std::io::stderr(), line.as_bytes());
        }
    }

    fn flush(&self) {}
}

/// `RUST_LOG` as a level name; warnings and errors when it is unset or not a level.
fn log_level() -> log::LevelFilter {
    std::env::var("RUST_LOG").ok().and_then(|level| level.parse().ok()).unwrap_or(log::LevelFilter::Warn)
}

fn install_logging() {
    static LOGGER: StderrLogger = StderrLogger;
    if log::set_logger(&LOGGER).is_ok() {
        log::set_max_level(log_level());
    }
    // SAFETY: called once, first thing in main, before any MuJoCo model exists. Without it
    // MuJoCo writes MUJOCO_LOG.TXT into the user's working directory.
    unsafe { coadapt_env::route_mujoco_log_to_log_crate() };
}

/// A closed stdout (`coadapt … | head`) ends the process quietly, as for any Unix tool: Rust
/// ignores SIGPIPE, which turns the next `println!` into a panic.
fn default_sigpipe() {
    // SAFETY: called first thing in main, before any other thread exists.
    unsafe { libc::signal(libc::SIGPIPE, libc::SIG_DFL) };
}

fn main() -> ExitCode {
    default_sigpipe();
    install_logging();
    let cli = Cli::parse();
    let result = match &cli.command {
        Command::Run(args) => run_cmd::run(args),
        Command::Report(args) => report_cmd::run(args).map(|()| ExitCode::SUCCESS).map_err(run_cmd::CliError::from_report),
        Command::Sweep(args) => sweep_cmd::run(args).map_err(run_cmd::CliError::from_sweep),
        Command::Env(args) => env_cmd::run(args).map(|()| ExitCode::SUCCESS).map_err(run_cmd::CliError::from_env),
        Command::Analyze(args) => analyze_cmd::run(args),
        Command::Fidelity(args) => fidelity_cmd::run(args),
        Command::Presets(args) => presets_cmd::run(args),
    };
    match result {
        Ok(code) => code,
        Err(err) => {
            eprintln!("error: {err:#}");
            err.exit_code()
        }
    }
}
