//! Which mask policy finds the better designs? (issue 10 §2: the default of `method.masks`.)
//!
//! On a trained Q′ run, repeats the run's design search N times per objective (LCB and UCB,
//! λ = 1) and per mask policy (`per-search`, `per-evaluation`), seed r giving both policies the
//! same start states and swarm start, and re-scores every chosen design on 100 fresh dropout
//! masks (same start states). The higher re-scored objective wins; both policies do the same
//! swarm evaluations unless the early stop ends one sooner (the mean iterations are printed).
//!
//! ```text
//! cargo run --release -p coadapt --example mask_study -- RUN_DIR [SEARCHES] [--no-early-stop]
//! ```
//! Prints a Markdown table (docs/results/masks.md holds the committed one).

use coadapt::{Config, checkpoint, uncertainty_source};
use coadapt_design::{Masks, Objective, Schedule, SelectionParams, SourceKind, estimate_at};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::error::Error;
use std::path::PathBuf;

/// Masks the chosen design is re-scored on.
const RESCORE_PASSES: usize = 100;

fn main() -> Result<(), Box<dyn Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let run_dir = PathBuf::from(args.first().ok_or("usage: mask_study RUN_DIR [SEARCHES] [--no-early-stop]")?);
    let searches: u64 = args.get(1).filter(|a| !a.starts_with("--")).map_or(Ok(20), |a| a.parse())?;
    let no_early_stop = args.iter().any(|a| a == "--no-early-stop");
    let cfg = Config::load(run_dir.join("config.toml").to_str().ok_or("path is not UTF-8")?)?.check()?;
    let s = checkpoint::read_latest(&run_dir, &cfg)?.ok_or("the run has no checkpoint")?;
    let pool = s.start_states.to_matrix();
    let space = cfg.env().design_space();
    let bounds: Vec<(f32, f32)> = space.lower().iter().zip(space.upper()).map(|(&l, &u)| (l, u)).collect();
    let mut rescorer = s.critics.source(SourceKind::QPrime, &s.pop, RESCORE_PASSES).ok_or("the run has no Q′ ([q_prime])")??;

    println!(
        "Run `{}`, after {} designs; {searches} searches per cell, PSO {}×{}{}; T = {} passes in the search, {RESCORE_PASSES} to re-score.\n",
        run_dir.display(),
        s.designs.len(),
        cfg.method().pso.particles,
        cfg.method().pso.iterations,
        if no_early_stop { ", no early stop" } else { " with the config's early stop" },
        cfg.method().passes
    );
    println!(
        "| objective | masks | re-scored objective, mean [95 % CI] | per-search − per-evaluation, paired mean [95 % CI] | mean iterations |"
    );
    println!("|---|---|---|---|---|");
    for objective in [Objective::Lcb { lambda: 1.0 }, Objective::Ucb { lambda: 1.0 }] {
        let mut scores = Vec::new();
        for masks in [Masks::PerSearch, Masks::PerEvaluation] {
            let mut params =
                SelectionParams { explore: objective, exploit: objective, schedule: Schedule::Alternate, masks, ..cfg.method().clone() };
            if no_early_stop {
                params.pso.early_stop = None;
            }
            let selection = params.check()?;
            let (mut rescored, mut iterations) = (Vec::new(), 0);
            for r in 0..searches {
                let mut source = uncertainty_source(&cfg, &s.pop, &s.critics)?;
                let choice = selection.select_design(0, source.as_mut(), &bounds, &pool, &[], &mut ChaCha8Rng::seed_from_u64(r))?;
                iterations += choice.search.as_ref().map_or(0, |x| x.iterations);
                let (mu, sigma) =
                    estimate_at(rescorer.as_mut(), &choice.xi, &choice.start_states, &mut ChaCha8Rng::seed_from_u64(1_000_000 + r));
                rescored.push(f64::from(objective.score(mu, sigma).expect("not random")));
            }
            scores.push(rescored);
            let (m, h) = mean_ci(scores.last().unwrap());
            let paired = if masks == Masks::PerEvaluation {
                let d: Vec<f64> = scores[0].iter().zip(&scores[1]).map(|(a, b)| a - b).collect();
                let (dm, dh) = mean_ci(&d);
                format!("{dm:+.4} [{:+.4}, {:+.4}]", dm - dh, dm + dh)
            } else {
                String::new()
            };
            println!(
                "| {objective:?} | {masks:?} | {m:.4} [{:.4}, {:.4}] | {paired} | {:.1} |",
                m - h,
                m + h,
                iterations as f64 / searches as f64
            );
        }
    }
    Ok(())
}

/// Mean and the half-width of its normal-approximation 95 % CI.
fn mean_ci(v: &[f64]) -> (f64, f64) {
    let n = v.len() as f64;
    let m = v.iter().sum::<f64>() / n;
    let var = v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1.0).max(1.0);
    (m, 1.96 * (var / n).sqrt())
}
