//! The fidelity of a protocol: do its per-design returns rank designs as a longer training
//! of each design does? A comparison of design-selection methods is only as good as the
//! returns it compares, so a protocol is fit to compare methods when this rank correlation is
//! high (the goal is Spearman ρ ≥ 0.8).
//!
//! From one preset phase (the protocol's own, trained once), every design of a fixed set (the
//! run's presets, then random ones) is trained as the loop trains a chosen design: the
//! individual networks copied from the population, the individual buffer emptied, then
//! `factor` × its budget (`designs.episodes`, and `designs.min_steps` where it has a minimum
//! of steps) with the protocol's updates and evaluations. The episodes up to the first that
//! meets the budget are exactly the protocol's training of that design (the
//! longer training only goes on from there, every stream where the loop has it), so one
//! training gives both the short and the long returns. The population networks are not
//! updated: nothing a design's returns depend on reads them after the copy. Every design starts
//! from the same state and streams (common random numbers), so designs differ only by design.
//!
//! Each design is saved as it finishes ([`DesignStore`]), so a measurement that is stopped
//! keeps its finished designs and the next call trains only the rest.

use crate::RunError;
use crate::config::{Budget, Score, ValidConfig};
use crate::fsio::write_atomic;
use crate::run::{Acting, collect_episode, evaluate, individual_updates, robust_return, start_individual};
use crate::rundir::{best_return, median_return};
use crate::state::{RunState, stream};
use coadapt_params::{Check, Invalid, at_least, at_most};
use coadapt_sac::Batch;
use rand::{Rng, RngCore};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// What the fidelity protocol measures beyond the run's own config.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FidelityParams {
    /// Random designs (uniform in the design space) measured after the presets (0 to 1000).
    pub random: usize,
    /// The long training is this many times the protocol's budget for a chosen design (2 to
    /// 100): its `designs.episodes` and its `designs.min_steps`.
    pub factor: usize,
}

impl Default for FidelityParams {
    fn default() -> Self {
        Self { random: 10, factor: 4 }
    }
}

impl Check for FidelityParams {
    fn validate(&self) -> Result<(), Invalid> {
        at_most("fidelity.random", self.random, 1000, "a sane budget")?;
        at_least("fidelity.factor", self.factor, 2)?;
        at_most("fidelity.factor", self.factor, 100, "a sane budget")
    }
}

/// Where a measured design comes from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Origin {
    /// One of the run's presets (the designs its preset phase trained on).
    Preset,
    /// Uniform in the design space, from the run's seed.
    Random,
}

impl Origin {
    /// The name written to `fidelity.csv`.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Preset => "preset",
            Self::Random => "random",
        }
    }
}

/// The two measures of one design after one length of training that need it played: its
/// median evaluation returns are read from [`DesignFidelity::returns`] (see
/// [`DesignFidelity::medians`]), so that designs saved before they were measured have them too.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Returns {
    /// The best evaluation return during the training (the seed's measure).
    pub best: f32,
    /// The mean of the `designs.robust_evals` deterministic episodes after it (none when 0).
    pub robust: Option<f32>,
}

/// One design of the fixed set, trained for the protocol's budget and `factor` times it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DesignFidelity {
    /// Where it comes from.
    pub origin: Origin,
    /// The design vector ξ.
    pub xi: Vec<f32>,
    /// Evaluation return after each of the long training's episodes.
    pub returns: Vec<f32>,
    /// Environment steps of each of them (absent from designs saved before it was kept).
    #[serde(default)]
    pub steps: Vec<usize>,
    /// After the protocol's budget for a chosen design.
    pub short: Returns,
    /// After `factor` × that budget.
    pub long: Returns,
}

/// The fixed set of designs: the run's presets, then `random` uniform ones from a stream of
/// the seed that the run itself never reads.
pub fn designs(cfg: &ValidConfig, params: &FidelityParams) -> Vec<(Origin, Vec<f32>)> {
    let space = cfg.env().design_space();
    let mut rng = stream(cfg.seed(), 8);
    let presets = cfg.env().presets().into_iter().take(cfg.designs().presets).map(|xi| (Origin::Preset, xi));
    let random = (0..params.random)
        .map(|_| (Origin::Random, space.lower().iter().zip(space.upper()).map(|(&lo, &hi)| rng.random_range(lo..=hi)).collect()));
    presets.chain(random).collect()
}

/// Trains every design of `designs` from `base` (the end of the preset phase), two at a time
/// on the machine's cores, except those `store` holds from an earlier call; each trained one is
/// saved to `store` as it finishes. `done` hears of each design as it finishes, with `true`
/// when it was kept from the store. `None` when `stop` answered true (checked after every
/// episode): the designs that had finished stay in `store`.
pub fn measure(
    cfg: &ValidConfig,
    base: &RunState,
    designs: &[(Origin, Vec<f32>)],
    factor: usize,
    store: &DesignStore,
    done: &(dyn Fn(usize, &DesignFidelity, bool) + Sync),
    stop: &(dyn Fn() -> bool + Sync),
) -> Result<Option<Vec<DesignFidelity>>, RunError> {
    let measured: Result<Vec<Option<DesignFidelity>>, RunError> = designs
        .par_iter()
        .enumerate()
        .map(|(i, (origin, xi))| {
            if let Some(kept) = store.load(i, *origin, xi)? {
                done(i, &kept, true);
                return Ok(Some(kept));
            }
            let design = train_design(cfg, base, *origin, xi, factor, stop)?;
            if let Some(d) = &design {
                store.save(i, d)?;
                done(i, d, false);
            }
            Ok(design)
        })
        .collect();
    Ok(measured?.into_iter().collect())
}

/// The finished designs of one measurement, one JSON file each (`design-001.json`, …), in a
/// folder named after its short and long budget: measurements of other budgets from the same
/// preset phase keep theirs apart.
#[derive(Clone, Debug)]
pub struct DesignStore {
    dir: PathBuf,
}

impl DesignStore {
    /// The store of the measurement of `cfg`'s budget, `factor` times longer, under `out`
    /// (`out/designs/<short>-<long>/`, each as episodes, or `<episodes>e<steps>s` with a
    /// minimum of steps). The preset phase pins everything else a design's training reads
    /// (the update schedule too), and the design vector is checked on load.
    pub fn new(out: &Path, cfg: &ValidConfig, factor: usize) -> Self {
        let short = chosen_budget(cfg);
        let name = |b: Budget| match b.min_steps {
            0 => b.episodes.to_string(),
            steps => format!("{}e{steps}s", b.episodes),
        };
        Self { dir: out.join("designs").join(format!("{}-{}", name(short), name(short.times(factor)))) }
    }

    fn path(&self, i: usize) -> PathBuf {
        self.dir.join(format!("design-{:03}.json", i + 1))
    }

    /// Design `i` as an earlier call saved it; `None` when none was saved, or for another
    /// design (it is trained again, and the file replaced).
    pub fn load(&self, i: usize, origin: Origin, xi: &[f32]) -> Result<Option<DesignFidelity>, RunError> {
        let path = self.path(i);
        let text = match std::fs::read_to_string(&path) {
            Ok(text) => text,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
            Err(e) => return Err(RunError::io(&path, e)),
        };
        let saved: DesignFidelity = serde_json::from_str(&text).map_err(|e| RunError::corrupt(&path, e))?;
        Ok((saved.origin == origin && saved.xi == xi).then_some(saved))
    }

    /// Saves design `i` atomically.
    pub fn save(&self, i: usize, design: &DesignFidelity) -> Result<(), RunError> {
        let path = self.path(i);
        let json = serde_json::to_string(design).map_err(|e| RunError::corrupt(&path, e))?;
        write_atomic(&path, json.as_bytes()).map_err(|e| RunError::io(&path, e))
    }
}

/// The loop's training of one chosen design (individual side), `factor` × its budget
/// episodes long, with both measures after the short and the long budget.
fn train_design(
    cfg: &ValidConfig,
    base: &RunState,
    origin: Origin,
    xi: &[f32],
    factor: usize,
    stop: &(dyn Fn() -> bool + Sync),
) -> Result<Option<DesignFidelity>, RunError> {
    let (mut ind, mut buffers) = (base.ind.clone(), base.buffers.clone());
    start_individual(&base.pop, &base.critics, &mut ind, &mut buffers, xi)?;
    let (mut streams, mut env, mut acting, mut batch) = (base.streams.clone(), cfg.env().build(), Acting::default(), Batch::default());
    env.set_design(xi)?;
    let budget = chosen_budget(cfg);
    let (mut returns, mut episode_steps) = (Vec::with_capacity(factor * budget.episodes), Vec::new());
    let (mut short, mut steps) = (None, 0);
    while !budget.times(factor).reached(returns.len(), steps) {
        let taken = collect_episode(cfg, env.as_mut(), &ind, &mut buffers, &mut streams, &mut acting)?;
        let (ind_updates, _) = cfg.designs().count_episode(&mut steps, taken);
        episode_steps.push(taken);
        if returns.len() >= cfg.designs().initial_episodes {
            individual_updates(ind_updates, &mut ind, &mut batch, &mut streams.ind, &buffers)?;
        }
        returns.push(evaluate(cfg, env.as_mut(), &ind, streams.env.next_u64(), &mut acting)?);
        if short.is_none() && budget.reached(returns.len(), steps) {
            short = Some(Returns { best: best_return(&returns), robust: robust_return(cfg, env.as_mut(), &ind, &mut acting)? });
        }
        if stop() {
            return Ok(None);
        }
    }
    let short = short.expect("factor >= 1 reaches the short budget");
    // At factor 1 (the surrogate analysis's `--train`) the long training is the short one:
    // its robust episodes are not played twice.
    let long = match factor {
        1 => short,
        _ => Returns { best: best_return(&returns), robust: robust_return(cfg, env.as_mut(), &ind, &mut acting)? },
    };
    Ok(Some(DesignFidelity { origin, xi: xi.to_vec(), returns, steps: episode_steps, short, long }))
}

/// The protocol's budget for a chosen design: what the short training of every measured
/// design is (presets included: the loop would train any of them so after the presets).
pub fn chosen_budget(cfg: &ValidConfig) -> Budget {
    cfg.designs().for_design(cfg.designs().presets)
}

/// The median evaluation returns of one measured design.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Medians {
    /// Of the short training: its first episodes, up to the first that met the short budget.
    pub short: f32,
    /// Of the long training: all of its episodes.
    pub long: f32,
    /// Of the long training's episodes after the short ones alone (NaN where there are none):
    /// the long median shares the short one's episodes, this one shares none.
    pub later: f32,
}

impl DesignFidelity {
    /// Its median evaluation returns, whose short training was `short`; `None` where the
    /// episodes' steps were not kept and the short budget has a minimum of steps.
    pub fn medians(&self, short: Budget) -> Option<Medians> {
        let episodes = match short.min_steps {
            0 => Some(short.episodes.min(self.returns.len())),
            _ => short.episodes_in(&self.steps),
        }?;
        let (first, rest) = self.returns.split_at(episodes);
        Some(Medians { short: median_return(first), long: median_return(&self.returns), later: median_return(rest) })
    }
}

/// The rank correlation at which a protocol is fit to compare design-selection methods.
pub const FIT: f64 = 0.8;

/// The rank correlations of one measured set: short against long training, per measure.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Fidelity {
    /// Spearman ρ of the best evaluation returns (`None` below 3 designs or when constant).
    pub best: Option<f64>,
    /// Spearman ρ of the robust returns.
    pub robust: Option<f64>,
    /// Spearman ρ of the median evaluation returns.
    pub median: Option<f64>,
    /// Spearman ρ of the short training's median against that of the long training's later
    /// episodes alone ([`Medians::later`]): the part of `median` that their shared episodes do
    /// not explain. Reported beside it; `median` decides.
    pub median_later: Option<f64>,
}

impl Fidelity {
    /// The correlations of `designs`, whose short training was `short`.
    pub fn of(designs: &[DesignFidelity], short: Budget) -> Self {
        let column = |f: fn(&Returns) -> Option<f32>, long: bool| -> Vec<f64> {
            designs.iter().map(|d| f(if long { &d.long } else { &d.short }).map_or(f64::NAN, f64::from)).collect()
        };
        let rho = |f: fn(&Returns) -> Option<f32>| spearman(&column(f, false), &column(f, true));
        let medians: Vec<Option<Medians>> = designs.iter().map(|d| d.medians(short)).collect();
        let median_column =
            |f: fn(&Medians) -> f32| -> Vec<f64> { medians.iter().map(|m| m.as_ref().map_or(f64::NAN, |m| f64::from(f(m)))).collect() };
        let short_medians = median_column(|m| m.short);
        Self {
            best: rho(|r| Some(r.best)),
            robust: rho(|r| r.robust),
            median: spearman(&short_medians, &median_column(|m| m.long)),
            median_later: spearman(&short_medians, &median_column(|m| m.later)),
        }
    }

    /// The correlation of the measure `score` ranks by.
    pub fn of_score(&self, score: Score) -> Option<f64> {
        match score {
            Score::Best => self.best,
            Score::Median => self.median,
        }
    }

    /// Whether the protocol is fit to compare methods: ρ ≥ [`FIT`] on the measure the
    /// comparison ranks by (its `designs.score`). A high ρ on another measure alone does not
    /// make it fit: that is not the measure the comparison's verdict reads.
    pub fn fit(&self, score: Score) -> bool {
        self.of_score(score).is_some_and(|rho| rho >= FIT)
    }
}

/// `fidelity.csv`: one row per design (whose short training was `short`), its measures after
/// the short and the long training and every evaluation return (`;`-separated).
pub fn csv(designs: &[DesignFidelity], short: Budget) -> String {
    let dim = designs.first().map_or(0, |d| d.xi.len());
    let mut out = String::from("design,origin");
    (0..dim).for_each(|i| out.push_str(&format!(",xi_{i}")));
    out.push_str(",best_short,robust_short,best_long,robust_long,median_short,median_long,returns\n");
    let opt = |v: Option<f32>| v.map_or(String::new(), |v| v.to_string());
    for (i, d) in designs.iter().enumerate() {
        let xi: String = d.xi.iter().map(|x| format!(",{x}")).collect();
        let returns: Vec<String> = d.returns.iter().map(f32::to_string).collect();
        let medians = d.medians(short);
        out.push_str(&format!(
            "{},{}{xi},{},{},{},{},{},{},{}\n",
            i + 1,
            d.origin.as_str(),
            d.short.best,
            opt(d.short.robust),
            d.long.best,
            opt(d.long.robust),
            opt(medians.map(|m| m.short)),
            opt(medians.map(|m| m.long)),
            returns.join(";")
        ));
    }
    out
}

/// Writes `protocol.toml` (the resolved config measured), `fidelity.csv` and `fidelity.json`
/// (the correlations, the budgets and the parameters) into `out`, each atomically.
pub fn write(out: &Path, cfg: &ValidConfig, params: &FidelityParams, designs: &[DesignFidelity]) -> Result<Fidelity, RunError> {
    let short = chosen_budget(cfg);
    let fidelity = Fidelity::of(designs, short);
    let score = cfg.designs().score;
    let summary = serde_json::json!({
        "spearman_best": fidelity.best,
        "spearman_robust": fidelity.robust,
        "spearman_median": fidelity.median,
        "spearman_median_later": fidelity.median_later,
        "score": score,
        "ranked_by": score.describe(),
        "fit_at": FIT,
        "fit": fidelity.fit(score),
        "designs": designs.len(),
        "short_episodes": cfg.designs().episodes,
        "long_episodes": params.factor * cfg.designs().episodes,
        "short_min_steps": cfg.designs().min_steps,
        "long_min_steps": params.factor * cfg.designs().min_steps,
        "ind_updates": cfg.designs().ind_updates,
        "updates": cfg.designs().updates,
        "robust_evals": cfg.designs().robust_evals,
        "fidelity": params,
    });
    let files = [
        ("protocol.toml", cfg.get().to_toml().into_bytes()),
        ("fidelity.csv", csv(designs, short).into_bytes()),
        ("fidelity.json", format!("{summary:#}\n").into_bytes()),
    ];
    for (name, bytes) in files {
        let path = out.join(name);
        write_atomic(&path, &bytes).map_err(|e| RunError::io(&path, e))?;
    }
    Ok(fidelity)
}

/// Spearman's rank correlation of the pairs whose both values are finite: Pearson's
/// correlation of their ranks, ties given their mean rank. `None` below 3 pairs or when one
/// side is constant.
pub fn spearman(a: &[f64], b: &[f64]) -> Option<f64> {
    let (x, y): (Vec<f64>, Vec<f64>) = a.iter().zip(b).filter(|(x, y)| x.is_finite() && y.is_finite()).map(|(&x, &y)| (x, y)).unzip();
    if x.len() < 3 {
        return None;
    }
    pearson(&ranks(&x), &ranks(&y))
}

/// Ranks from 1, ties given the mean of the ranks they span.
fn ranks(values: &[f64]) -> Vec<f64> {
    let mut order: Vec<usize> = (0..values.len()).collect();
    order.sort_by(|&i, &j| values[i].total_cmp(&values[j]));
    let mut ranks = vec![0.0; values.len()];
    let mut start = 0;
    while start < order.len() {
        let end = (start..order.len()).find(|&k| values[order[k]] != values[order[start]]).unwrap_or(order.len());
        let mean_rank = (start + end + 1) as f64 / 2.0;
        for &i in &order[start..end] {
            ranks[i] = mean_rank;
        }
        start = end;
    }
    ranks
}

fn pearson(x: &[f64], y: &[f64]) -> Option<f64> {
    let n = x.len() as f64;
    let (mx, my) = (x.iter().sum::<f64>() / n, y.iter().sum::<f64>() / n);
    let cov: f64 = x.iter().zip(y).map(|(a, b)| (a - mx) * (b - my)).sum();
    let (vx, vy): (f64, f64) = (x.iter().map(|a| (a - mx).powi(2)).sum(), y.iter().map(|b| (b - my).powi(2)).sum());
    (vx > 0.0 && vy > 0.0).then(|| cov / (vx * vy).sqrt())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Against values worked by hand: a monotone map gives 1, its reverse −1; with ties
    /// x = (1, 2, 2, 3), y = (1, 3, 2, 4) rank as (1, 2.5, 2.5, 4) and (1, 3, 2, 4), whose
    /// Pearson correlation is 4.5 / √(4.5 · 5) = 0.9487; NaN pairs are left out.
    #[test]
    fn spearman_ranks_with_ties() {
        let x = [0.1, 5.0, 2.0, 3.0];
        assert_eq!(spearman(&x, &x.map(|v: f64| v.exp())), Some(1.0));
        assert_eq!(spearman(&x, &x.map(|v| -v * v)), Some(-1.0));
        let rho = spearman(&[1.0, 2.0, 2.0, 3.0, f64::NAN], &[1.0, 3.0, 2.0, 4.0, 7.0]).unwrap();
        assert!((rho - 4.5 / (4.5f64 * 5.0).sqrt()).abs() < 1e-12, "{rho}");
        assert_eq!(spearman(&[1.0, 2.0], &[2.0, 1.0]), None);
        assert_eq!(spearman(&[1.0, 1.0, 1.0], &[1.0, 2.0, 3.0]), None);
    }

    /// Bug: `coadapt fidelity` called a protocol fit when either ρ was ≥ 0.8, so a protocol
    /// whose robust return ranked well but whose best return (the measure the comparison ranks
    /// by) did not was called fit. Now only the ρ of the protocol's score decides.
    #[test]
    fn fit_is_judged_on_the_protocols_score_alone() {
        let fit = |best, robust, median, score| Fidelity { best, robust, median, median_later: Some(1.0) }.fit(score);
        assert!(fit(Some(0.96), Some(0.70), Some(0.1), Score::Best));
        assert!(fit(Some(FIT), None, None, Score::Best));
        assert!(!fit(Some(0.79), Some(0.99), Some(0.99), Score::Best), "another ρ alone must not make a protocol fit");
        assert!(!fit(None, Some(0.95), None, Score::Best));
        assert!(fit(Some(0.41), Some(0.09), Some(0.85), Score::Median));
        assert!(!fit(Some(0.95), Some(0.95), Some(0.5), Score::Median), "the median's ρ decides under the median score");
    }

    /// The median measures the short training's episodes alone: with a minimum of steps, the
    /// episodes up to the first that met it (here 2 episodes of 60 steps reach 2 and 100
    /// steps after the second), and all of them for the long one.
    #[test]
    fn the_short_median_reads_the_episodes_of_the_short_budget() {
        let design = |steps: Vec<usize>| DesignFidelity {
            origin: Origin::Random,
            xi: vec![1.0],
            returns: vec![10.0, 30.0, 1000.0, 20.0, 25.0],
            steps,
            short: Returns { best: 30.0, robust: None },
            long: Returns { best: 1000.0, robust: None },
        };
        let short = Budget { episodes: 2, min_steps: 100 };
        let medians = |steps, short| design(steps).medians(short).map(|m| (m.short, m.long, m.later));
        assert_eq!(medians(vec![60; 5], short), Some((20.0, 25.0, 25.0)), "later: 1000, 20, 25");
        assert_eq!(medians(vec![20, 20, 60, 60, 60], short), Some((30.0, 25.0, 22.5)), "3 episodes to reach 100 steps");
        assert_eq!(medians(Vec::new(), short), None, "no steps kept: the short end is unknown");
        assert_eq!(medians(Vec::new(), Budget { episodes: 3, min_steps: 0 }), Some((30.0, 25.0, 22.5)));
    }
}
