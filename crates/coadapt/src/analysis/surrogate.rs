//! The surrogate's quality (issue 28, item 1): how well does the learned Q predict how good a
//! design is? Every argmax rule of Q picks worse designs than a random one on the CPU
//! protocol, so the prediction itself is measured, three ways:
//!
//! 1. **Chosen designs.** μ at selection against the robust return each chosen design
//!    (explore or exploit; presets left out) reached: Spearman ρ over the run
//!    (`surrogate_chosen.csv`; the report pools them per method and kind of choice).
//! 2. **A held-out panel.** [`PANEL_UNIFORM`] uniform designs and [`PANEL_CORNERS`] corners of
//!    the design box, drawn from a stream of the run's seed that nothing else reads (the same
//!    panel for every method of a seed). At each analysed snapshot every surrogate the run has
//!    (Q_pop's deterministic μ; Q′, the ensemble, the probabilistic critic where the config has
//!    them) predicts each panel design, and π_pop's **zero-shot** value on it is measured:
//!    deterministic rollouts from R fixed reset seeds, whose reset observations are also the
//!    start states the μ average over. Per snapshot and surrogate: ρ of μ against the
//!    zero-shot value, the error against the distance to the nearest design the snapshot had
//!    seen, and corners against the interior (`surrogate_panel.csv`, `surrogate_summary.csv`).
//! 3. **Zero-shot against trained** ([`SurrogateParams::train`]): some panel designs trained
//!    for the protocol's budget of a chosen design from the newest checkpoint, as the fidelity
//!    protocol trains a design (`surrogate_trained.csv`): is the zero-shot value the target a
//!    design search should rank by?
//!
//! Everything is read from the run directory (snapshots, the newest checkpoint); nothing of the
//! run changes. The panel's bodies are stepped together in one [`VecEnv`] and π_pop acts on all
//! of them in one batched pass per step, so a snapshot costs about 40 · R episodes of physics.

use crate::checkpoint::{self, Networks};
use crate::config::{Source, ValidConfig};
use crate::critics::{PopCritics, uncertainty_source};
use crate::fidelity::{self, DesignStore, Origin, spearman};
use crate::fsio::write_atomic;
use crate::rundir::{DesignKind, DesignRecord};
use crate::session::saved_config;
use crate::state::stream;
use crate::{ConfigError, RunError};
use coadapt_design::{DeterministicQ, PolicyQ, SourceKind, Uncertainty, estimate_at};
use coadapt_env::{DesignSpace, VecEnv};
use coadapt_nn::Matrix;
use coadapt_params::{Invalid, at_least, at_most, require};
use coadapt_sac::{Policy, PolicySample, Sac};
use rand::RngCore;
use rand_chacha::ChaCha8Rng;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// Uniform designs of the panel (its first rows).
pub const PANEL_UNIFORM: usize = 32;
/// Corners of the design box in the panel (its last rows), drawn without replacement from the
/// 2^dim corners (all of them where there are fewer).
pub const PANEL_CORNERS: usize = 8;
/// The panel's stream of the run's seed: ids 0–8 are the run's and the fidelity protocol's
/// (`state::stream`); 20 leaves room for more of theirs.
const PANEL_STREAM: u64 = 20;
/// Bound of [`SurrogateParams::rollouts`]: 40 · 64 bodies stepped at once.
const MAX_ROLLOUTS: usize = 64;
/// Spearman's ρ needs 3 pairs: the fewest designs `train` may ask for.
const MIN_TRAIN: usize = 3;

/// `surrogate_chosen.csv`: the run's chosen designs, μ at selection and the robust return.
pub const CHOSEN_FILE: &str = "surrogate_chosen.csv";
/// `surrogate_panel.csv`: every panel design at every analysed snapshot, one row per surrogate.
pub const PANEL_FILE: &str = "surrogate_panel.csv";
/// `surrogate_summary.csv`: ρ and errors per snapshot, surrogate and group of the panel.
pub const SUMMARY_FILE: &str = "surrogate_summary.csv";
/// `surrogate_trained.csv`: the trained panel designs (with [`SurrogateParams::train`]).
pub const TRAINED_FILE: &str = "surrogate_trained.csv";
/// Folder of the trained designs, one JSON file each, so that a stopped `--train` keeps them.
const TRAINED_STORE: &str = "surrogate_trained";

/// Settings of the surrogate analysis.
#[derive(Clone, Debug, PartialEq)]
pub struct SurrogateParams {
    /// R: deterministic rollouts of π_pop per panel design, from R fixed reset seeds (the same
    /// for every design and snapshot); their reset observations are the start states μ is
    /// averaged over (1 to 64).
    pub rollouts: usize,
    /// Analyse the snapshots after every k-th design (design counts divisible by k) and the
    /// last one (at least 1).
    pub every: usize,
    /// Panel designs to train from the newest checkpoint for a chosen design's budget each (0: none;
    /// else 3 to the panel's 40), spread over the zero-shot ranking of the last snapshot.
    pub train: usize,
}

impl Default for SurrogateParams {
    fn default() -> Self {
        Self { rollouts: 4, every: 1, train: 0 }
    }
}

/// Every field within its range.
fn check(p: &SurrogateParams) -> Result<(), Invalid> {
    at_least("rollouts", p.rollouts, 1)?;
    at_most("rollouts", p.rollouts, MAX_ROLLOUTS, "bodies stepped at once: 40 per rollout")?;
    at_least("every", p.every, 1)?;
    let panel = PANEL_UNIFORM + PANEL_CORNERS;
    let range = format!("0 (none) or {MIN_TRAIN} to {panel} (the panel's designs; Spearman's ρ needs 3)");
    require(p.train == 0 || (MIN_TRAIN..=panel).contains(&p.train), "train", p.train, range)
}

/// The held-out designs: the same for every snapshot, and for every run of a seed.
#[derive(Clone, Debug, PartialEq)]
pub struct Panel {
    /// The designs: [`PANEL_UNIFORM`] uniform ones, then the corners.
    pub designs: Vec<Vec<f32>>,
    /// Whether each design is a corner of the box.
    pub corner: Vec<bool>,
    /// The R reset seeds every design is rolled out from.
    pub reset_seeds: Vec<u64>,
    /// Noise of the stochastic surrogates (dropout masks): each reads a copy, so every
    /// surrogate and snapshot is scored on the same random numbers.
    noise: ChaCha8Rng,
}

/// The panel of `cfg`'s seed with `rollouts` reset seeds. The designs are drawn before the
/// seeds, so R does not change them.
pub fn panel(cfg: &ValidConfig, rollouts: usize) -> Panel {
    let space = cfg.env().design_space();
    let mut rng = stream(cfg.seed(), PANEL_STREAM);
    let mut designs: Vec<Vec<f32>> = (0..PANEL_UNIFORM).map(|_| space.sample(&mut rng)).collect();
    designs.extend(space.corner_sample(PANEL_CORNERS, &mut rng).into_iter().map(|(_, xi)| xi));
    let corner = (0..designs.len()).map(|i| i >= PANEL_UNIFORM).collect();
    let reset_seeds = (0..rollouts).map(|_| rng.next_u64()).collect();
    Panel { designs, corner, reset_seeds, noise: rng }
}

/// Euclidean distance from `xi` to the nearest of `seen`, in the design box scaled to [0, 1]
/// on every dimension (so that no limb counts more for its wider range); infinite when
/// nothing was seen.
pub fn nearest_seen(space: &DesignSpace, xi: &[f32], seen: &[Vec<f32>]) -> f32 {
    let widths: Vec<f32> = space.lower().iter().zip(space.upper()).map(|(lo, hi)| hi - lo).collect();
    let distance = |s: &Vec<f32>| xi.iter().zip(s).zip(&widths).map(|((a, b), w)| ((a - b) / w).powi(2)).sum::<f32>().sqrt();
    seen.iter().map(distance).fold(f32::INFINITY, f32::min)
}

/// A panel design's zero-shot value: π_pop's deterministic episodes on it (tanh of the policy
/// mean, as the loop's evaluations), averaged over the R start states.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ZeroShot {
    /// `sac.reward_scale` · Σ_t γ^t r_t (γ = `sac.discount`) over the episode's
    /// `designs.steps_per_episode` steps: what Q estimates, less two terms. Q is a soft value,
    /// which also adds −α log π of every later action (small at the configs' α = 0.01), and it
    /// bootstraps past the episode's end, which this sum cuts off (γ^T of the value:
    /// negligible at T = 1000 and γ = 0.99, not at the smoke preset's 50 steps). And Q values
    /// acting with the stochastic π_pop after the first action, while these episodes act with
    /// its mean, which runs faster: μ sits below this value (in a `cpu`-protocol run, by ~13 of
    /// ~21 after the last design). A design search reads only the ranks, which ρ compares.
    pub discounted: f32,
    /// The undiscounted return, the measure of `designs.csv`'s evaluations.
    pub undiscounted: f32,
}

/// One surrogate's predictions of every panel design at one snapshot.
#[derive(Clone, Debug, PartialEq)]
pub struct Predictions {
    /// The surrogate: `method.source`'s name of its kind (`deterministic-q`, `q-prime`, …).
    pub source: &'static str,
    /// μ of each panel design.
    pub mu: Vec<f32>,
    /// σ of each panel design (0 for the deterministic Q).
    pub sigma: Vec<f32>,
}

/// What one snapshot predicts and achieves on the panel.
#[derive(Clone, Debug, PartialEq)]
pub struct SnapshotResult {
    /// The design count of the snapshot (its networks had trained on designs 1 to this).
    pub designs_seen: usize,
    /// Training episodes the networks had had.
    pub global_episode: u64,
    /// Distance of each panel design to the nearest seen design ([`nearest_seen`]).
    pub nearest_seen: Vec<f32>,
    /// π_pop's zero-shot value on each panel design.
    pub zero_shot: Vec<ZeroShot>,
    /// Every surrogate's predictions, the deterministic Q_pop first.
    pub predictions: Vec<Predictions>,
}

/// Which panel designs a statistic covers.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Group {
    /// Every panel design.
    All,
    /// The corners of the box.
    Corner,
    /// The uniform designs.
    Interior,
}

impl Group {
    /// The name written to `surrogate_summary.csv`.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::All => "all",
            Self::Corner => "corner",
            Self::Interior => "interior",
        }
    }

    fn holds(self, corner: bool) -> bool {
        match self {
            Self::All => true,
            Self::Corner => corner,
            Self::Interior => !corner,
        }
    }
}

/// How well one surrogate predicted one group of the panel at one snapshot.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GroupStats {
    /// The group.
    pub group: Group,
    /// Its designs.
    pub n: usize,
    /// Spearman ρ of μ against the zero-shot discounted value.
    pub rho_discounted: Option<f64>,
    /// Spearman ρ of μ against the zero-shot undiscounted return.
    pub rho_undiscounted: Option<f64>,
    /// Mean of μ − the zero-shot discounted value (Q's bias).
    pub mean_error: f64,
    /// Mean of |μ − the zero-shot discounted value|.
    pub mean_abs_error: f64,
    /// Spearman ρ of |μ − zero-shot| against the distance to the nearest seen design: does Q
    /// err more away from what it trained on?
    pub rho_error_distance: Option<f64>,
}

/// The statistics of `p` at `snapshot` for every [`Group`].
pub fn group_stats(panel: &Panel, snapshot: &SnapshotResult, p: &Predictions) -> Vec<GroupStats> {
    [Group::All, Group::Corner, Group::Interior]
        .into_iter()
        .map(|group| {
            let rows: Vec<usize> = (0..panel.designs.len()).filter(|&i| group.holds(panel.corner[i])).collect();
            let column = |f: &dyn Fn(usize) -> f32| rows.iter().map(|&i| f64::from(f(i))).collect::<Vec<f64>>();
            let mu = column(&|i| p.mu[i]);
            let errors = column(&|i| p.mu[i] - snapshot.zero_shot[i].discounted);
            let abs: Vec<f64> = errors.iter().map(|e| e.abs()).collect();
            GroupStats {
                group,
                n: rows.len(),
                rho_discounted: spearman(&mu, &column(&|i| snapshot.zero_shot[i].discounted)),
                rho_undiscounted: spearman(&mu, &column(&|i| snapshot.zero_shot[i].undiscounted)),
                mean_error: mean(&errors),
                mean_abs_error: mean(&abs),
                rho_error_distance: spearman(&abs, &column(&|i| snapshot.nearest_seen[i])),
            }
        })
        .collect()
}

fn mean(values: &[f64]) -> f64 {
    values.iter().sum::<f64>() / values.len() as f64
}

/// (μ at selection, robust return) of the chosen designs of `kind` (explore and exploit for
/// `None`; presets are never chosen) that have both.
pub fn chosen_pairs(history: &[DesignRecord], kind: Option<DesignKind>) -> Vec<(f64, f64)> {
    history
        .iter()
        .filter(|d| d.kind != DesignKind::Preset && kind.is_none_or(|k| d.kind == k))
        .filter_map(|d| Some((f64::from(d.mu?), f64::from(d.robust_return?))))
        .collect()
}

/// Spearman ρ of μ at selection against the robust return over `pairs` ([`chosen_pairs`]).
pub fn chosen_rho(pairs: &[(f64, f64)]) -> Option<f64> {
    let (mu, robust): (Vec<f64>, Vec<f64>) = pairs.iter().copied().unzip();
    spearman(&mu, &robust)
}

/// A panel design trained for the protocol's budget.
#[derive(Clone, Debug, PartialEq)]
pub struct TrainedDesign {
    /// Its row in the panel.
    pub panel: usize,
    /// The best evaluation return of its training.
    pub best: f32,
    /// The mean of the `designs.robust_evals` deterministic episodes after it.
    pub robust: Option<f32>,
}

/// The trained panel designs, from the newest checkpoint.
#[derive(Clone, Debug, PartialEq)]
pub struct Trained {
    /// The design count of the checkpoint (and of the snapshot whose zero-shot values they
    /// are compared with).
    pub snapshot: usize,
    /// The designs, in order of their zero-shot value.
    pub designs: Vec<TrainedDesign>,
}

/// Rank correlations of the zero-shot values against the trained returns.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TrainedRho {
    /// Zero-shot discounted value against the trained robust return.
    pub discounted_robust: Option<f64>,
    /// Zero-shot discounted value against the trained best return.
    pub discounted_best: Option<f64>,
    /// Zero-shot undiscounted return against the trained robust return.
    pub undiscounted_robust: Option<f64>,
}

impl TrainedRho {
    /// The correlations over trained designs given as columns: their zero-shot discounted
    /// values and undiscounted returns, and their trained best and robust returns (NaN: none).
    pub fn of(discounted: &[f64], undiscounted: &[f64], best: &[f64], robust: &[f64]) -> Self {
        Self {
            discounted_robust: spearman(discounted, robust),
            discounted_best: spearman(discounted, best),
            undiscounted_robust: spearman(undiscounted, robust),
        }
    }
}

impl Trained {
    /// Its correlations with the zero-shot values of `at` (the snapshot it was trained from).
    pub fn rho(&self, at: &SnapshotResult) -> TrainedRho {
        let zero_shot = |f: fn(&ZeroShot) -> f32| self.designs.iter().map(|d| f64::from(f(&at.zero_shot[d.panel]))).collect::<Vec<_>>();
        let robust: Vec<f64> = self.designs.iter().map(|d| d.robust.map_or(f64::NAN, f64::from)).collect();
        let best: Vec<f64> = self.designs.iter().map(|d| f64::from(d.best)).collect();
        TrainedRho::of(&zero_shot(|z| z.discounted), &zero_shot(|z| z.undiscounted), &best, &robust)
    }
}

/// What the analysis found and wrote.
#[derive(Clone, Debug)]
pub struct SurrogateReport {
    /// The run's designs (presets included; [`chosen_pairs`] picks the chosen ones).
    pub history: Vec<DesignRecord>,
    /// The panel.
    pub panel: Panel,
    /// Every analysed snapshot, in order.
    pub snapshots: Vec<SnapshotResult>,
    /// The trained panel designs, with [`SurrogateParams::train`].
    pub trained: Option<Trained>,
    /// The files written.
    pub files: Vec<PathBuf>,
}

/// Runs the analysis on the run in `run_dir` and writes its files there (the run itself is not
/// touched). `stop` is asked after every training episode of `train`; when it answers true the
/// designs trained so far are kept (the next call trains only the rest) and the answer is
/// [`RunError::Interrupted`].
pub fn surrogate(run_dir: &Path, p: &SurrogateParams, stop: &(dyn Fn() -> bool + Sync)) -> Result<SurrogateReport, RunError> {
    check(p).map_err(ConfigError::from)?;
    let cfg = saved_config(run_dir)?.check()?;
    let history = checkpoint::read_history(run_dir)?.ok_or_else(|| RunError::corrupt(run_dir, "no checkpoint yet: nothing to analyse"))?;
    let counts = analysed_snapshots(&checkpoint::snapshot_designs(run_dir)?, p.every);
    if counts.is_empty() {
        let why = "no design-boundary snapshot (runs write them since snapshots/ exists): nothing to analyse";
        return Err(RunError::corrupt(&run_dir.join(checkpoint::SNAPSHOTS), why));
    }
    let panel = panel(&cfg, p.rollouts);
    let mut envs = PanelEnvs::new(&cfg, &panel)?;
    let starts = envs.start_states()?;
    let mut snapshots = Vec::with_capacity(counts.len());
    for &k in &counts {
        let networks = checkpoint::read_snapshot(run_dir, &cfg, k)?;
        snapshots.push(analyse_snapshot(&cfg, &panel, &mut envs, &starts, &networks)?);
    }
    let last = snapshots.last().expect("at least one snapshot");
    let trained = match p.train {
        0 => None,
        n => Some(train_panel(run_dir, &cfg, &panel, last, n, stop)?),
    };
    let files = write_files(run_dir, &history, &panel, &snapshots, trained.as_ref())?;
    Ok(SurrogateReport { history, panel, snapshots, trained, files })
}

/// The design counts of `available` that are analysed: every `every`-th and the last.
fn analysed_snapshots(available: &[usize], every: usize) -> Vec<usize> {
    let last = available.last().copied();
    available.iter().copied().filter(|&k| k.is_multiple_of(every) || Some(k) == last).collect()
}

/// The panel's bodies, R per design (env `d · R + r` is design `d` from reset seed `r`),
/// stepped together so that π_pop acts on all of them in one batched pass per step.
struct PanelEnvs {
    envs: VecEnv,
    /// Reset seed of each env.
    seeds: Vec<u64>,
    rollouts: usize,
}

impl PanelEnvs {
    fn new(cfg: &ValidConfig, panel: &Panel) -> Result<Self, RunError> {
        let rollouts = panel.reset_seeds.len();
        let bodies: Vec<Vec<f32>> = panel.designs.iter().flat_map(|xi| std::iter::repeat_n(xi.clone(), rollouts)).collect();
        let seeds = panel.designs.iter().flat_map(|_| panel.reset_seeds.iter().copied()).collect();
        Ok(Self { envs: VecEnv::with_designs(cfg.env(), &bodies)?, seeds, rollouts })
    }

    /// Every env reset from its seed: one observation per row, R rows per design (a reset is
    /// a pure function of the design and the seed, so these are every rollout's first state).
    fn reset(&mut self) -> Result<Matrix, RunError> {
        let mut obs = Matrix::zeros(self.envs.len(), self.envs.obs_dim());
        self.envs.reset(&self.seeds, &mut obs.data)?;
        Ok(obs)
    }

    /// The start states of each design, R × obs each.
    fn start_states(&mut self) -> Result<Vec<Matrix>, RunError> {
        let obs = self.reset()?;
        let per_design = self.rollouts * obs.cols;
        Ok(obs.data.chunks_exact(per_design).map(|rows| Matrix::from_vec(self.rollouts, obs.cols, rows.to_vec())).collect())
    }

    /// `policy`'s deterministic episodes on every env at once, averaged per design.
    fn zero_shot(&mut self, cfg: &ValidConfig, policy: &Policy) -> Result<Vec<ZeroShot>, RunError> {
        let mut obs = self.reset()?;
        let (mut actions, mut scratch) = (Matrix::default(), PolicySample::default());
        let (gamma, scale) = (f64::from(cfg.sac().discount), f64::from(cfg.sac().reward_scale));
        let mut sums = vec![(0.0f64, 0.0f64); self.envs.len()];
        let mut running = vec![true; self.envs.len()];
        let mut weight = scale;
        for _ in 0..cfg.designs().steps_per_episode {
            policy.deterministic(&obs, &mut actions, &mut scratch);
            // A finished env is reset instead of stepped (its transition is not counted): the
            // others go on in the same batch.
            let transitions = self.envs.step_autoreset(&actions.data, &self.seeds, &mut obs.data)?;
            for ((t, on), (discounted, total)) in transitions.iter().zip(&mut running).zip(&mut sums) {
                if *on {
                    (*discounted, *total) = (*discounted + weight * f64::from(t.reward), *total + f64::from(t.reward));
                    *on = !t.done();
                }
            }
            if !running.contains(&true) {
                break;
            }
            weight *= gamma;
        }
        let r = self.rollouts as f64;
        let per_design = sums.chunks_exact(self.rollouts).map(|rollouts| {
            let (discounted, total) = rollouts.iter().fold((0.0, 0.0), |(a, b), (d, t)| (a + d, b + t));
            ZeroShot { discounted: (discounted / r) as f32, undiscounted: (total / r) as f32 }
        });
        Ok(per_design.collect())
    }
}

/// The panel at one snapshot: distances, zero-shot values and every surrogate's predictions,
/// each design's μ on its own R start states.
fn analyse_snapshot(
    cfg: &ValidConfig,
    panel: &Panel,
    envs: &mut PanelEnvs,
    starts: &[Matrix],
    networks: &Networks,
) -> Result<SnapshotResult, RunError> {
    let space = cfg.env().design_space();
    let nearest = panel.designs.iter().map(|xi| nearest_seen(&space, xi, &networks.designs)).collect();
    let zero_shot = envs.zero_shot(cfg, &networks.pop.policy)?;
    let mut predictions = Vec::new();
    for (name, mut source) in surrogates(cfg, &networks.pop, &networks.critics)? {
        let mut noise = panel.noise.clone();
        let (mu, sigma) = panel.designs.iter().zip(starts).map(|(xi, states)| estimate_at(source.as_mut(), xi, states, &mut noise)).unzip();
        predictions.push(Predictions { source: name, mu, sigma });
    }
    Ok(SnapshotResult {
        designs_seen: networks.designs.len(),
        global_episode: networks.global_episode,
        nearest_seen: nearest,
        zero_shot,
        predictions,
    })
}

/// A surrogate by name ([`source_name`]).
type Surrogate<'a> = (&'static str, Box<dyn Uncertainty + 'a>);

/// Every surrogate the run has: Q_pop's deterministic μ, the extra critics' sources (Q′, the
/// ensemble), and the method's own source where it is another one (the probabilistic critic,
/// start-state variance), built as the loop builds them.
fn surrogates<'a>(cfg: &ValidConfig, pop: &'a Sac, critics: &'a PopCritics) -> Result<Vec<Surrogate<'a>>, RunError> {
    let deterministic = DeterministicQ::new(PolicyQ::new(&pop.policy.net, &pop.q1.net, pop.act_dim())?);
    let mut sources: Vec<Surrogate<'a>> = vec![(source_name(SourceKind::DeterministicQ), Box::new(deterministic))];
    for kind in [SourceKind::QPrime, SourceKind::Ensemble] {
        if let Some(source) = critics.source(kind, pop, cfg.method().passes) {
            sources.push((source_name(kind), source?));
        }
    }
    if matches!(cfg.source(), Source::ProbCritic(_) | Source::StartStateVariance) {
        sources.push((source_name(cfg.method().source), uncertainty_source(cfg, pop, critics)?));
    }
    Ok(sources)
}

/// The name of a source kind as `method.source` spells it (the probabilistic critic is a
/// `QPrime` source over Q_pop1, so the sources' own names would not tell it from Q′).
fn source_name(kind: SourceKind) -> &'static str {
    match kind {
        SourceKind::DeterministicQ => "deterministic-q",
        SourceKind::QPrime => "q-prime",
        SourceKind::Ensemble => "ensemble",
        SourceKind::ProbCritic => "prob-critic",
        SourceKind::StartStateVariance => "start-state-variance",
    }
}

/// Trains `n` panel designs, spread over the zero-shot ranking at `at`, from the run's newest
/// checkpoint as the fidelity protocol trains a design (its store keeps each finished one).
/// Training needs the replay buffers (an individual batch draws a share from the population
/// buffer), which only checkpoints hold, so the newest checkpoint must sit at `at`'s design
/// boundary: a finished run's does.
fn train_panel(
    run_dir: &Path,
    cfg: &ValidConfig,
    panel: &Panel,
    at: &SnapshotResult,
    n: usize,
    stop: &(dyn Fn() -> bool + Sync),
) -> Result<Trained, RunError> {
    crate::session::verify_body(run_dir, cfg)?;
    let base = checkpoint::read_state(run_dir, cfg)?.ok_or_else(|| RunError::corrupt(run_dir, "no checkpoint to train from"))?;
    if base.history.len() != at.designs_seen || !base.design_finished(cfg) {
        let why = format!(
            "trains from the newest checkpoint, which must sit at the last snapshot's design boundary (after design {}); it is \
             at episode {} of design {}: let the run finish",
            at.designs_seen,
            base.episode,
            base.history.len()
        );
        return Err(ConfigError::from(Invalid::because("train", n, why)).into());
    }
    let picks = spread_by_rank(&at.zero_shot.iter().map(|z| z.discounted).collect::<Vec<_>>(), n);
    let designs: Vec<(Origin, Vec<f32>)> = picks.iter().map(|&i| (Origin::Random, panel.designs[i].clone())).collect();
    let store = DesignStore::new(&run_dir.join(TRAINED_STORE).join(format!("after-design-{}", at.designs_seen)), cfg, 1);
    let measured = fidelity::measure(cfg, &base, &designs, 1, &store, &|_, _, _| {}, stop)?
        .ok_or_else(|| RunError::Interrupted { dir: run_dir.to_path_buf() })?;
    let designs =
        picks.iter().zip(measured).map(|(&panel, d)| TrainedDesign { panel, best: d.short.best, robust: d.short.robust }).collect();
    Ok(Trained { snapshot: at.designs_seen, designs })
}

/// `n` indices of `values` evenly spaced over their ranking, lowest and highest included: a
/// rank correlation over few designs says most when they span the range.
fn spread_by_rank(values: &[f32], n: usize) -> Vec<usize> {
    let mut order: Vec<usize> = (0..values.len()).collect();
    order.sort_by(|&i, &j| values[i].total_cmp(&values[j]));
    let last = values.len() - 1;
    (0..n).map(|k| order[(k * last + (n - 1) / 2) / (n - 1).max(1)]).collect()
}

/// Writes every file of the analysis into `run_dir`, each atomically.
fn write_files(
    run_dir: &Path,
    history: &[DesignRecord],
    panel: &Panel,
    snapshots: &[SnapshotResult],
    trained: Option<&Trained>,
) -> Result<Vec<PathBuf>, RunError> {
    let mut texts =
        vec![(CHOSEN_FILE, chosen_csv(history)), (PANEL_FILE, panel_csv(panel, snapshots)), (SUMMARY_FILE, summary_csv(panel, snapshots))];
    if let Some(t) = trained {
        let at = snapshots.iter().find(|s| s.designs_seen == t.snapshot).expect("trained from an analysed snapshot");
        texts.push((TRAINED_FILE, trained_csv(panel, at, t)));
    }
    texts
        .into_iter()
        .map(|(name, text)| {
            let path = run_dir.join(name);
            write_atomic(&path, text.as_bytes()).map_err(|e| RunError::io(&path, e))?;
            Ok(path)
        })
        .collect()
}

/// An optional value as a CSV cell (empty when absent).
fn cell(v: Option<impl std::fmt::Display>) -> String {
    v.map_or(String::new(), |v| v.to_string())
}

/// `design,kind,objective,mu,sigma,robust_return`: the chosen designs, numbered as in
/// `designs.csv`.
fn chosen_csv(history: &[DesignRecord]) -> String {
    let mut out = String::from("design,kind,objective,mu,sigma,robust_return\n");
    for d in history.iter().filter(|d| d.kind != DesignKind::Preset) {
        let (mu, sigma, robust) = (cell(d.mu), cell(d.sigma), cell(d.robust_return));
        writeln!(out, "{},{},{},{mu},{sigma},{robust}", d.index + 1, d.kind.as_str(), d.objective).expect("writing to a String");
    }
    out
}

/// `,xi_0,…,xi_{dim-1}`: the design columns of a header.
fn xi_header(dim: usize) -> String {
    (0..dim).map(|i| format!(",xi_{i}")).collect()
}

/// `snapshot,panel,corner,xi_…,nearest_seen,zero_shot_discounted,zero_shot_return,source,mu,sigma`:
/// one row per snapshot, panel design (numbered from 1) and surrogate.
fn panel_csv(panel: &Panel, snapshots: &[SnapshotResult]) -> String {
    let dim = panel.designs.first().map_or(0, Vec::len);
    let mut out = format!("snapshot,panel,corner{},nearest_seen,zero_shot_discounted,zero_shot_return,source,mu,sigma\n", xi_header(dim));
    for s in snapshots {
        for (i, xi) in panel.designs.iter().enumerate() {
            let xi: String = xi.iter().map(|x| format!(",{x}")).collect();
            let (z, d) = (s.zero_shot[i], s.nearest_seen[i]);
            for p in &s.predictions {
                let row = format!("{},{},{}{xi},{d},{},{}", s.designs_seen, i + 1, panel.corner[i], z.discounted, z.undiscounted);
                writeln!(out, "{row},{},{},{}", p.source, p.mu[i], p.sigma[i]).expect("writing to a String");
            }
        }
    }
    out
}

/// `snapshot,global_episode,source,group,n,rho_discounted,rho_return,mean_error,mean_abs_error,rho_error_distance`:
/// one row per snapshot, surrogate and [`Group`]; a ρ that is undefined is empty.
fn summary_csv(panel: &Panel, snapshots: &[SnapshotResult]) -> String {
    let mut out =
        String::from("snapshot,global_episode,source,group,n,rho_discounted,rho_return,mean_error,mean_abs_error,rho_error_distance\n");
    for s in snapshots {
        for p in &s.predictions {
            for g in group_stats(panel, s, p) {
                let (rho_d, rho_u, rho_e) = (cell(g.rho_discounted), cell(g.rho_undiscounted), cell(g.rho_error_distance));
                let head = format!("{},{},{},{},{}", s.designs_seen, s.global_episode, p.source, g.group.as_str(), g.n);
                writeln!(out, "{head},{rho_d},{rho_u},{},{},{rho_e}", g.mean_error, g.mean_abs_error).expect("writing to a String");
            }
        }
    }
    out
}

/// `snapshot,panel,corner,xi_…,zero_shot_discounted,zero_shot_return,best_return,robust_return`:
/// the trained panel designs with their zero-shot values at the snapshot they started from.
fn trained_csv(panel: &Panel, at: &SnapshotResult, trained: &Trained) -> String {
    let dim = panel.designs.first().map_or(0, Vec::len);
    let mut out = format!("snapshot,panel,corner{},zero_shot_discounted,zero_shot_return,best_return,robust_return\n", xi_header(dim));
    for d in &trained.designs {
        let xi: String = panel.designs[d.panel].iter().map(|x| format!(",{x}")).collect();
        let z = at.zero_shot[d.panel];
        let head = format!("{},{},{}{xi}", trained.snapshot, d.panel + 1, panel.corner[d.panel]);
        writeln!(out, "{head},{},{},{},{}", z.discounted, z.undiscounted, d.best, cell(d.robust)).expect("writing to a String");
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The trained designs span the zero-shot ranking: its lowest and highest, and ranks
    /// evenly between.
    #[test]
    fn trained_designs_are_spread_over_the_ranking() {
        let values = [5.0, 1.0, 9.0, 3.0, 7.0, 2.0, 8.0];
        // Ranked: 1 (idx 1), 2 (5), 3 (3), 5 (0), 7 (4), 8 (6), 9 (2).
        assert_eq!(spread_by_rank(&values, 3), [1, 0, 2]);
        assert_eq!(spread_by_rank(&values, 7), [1, 5, 3, 0, 4, 6, 2]);
        let picks = spread_by_rank(&(0..40).map(|i| i as f32).collect::<Vec<_>>(), 6);
        assert_eq!(picks, [0, 8, 16, 23, 31, 39]);
    }

    /// By hand: μ = (1, 2, 4, 3) against the discounted values (1, 2, 3, 4) differ in rank by
    /// (0, 0, 1, −1), so ρ = 1 − 6 · 2 / (4 · 15) = 0.8, and −0.8 against the reversed
    /// undiscounted ones; the errors (0, 0, 1, −1) have mean 0 and mean |·| 0.5, and their
    /// sizes rank against the distances as (1.5, 1.5, 3.5, 3.5) against (1, 2, 3, 4): 4 / √20.
    /// The two corners hold the errors ±1, the interior none; 2 designs have no ρ.
    #[test]
    fn group_statistics_on_a_hand_made_panel() {
        let panel = Panel {
            designs: vec![vec![1.0]; 4],
            corner: vec![false, false, true, true],
            reset_seeds: vec![0],
            noise: stream(0, PANEL_STREAM),
        };
        let zero_shot =
            [(1.0, 4.0), (2.0, 3.0), (3.0, 2.0), (4.0, 1.0)].map(|(discounted, undiscounted)| ZeroShot { discounted, undiscounted });
        let snapshot = SnapshotResult {
            designs_seen: 1,
            global_episode: 0,
            nearest_seen: vec![0.1, 0.2, 0.3, 0.4],
            zero_shot: zero_shot.to_vec(),
            predictions: Vec::new(),
        };
        let p = Predictions { source: "deterministic-q", mu: vec![1.0, 2.0, 4.0, 3.0], sigma: vec![0.0; 4] };
        let [all, corner, interior] = group_stats(&panel, &snapshot, &p)[..] else { panic!("three groups") };
        let close = |a: Option<f64>, b: f64| a.is_some_and(|a| (a - b).abs() < 1e-12);
        assert!(close(all.rho_discounted, 0.8) && close(all.rho_undiscounted, -0.8), "{all:?}");
        assert!(close(all.rho_error_distance, 4.0 / 20f64.sqrt()), "{all:?}");
        assert_eq!((all.n, all.mean_error, all.mean_abs_error), (4, 0.0, 0.5));
        assert_eq!(
            (corner.group, corner.n, corner.mean_error, corner.mean_abs_error, corner.rho_discounted),
            (Group::Corner, 2, 0.0, 1.0, None)
        );
        assert_eq!((interior.n, interior.mean_abs_error), (2, 0.0));
    }

    #[test]
    fn every_kth_snapshot_and_the_last_are_analysed() {
        assert_eq!(analysed_snapshots(&[1, 2, 3, 4, 5, 6, 7], 3), [3, 6, 7]);
        assert_eq!(analysed_snapshots(&[1, 2, 3], 1), [1, 2, 3]);
        assert_eq!(analysed_snapshots(&[2, 4], 4), [4]);
        assert!(analysed_snapshots(&[], 2).is_empty());
    }
}
