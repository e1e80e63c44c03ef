//! `coadapt fidelity`: does a protocol's per-design budget rank designs as a longer training
//! of each does? (see [`coadapt::fidelity`]).

use crate::run_cmd::{CliError, stop_signal, watch_signals};
use coadapt::config::{Budget, Score};
use coadapt::fidelity::{self, DesignFidelity, DesignStore, FIT, FidelityParams};
use coadapt::progress::{RunProgress, View};
use coadapt::{Config, RunError, RunState, checkpoint, session};
use coadapt_params::Check;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// Arguments of `coadapt fidelity`.
#[derive(clap::Args)]
pub struct FidelityArgs {
    /// The protocol: a config file, or the name of a shipped preset (paper, cpu, smoke).
    #[arg(long, default_value = "cpu")]
    config: String,
    /// Or the protocol of a sweep file: its first method's config with the sweep's `[set]`
    /// (the methods of a sweep share the budget), at `--seed` or the sweep's first seed.
    #[arg(long, conflicts_with = "config")]
    sweep: Option<PathBuf>,
    /// Seed of the preset phase and of the random designs; overrides the config's `seed`.
    #[arg(long)]
    seed: Option<u64>,
    /// Random designs measured after the presets.
    #[arg(long, default_value_t = FidelityParams::default().random)]
    random: usize,
    /// The long training is this many times the protocol's `designs.episodes` (and its
    /// `designs.min_steps`).
    #[arg(long, default_value_t = FidelityParams::default().factor)]
    factor: usize,
    /// Output folder: `presets/` (the preset phase, a run directory; a stopped one resumes,
    /// a finished one is reused), `designs/<short>-<long>/` (each design as it finishes; a
    /// stopped measurement keeps them and the next call trains only the rest), then
    /// `protocol.toml` (the resolved config measured), `fidelity.csv` and `fidelity.json`.
    #[arg(long)]
    out: PathBuf,
    /// No progress bar in the preset phase (one line per design instead).
    #[arg(long)]
    quiet: bool,
}

/// Runs `coadapt fidelity`: the preset phase (once), then every design trained for the short
/// and the long budget, and the rank correlations.
pub fn run(args: &FidelityArgs) -> Result<ExitCode, CliError> {
    let cfg = protocol_config(args)?;
    let params = FidelityParams { random: args.random, factor: args.factor };
    let params = params.check().map_err(|e| CliError::Usage(e.into()))?;
    let protocol = cfg.clone().check().map_err(RunError::from)?;
    watch_signals()?;
    let Some(base) = preset_phase(&cfg, &args.out.join("presets"), args.quiet)? else {
        return Ok(stopped(&args.out));
    };
    let designs = fidelity::designs(&protocol, &params);
    let short = fidelity::chosen_budget(&protocol);
    let long = short.times(params.factor);
    let versus = versus(short, long);
    println!("training {} designs for {long} each (measured after {versus}), two at a time", designs.len());
    let total = designs.len();
    let store = DesignStore::new(&args.out, &protocol, params.factor);
    let done = |i: usize, d: &DesignFidelity, kept: bool| {
        println!("{}{}", design_line(i, total, d, short), if kept { " (kept from an earlier call)" } else { "" });
    };
    let Some(measured) = fidelity::measure(&protocol, &base, &designs, params.factor, &store, &done, &|| stop_signal() != 0)? else {
        return Ok(stopped(&args.out));
    };
    let rho = fidelity::write(&args.out, &protocol, &params, &measured)?;
    let show = |r: Option<f64>| r.map_or("– (too few distinct returns)".into(), |r| format!("{r:.3}"));
    let score = protocol.designs().score;
    let ranks_by = |measure: Score| if measure == score { " (the comparison ranks by it)" } else { "" };
    println!("Spearman rank correlation, {versus} per design, over {total} designs:");
    for measure in [Score::Best, Score::Median] {
        println!("  {} during training{}: {}", measure.describe(), ranks_by(measure), show(rho.of_score(measure)));
    }
    println!("  the short median against the long training's later episodes alone (none shared): {}", show(rho.median_later));
    println!("  the robust return (mean of {} evaluations after training): {}", protocol.designs().robust_evals, show(rho.robust));
    println!(
        "{} on the {} (its designs.score; fit at ρ >= {FIT} on it, the other ρs do not decide); results in {}",
        if rho.fit(score) { "fit" } else { "not fit" },
        score.describe(),
        args.out.join("fidelity.csv").display()
    );
    Ok(ExitCode::SUCCESS)
}

/// "24 vs 96 episodes", or "5 episodes and 10000 steps vs 20 episodes and 40000 steps" where
/// the budget has a minimum of steps.
fn versus(short: Budget, long: Budget) -> String {
    match short.min_steps {
        0 => format!("{} vs {} episodes", short.episodes, long.episodes),
        _ => format!("{short} vs {long}"),
    }
}

/// The config `--config` or `--sweep` names, at `--seed`.
fn protocol_config(args: &FidelityArgs) -> Result<Config, CliError> {
    let Some(path) = &args.sweep else {
        let mut cfg = Config::load(&args.config).map_err(|e| CliError::Usage(e.into()))?;
        cfg.seed = args.seed.unwrap_or(cfg.seed);
        return Ok(cfg);
    };
    let sweep = coadapt::sweep::Sweep::load(path).map_err(|e| CliError::Usage(e.into()))?;
    let first = sweep.runs().first().ok_or_else(|| CliError::Usage(anyhow::anyhow!("{}: no runs", path.display())))?;
    let runs: Vec<_> = sweep.runs().iter().filter(|r| r.method == first.method).collect();
    let run = runs.iter().find(|r| args.seed.is_none_or(|s| r.seed == s)).ok_or_else(|| {
        let seeds: Vec<String> = runs.iter().map(|r| r.seed.to_string()).collect();
        CliError::Usage(anyhow::anyhow!(
            "--seed {}: the sweep {} has seeds {}",
            args.seed.unwrap_or_default(),
            path.display(),
            seeds.join(", ")
        ))
    })?;
    Ok(run.config.clone())
}

/// The state at the end of the protocol's preset phase, trained in `dir` as a run of the
/// presets alone (the full run trains them bit for bit the same): read back when that run has
/// finished (also for another `designs.episodes`), resumed when it was stopped, started
/// otherwise. `None` when a signal stopped it
/// (it checkpointed).
fn preset_phase(cfg: &Config, dir: &Path, quiet: bool) -> Result<Option<RunState>, CliError> {
    let mut presets = cfg.clone();
    presets.designs = presets.designs.preset_phase();
    presets.name = format!("{}-presets", cfg.name);
    if dir.join("DONE").exists() {
        let valid = presets.clone().check().map_err(RunError::from)?;
        let saved = session::saved_config(dir)?;
        if saved != presets {
            let diff = session::config_diff(&saved, &presets).lines().map(str::trim).collect::<Vec<_>>().join("; ");
            return Err(CliError::Usage(anyhow::anyhow!(
                "{} holds the preset phase of another config ({diff}); give another --out",
                dir.display()
            )));
        }
        session::verify_body(dir, &valid)?;
        let state = checkpoint::read_state(dir, &valid)?;
        return Ok(Some(state.ok_or(RunError::NoUsableCheckpoint(format!("{}: finished without a checkpoint", dir.display())))?));
    }
    let session =
        if dir.join("config.toml").exists() { session::resume(dir, Some(presets), false)? } else { session::start(presets, dir)? };
    let mut progress = RunProgress::new(&session, View::auto(quiet), || stop_signal() != 0);
    let session::Session { cfg, mut dir, state } = session;
    let result = coadapt::run(&cfg, &mut dir, state, &mut progress);
    progress.finish();
    match result {
        Err(RunError::Interrupted { .. }) => Ok(None),
        other => Ok(Some(other?)),
    }
}

/// A signal stopped the command: what is kept, and the exit code of that signal.
fn stopped(out: &Path) -> ExitCode {
    eprintln!(
        "stopped; the preset phase in {} (checkpointed) and the finished designs in {} are kept: the same command goes on from them",
        out.join("presets").display(),
        out.join("designs").display()
    );
    ExitCode::from(128 + stop_signal() as u8)
}

/// "design 3/15 (preset) [ξ]: best 240.1 -> 310.2, median 120.0 -> 180.5, robust 200.4 -> 290.0"
/// for a design whose short training was `short`.
fn design_line(i: usize, total: usize, d: &DesignFidelity, short: Budget) -> String {
    let value = |r: Option<f32>| r.map_or("–".into(), |r| format!("{r:.1}"));
    let medians = d.medians(short);
    format!(
        "design {}/{total} ({}) [{}]: best {:.1} -> {:.1}, median {} -> {}, robust {} -> {}",
        i + 1,
        d.origin.as_str(),
        d.xi.iter().map(|x| format!("{x:.3}")).collect::<Vec<_>>().join(","),
        d.short.best,
        d.long.best,
        value(medians.map(|m| m.short)),
        value(medians.map(|m| m.long)),
        value(d.short.robust),
        value(d.long.robust)
    )
}
