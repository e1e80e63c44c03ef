//! `coadapt analyze`: analyses of a run directory that the report then draws.

use coadapt::RunError;
use coadapt::analysis::{SsvParams, start_state_variance};
use std::path::PathBuf;

use crate::run_cmd::CliError;

/// Arguments of `coadapt analyze`.
#[derive(clap::Args)]
pub struct AnalyzeArgs {
    #[command(subcommand)]
    command: AnalyzeCommand,
}

#[derive(clap::Subcommand)]
enum AnalyzeCommand {
    /// Mean and std of Q_pop over start states for seen (trained-on) and unseen (random)
    /// designs: writes RUN/ssv_seen.csv, RUN/ssv_unseen.csv and each design's value per start
    /// state to RUN/ssv_states.csv (the seed's Fig. 4.3, 4.4, 6.1); with --at-design K, to
    /// RUN/ssv_seen-at-design-K.csv and so on.
    StartStateVariance {
        /// The run directory (its newest usable checkpoint is read; nothing else is changed).
        run: PathBuf,
        /// Analyse the population networks as they were after the first K designs (from the
        /// run's snapshot of that design boundary); the seen designs are then designs 1 to K.
        #[arg(long, value_name = "K")]
        at_design: Option<usize>,
        /// N: start states drawn from the run's start-state buffer.
        #[arg(long, default_value_t = 500)]
        states: usize,
        /// A: policy actions sampled per start state.
        #[arg(long, default_value_t = 50)]
        actions: usize,
        /// Unseen designs, uniform in the bounds (default: as many as the run has seen).
        #[arg(long)]
        unseen: Option<usize>,
        /// Seed of the states, the unseen designs and the actions.
        #[arg(long, default_value_t = 0)]
        seed: u64,
    },
}

/// Runs the analysis and prints what it wrote.
pub fn run(args: &AnalyzeArgs) -> Result<(), CliError> {
    let AnalyzeCommand::StartStateVariance { run, at_design, states, actions, unseen, seed } = &args.command;
    let params = SsvParams { states: *states, actions: *actions, unseen: *unseen, seed: *seed, at_design: *at_design };
    let report = start_state_variance(run, &params).map_err(|e| match e {
        RunError::Config(_) => CliError::Usage(e.into()),
        other => CliError::Runtime(other.into()),
    })?;
    let mean_std = |rows: &[coadapt::analysis::SsvRow]| rows.iter().map(|r| r.std).sum::<f32>() / rows.len().max(1) as f32;
    println!(
        "start-state std of Q after {} training episodes: seen {} designs, mean {:.4}; unseen {} designs, mean {:.4}",
        report.global_episode,
        report.seen.len(),
        mean_std(&report.seen),
        report.unseen.len(),
        mean_std(&report.unseen)
    );
    for file in &report.files {
        println!("wrote {}", file.display());
    }
    Ok(())
}
