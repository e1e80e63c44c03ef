//! `coadapt report`: every figure of the seed from run and sweep directories, in one HTML page.

use coadapt_report::{ReportOptions, RewardPick, generate};
use std::path::PathBuf;

/// Arguments of `coadapt report`.
#[derive(clap::Args)]
pub struct ReportArgs {
    /// Run directories, or folders holding run directories up to three levels down (sweeps:
    /// OUT/method/env/seed-N).
    #[arg(required = true)]
    dirs: Vec<PathBuf>,
    /// Folder to write index.html, summary.md and the figures (SVG, PNG) into.
    #[arg(long)]
    out: PathBuf,
    /// Reward of the summary's "designs to reach" column (default: 80 % of the median final
    /// best-so-far of all runs of a body).
    #[arg(long)]
    threshold: Option<f64>,
    /// Which evaluation return stands for a design: its best, its last, its robust return (the
    /// mean of the deterministic episodes after its training) or its median (default: the
    /// runs' `designs.score`, the best unless every run ranks by the median).
    #[arg(long, value_enum)]
    reward: Option<Reward>,
    /// Start states each point of the μ/σ maps is averaged over, drawn from the run's start
    /// states (default: the seed's 256; 32, as the `cpu` preset's design search uses, is faster).
    #[arg(long, value_name = "N", default_value_t = coadapt_report::MAP_STATES,
          value_parser = clap::builder::RangedU64ValueParser::<usize>::new().range(1..=65_536))]
    map_states: usize,
    /// Also write the summary to this Markdown file (e.g. docs/results/cpu-compare.md), with
    /// links into --out, which must be in the file's folder or below.
    #[arg(long)]
    markdown: Option<PathBuf>,
    /// The method the paired table compares the others with, seed by seed (default: the
    /// method named `baseline`).
    #[arg(long, value_name = "METHOD")]
    baseline: Option<String>,
}

/// `--reward` values.
#[derive(Clone, Copy, Debug, clap::ValueEnum)]
enum Reward {
    /// The best evaluation return over the design's training episodes (the seed's figures).
    Best,
    /// The evaluation return after its last training episode.
    Final,
    /// The mean of the deterministic episodes after its training (`designs.robust_evals`).
    Robust,
    /// The median of its evaluation returns over its training episodes (`designs.score =
    /// "median"`).
    Median,
}

/// Runs `coadapt report` and prints the path of `index.html`.
pub fn run(args: &ReportArgs) -> anyhow::Result<()> {
    let reward = args.reward.map(|reward| match reward {
        Reward::Best => RewardPick::Best,
        Reward::Final => RewardPick::Final,
        Reward::Robust => RewardPick::Robust,
        Reward::Median => RewardPick::Median,
    });
    let opts = ReportOptions {
        threshold: args.threshold,
        reward,
        markdown: args.markdown.clone(),
        map_states: args.map_states,
        baseline: args.baseline.clone(),
    };
    let report = generate(&args.dirs, &args.out, &opts)?;
    if report.partial > 0 || report.missing > 0 {
        eprintln!(
            "note: {} of {} run(s) are partial and {} folder(s) hold no run; the report lists them in section 0",
            report.partial, report.runs, report.missing
        );
    }
    println!("{}", report.index.display());
    Ok(())
}
