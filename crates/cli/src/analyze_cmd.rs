//! `coadapt analyze`: analyses of a run directory that the report then draws.

use coadapt::DesignKind;
use coadapt::RunError;
use coadapt::analysis::surrogate::{self, SurrogateParams, SurrogateReport};
use coadapt::analysis::{SsvParams, start_state_variance};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use crate::run_cmd::{CliError, stop_signal, watch_signals};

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
    /// How well the learned Q predicts a design's value. Chosen designs: μ at selection against
    /// the robust return reached (RUN/surrogate_chosen.csv). A held-out panel of 32 uniform
    /// designs and 8 corners of the design box (fixed by the run's seed): at each snapshot,
    /// every surrogate's μ (and σ) against π_pop's zero-shot value, deterministic rollouts from
    /// R fixed reset seeds whose first states are the start states μ averages over
    /// (RUN/surrogate_panel.csv, RUN/surrogate_summary.csv: Spearman ρ, error, error against
    /// the distance to the nearest seen design, corners against interior). With --train N, N
    /// panel designs trained for a chosen design's budget from the newest checkpoint
    /// (RUN/surrogate_trained.csv). Cost: 40 × R episodes of physics per analysed snapshot,
    /// every body stepped together with one batched policy pass per step: with the defaults
    /// (R = 4, every snapshot) ~3 s a snapshot at the `cpu` protocol's size, 50 s for its 15
    /// designs on 2 busy cores (`--train 6`: 3 min more). What the defaults give up: μ and
    /// the zero-shot value average over 4 start states only, so designs whose values are close
    /// rank noisily; --every K saves time in proportion.
    Surrogate {
        /// The run directory (its snapshots and newest checkpoint are read; nothing of the run
        /// is changed).
        run: PathBuf,
        /// R: deterministic rollouts (and start states of μ) per panel design.
        #[arg(long, default_value_t = 4)]
        rollouts: usize,
        /// Analyse the snapshots after every k-th design, and the last one.
        #[arg(long, default_value_t = 1, value_name = "K")]
        every: usize,
        /// Train N panel designs (spread over the last snapshot's zero-shot ranking) for the
        /// run's budget of a chosen design each, two at a time; 0: none. A stopped call keeps the
        /// finished ones in RUN/surrogate_trained/ and the next trains only the rest.
        #[arg(long, default_value_t = 0, value_name = "N")]
        train: usize,
    },
}

/// Runs the analysis and prints what it wrote.
pub fn run(args: &AnalyzeArgs) -> Result<ExitCode, CliError> {
    match &args.command {
        AnalyzeCommand::StartStateVariance { run, at_design, states, actions, unseen, seed } => {
            let params = SsvParams { states: *states, actions: *actions, unseen: *unseen, seed: *seed, at_design: *at_design };
            start_state_variance_cmd(run, &params).map(|()| ExitCode::SUCCESS)
        }
        AnalyzeCommand::Surrogate { run, rollouts, every, train } => {
            surrogate_cmd(run, &SurrogateParams { rollouts: *rollouts, every: *every, train: *train })
        }
    }
}

/// `coadapt analyze start-state-variance`.
fn start_state_variance_cmd(run: &Path, params: &SsvParams) -> Result<(), CliError> {
    let report = start_state_variance(run, params).map_err(|e| match e {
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

/// `coadapt analyze surrogate`: a stop signal during `--train` keeps the trained designs and
/// exits with 128 + the signal. Without `--train` a signal ends it at once, as it writes
/// nothing before its end.
fn surrogate_cmd(run: &Path, params: &SurrogateParams) -> Result<ExitCode, CliError> {
    if params.train > 0 {
        watch_signals()?;
    }
    let report = match surrogate::surrogate(run, params, &|| stop_signal() != 0) {
        Err(RunError::Interrupted { .. }) => {
            println!(
                "stopped; the trained panel designs are kept in {}: the same command goes on from them",
                run.join("surrogate_trained").display()
            );
            return Ok(ExitCode::from(128 + stop_signal() as u8));
        }
        other => other?,
    };
    print_surrogate(&report);
    Ok(ExitCode::SUCCESS)
}

/// A ρ for the summary lines.
fn rho(r: Option<f64>) -> String {
    r.map_or("–".into(), |r| format!("{r:+.2}"))
}

/// The human summary: ρ of the chosen designs, then ρ per snapshot and surrogate.
fn print_surrogate(report: &SurrogateReport) {
    let kinds = [("chosen", None), ("explore", Some(DesignKind::Explore)), ("exploit", Some(DesignKind::Exploit))];
    let chosen: Vec<String> = kinds
        .iter()
        .map(|&(name, kind)| {
            let pairs = surrogate::chosen_pairs(&report.history, kind);
            format!("{name} {} (n = {})", rho(surrogate::chosen_rho(&pairs)), pairs.len())
        })
        .collect();
    println!("Spearman ρ of μ at selection against the robust return: {}", chosen.join(", "));
    println!("Spearman ρ of μ against π_pop's zero-shot discounted value on the panel ({} designs):", report.panel.designs.len());
    for s in &report.snapshots {
        let parts: Vec<String> = s
            .predictions
            .iter()
            .map(|p| {
                let all = &surrogate::group_stats(&report.panel, s, p)[0];
                format!("{} {} (|error| {:.3})", p.source, rho(all.rho_discounted), all.mean_abs_error)
            })
            .collect();
        println!("  after design {:>3}: {}", s.designs_seen, parts.join(", "));
    }
    if let Some(t) = &report.trained {
        let at = report.snapshots.iter().find(|s| s.designs_seen == t.snapshot).expect("trained from an analysed snapshot");
        let r = t.rho(at);
        println!(
            "{} panel designs trained from design {}: ρ of the zero-shot value against the trained robust return {}, best return {}",
            t.designs.len(),
            t.snapshot,
            rho(r.discounted_robust),
            rho(r.discounted_best)
        );
    }
    for file in &report.files {
        println!("wrote {}", file.display());
    }
}
