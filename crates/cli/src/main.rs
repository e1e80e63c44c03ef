//! `coadapt`: data-efficient co-adaptation of robot morphology and controller.

mod env_cmd;
mod run_cmd;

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
    /// Look at the design-parametrised bodies: draw one, or roll out a policy.
    Env(env_cmd::EnvArgs),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match &cli.command {
        Command::Run(args) => run_cmd::run(args),
        Command::Env(args) => env_cmd::run(args).map(|()| ExitCode::SUCCESS).map_err(run_cmd::CliError::from_env),
    };
    match result {
        Ok(code) => code,
        Err(err) => {
            eprintln!("error: {err:#}");
            err.exit_code()
        }
    }
}
