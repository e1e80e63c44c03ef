//! Design selection: a schedule picks the phase, the phase picks an objective, and the PSO
//! maximises that objective's rule ([`crate::rules`]) over a source's (μ, σ) and the designs
//! evaluated so far, or a uniform draw stands in for the search.

use crate::objective::{Objective, Phase, Schedule};
use crate::pso::{BoundsError, Pso, PsoParams, PsoResult, check_bounds, uniform};
use crate::rules::{Acquisition, Inputs, Observed, Plan, rule};
use crate::sources::Uncertainty;
use coadapt_nn::Matrix;
use coadapt_params::{Invalid, at_least, at_most, require};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// Which uncertainty source a method uses (the loop builds it from the population nets).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SourceKind {
    /// μ = mean over start states of Q_pop1(s, π_pop(s, ξ), ξ), σ = 0 (the baseline).
    #[default]
    DeterministicQ,
    /// μ, σ over T dropout passes of Q′ (Alg. 4), one mask shared by all rows per pass.
    QPrime,
    /// μ, σ over the members of a population Q-ensemble.
    Ensemble,
    /// μ, σ over T dropout passes of SAC's own Q_pop1 (the probabilistic critic), one mask
    /// shared by all rows per pass.
    ProbCritic,
    /// μ = mean, σ = standard deviation over the start states of Q_pop1, each state's Q
    /// averaged over A sampled policy actions (the start-state-variance heuristic).
    StartStateVariance,
}

/// How designs after the presets are chosen: a method. The default is the baseline
/// (deterministic Q_pop, explore by a random design, exploit μ, alternate 1:1).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SelectionParams {
    /// Where μ and σ come from.
    pub source: SourceKind,
    /// Objective of exploration designs (baseline: `"random"`).
    pub explore: Objective,
    /// Objective of exploitation designs (baseline: `"mean"`).
    pub exploit: Objective,
    /// Phase of each design after the presets (baseline: `"alternate"`).
    pub schedule: Schedule,
    /// Start states sampled, with replacement, from the start-state buffer for each choice
    /// (reference: 32). At least 1.
    pub start_states: usize,
    /// T: stochastic passes per estimate of a sampling source (`q-prime`, `prob-critic`; seed:
    /// 10). At least 1.
    pub passes: usize,
    /// A: policy actions sampled per start state by `start-state-variance` (seed: 50). At
    /// least 1.
    pub actions: usize,
    /// How the design search draws a sampling source's randomness (dropout masks, policy
    /// actions): `"per-search"` (common random numbers, the default) or `"per-evaluation"`.
    pub masks: Masks,
    /// The search for every objective but `random`.
    pub pso: PsoParams,
}

/// How one design decision draws the randomness of its uncertainty source (dropout masks of
/// `q-prime`/`prob-critic`, policy actions of `start-state-variance`; the deterministic and
/// ensemble sources draw none).
///
/// Chosen by measurement (see `docs/results/masks.md`): on trained Q′ checkpoints the
/// per-search draw finds designs whose objective, re-scored on fresh masks, is at least as high
/// at equal cost, and its early stop means something.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Masks {
    /// Common random numbers: one draw per design decision, shared by every candidate and every
    /// swarm iteration, so the search maximises one fixed function (a sample-average
    /// approximation of μ ± λσ).
    #[default]
    PerSearch,
    /// Fresh draws at every swarm evaluation: each iteration sees another objective, and the
    /// swarm's best is partly the luckiest draw.
    PerEvaluation,
}

impl Default for SelectionParams {
    fn default() -> Self {
        Self {
            source: SourceKind::DeterministicQ,
            explore: Objective::Random,
            exploit: Objective::Mean,
            schedule: Schedule::Alternate,
            start_states: 32,
            passes: 10,
            actions: 50,
            masks: Masks::PerSearch,
            pso: PsoParams::default(),
        }
    }
}

/// Most start states a design estimate may average over (they are batch rows, allocated up front).
pub const MAX_START_STATES: usize = 1 << 20;

impl SelectionParams {
    /// Validates every field (linfa style): the only way to get a [`Selection`].
    pub fn check(self) -> Result<Selection, Invalid> {
        for (field, objective) in [("explore", self.explore), ("exploit", self.exploit)] {
            check_objective(field, objective)?;
        }
        if let Schedule::Ratio { explore } = self.schedule {
            at_least("schedule.ratio.explore", explore, 1)?;
        }
        at_least("start_states", self.start_states, 1)?;
        at_most("start_states", self.start_states, MAX_START_STATES, "every candidate is scored on all of them in one batch")?;
        at_least("passes", self.passes, 1)?;
        at_least("actions", self.actions, 1)?;
        Ok(Selection { pso: self.pso.clone().check()?, params: self })
    }
}

/// Checks the settings of the objective in field `field` (`explore` or `exploit`).
fn check_objective(field: &str, objective: Objective) -> Result<(), Invalid> {
    if let Some(lambda) = objective.lambda() {
        let name = match objective {
            Objective::TrustRegion { .. } => format!("{field}.trust-region.lambda"),
            _ => format!("{field}.lambda"),
        };
        require(lambda.is_finite() && lambda >= 0.0, &name, lambda, "finite and >= 0")?;
    }
    if let Objective::TrustRegion { initial, min, max, .. } = objective {
        let name = |side: &str| format!("{field}.trust-region.{side}");
        require(min.is_finite() && min > 0.0 && min <= initial, name("min"), min, "in (0, initial]")?;
        require(initial.is_finite() && initial <= max, name("initial"), initial, "finite, in [min, max]")?;
        require(max.is_finite() && max <= 100.0, name("max"), max, "finite, in [initial, 100]")?;
    }
    Ok(())
}

/// Inputs a selection cannot work with.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum SelectError {
    /// The design bounds.
    #[error(transparent)]
    Bounds(#[from] BoundsError),
    /// The start-state buffer is empty.
    #[error("no start states to evaluate designs on")]
    NoStartStates,
    /// Start states too narrow to end with a design.
    #[error("start states have {state_cols} columns, fewer than the {design_dim} design values they must end with")]
    StateWidth {
        /// Columns of a start state.
        state_cols: usize,
        /// Dimensions of the design.
        design_dim: usize,
    },
    /// Every candidate scored NaN or −∞: the source has diverged.
    #[error("every candidate design scored NaN or -inf: the uncertainty source has diverged")]
    NoScore,
    /// A rule that starts from the presets was handed a history without them.
    #[error("the trust region starts from the presets, and the {history} designs evaluated so far hold none")]
    NoPresets {
        /// Designs in the history.
        history: usize,
    },
}

/// One design decision, everything the run directory logs about it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DesignChoice {
    /// The chosen design ξ.
    pub xi: Vec<f32>,
    /// The phase the schedule gave.
    pub phase: Phase,
    /// The objective it was chosen by.
    pub objective: Objective,
    /// μ at ξ on `start_states`, estimated again with fresh randomness after the search: the
    /// draws the search maximised over would overstate the objective (a winner's curse).
    pub mu: f32,
    /// σ at ξ on `start_states`, on the same fresh draws as `mu`.
    pub sigma: f32,
    /// The start states sampled for this choice: evaluate ξ on them again after training to see
    /// what training did to μ and σ, free of sampling noise.
    pub start_states: Matrix,
    /// The search that found ξ; `None` for [`Objective::Random`].
    pub search: Option<PsoResult>,
}

/// A validated [`SelectionParams`].
#[derive(Clone, Debug, PartialEq)]
pub struct Selection {
    params: SelectionParams,
    pso: Pso,
}

impl Selection {
    /// The settings it runs with.
    pub fn params(&self) -> &SelectionParams {
        &self.params
    }

    /// The phase of the design at `step` (0 = first design after the presets).
    pub fn phase(&self, step: usize) -> Phase {
        self.params.schedule.phase(step)
    }

    /// The objective used in `phase`.
    pub fn objective(&self, phase: Phase) -> Objective {
        match phase {
            Phase::Explore => self.params.explore,
            Phase::Exploit => self.params.exploit,
        }
    }

    /// Chooses the design at `step` (0 = first after the presets).
    ///
    /// - `source`: gives (μ, σ) of candidates; one `estimate` call scores the whole swarm.
    /// - `bounds`: `(lower, upper)` per design dimension.
    /// - `start_state_pool`: every start state seen (full observations ending with ξ);
    ///   `start_states` of them are drawn with replacement, as rlkit's `random_batch`.
    /// - `history`: every design evaluated so far with its return, the presets first (the
    ///   trust region and Bayesian optimisation read it; the other rules take `&[]` too).
    /// - `rng`: the only randomness (the source gets a stream forked from it).
    pub fn select_design(
        &self,
        step: usize,
        source: &mut dyn Uncertainty,
        bounds: &[(f32, f32)],
        start_state_pool: &Matrix,
        history: &[Observed],
        rng: &mut ChaCha8Rng,
    ) -> Result<DesignChoice, SelectError> {
        check_bounds(bounds)?;
        if start_state_pool.rows == 0 {
            return Err(SelectError::NoStartStates);
        }
        if start_state_pool.cols < bounds.len() {
            return Err(SelectError::StateWidth { state_cols: start_state_pool.cols, design_dim: bounds.len() });
        }
        let phase = self.phase(step);
        let objective = self.objective(phase);
        let start_states = sample_rows(start_state_pool, self.params.start_states, rng);
        let mut source_rng = ChaCha8Rng::from_rng(rng);
        // The search's common draws (masks: per-search), forked only where the objective
        // searches: a uniform draw reads none, and its μ, σ below then come from the same
        // draws of `source_rng` as before rules existed (old runs resume exactly).
        let common = if objective.searches() { ChaCha8Rng::from_rng(&mut source_rng) } else { source_rng.clone() };
        let presets = history.len().saturating_sub(step);
        let inputs = Inputs { bounds, history, presets, source: &mut *source, states: &start_states, draws: &common };
        let (xi, search) = match rule(objective).plan(inputs)? {
            None => (random_design(bounds, rng), None),
            Some(plan) => {
                let search = self.search(plan, source, &start_states, &common, &mut source_rng, rng)?;
                (search.best.clone(), Some(search))
            }
        };
        // Unbiased μ, σ of the choice: draws the search never saw (for a source that draws
        // nothing, the search's value up to rounding), on the start states the estimate after
        // training uses too.
        let (mu, sigma) = estimate_at(source, &xi, &start_states, &mut source_rng);
        Ok(DesignChoice { xi, phase, objective, mu, sigma, start_states, search })
    }

    /// PSO over the plan's acquisition of `source.estimate(·)` in the plan's box. With
    /// [`Masks::PerSearch`] every evaluation replays `common` (the same masks for every
    /// candidate and iteration); with [`Masks::PerEvaluation`] each evaluation draws on from
    /// `source_rng`.
    fn search(
        &self,
        plan: Plan,
        source: &mut dyn Uncertainty,
        states: &Matrix,
        common: &ChaCha8Rng,
        source_rng: &mut ChaCha8Rng,
        rng: &mut ChaCha8Rng,
    ) -> Result<PsoResult, SelectError> {
        let (mut mu, mut sigma) = (Vec::new(), Vec::new());
        let masks = self.params.masks;
        let acquisition: &dyn Acquisition = plan.acquisition.as_ref();
        let mut score_swarm = |particles: &Matrix, scores: &mut Vec<f32>| {
            if acquisition.reads_source() {
                let draws = match masks {
                    Masks::PerSearch => &mut common.clone(),
                    Masks::PerEvaluation => &mut *source_rng,
                };
                source.estimate(particles, states, draws, &mut mu, &mut sigma);
            } else {
                // Unread by the acquisition: zeros, without running the source.
                for values in [&mut mu, &mut sigma] {
                    values.clear();
                    values.resize(particles.rows, 0.0);
                }
            }
            acquisition.scores(particles, &mu, &sigma, scores);
        };
        let search = self.pso.maximize(&plan.bounds, &mut score_swarm, rng)?;
        if search.best_score == f32::NEG_INFINITY {
            return Err(SelectError::NoScore);
        }
        Ok(search)
    }
}

/// A design drawn uniformly in `bounds`, one coordinate at a time.
pub fn random_design(bounds: &[(f32, f32)], rng: &mut impl Rng) -> Vec<f32> {
    bounds.iter().map(|&(lo, hi)| uniform(lo, hi, rng)).collect()
}

/// μ and σ of the single design `xi` on `states`.
pub fn estimate_at(source: &mut dyn Uncertainty, xi: &[f32], states: &Matrix, rng: &mut ChaCha8Rng) -> (f32, f32) {
    let design = Matrix::from_vec(1, xi.len(), xi.to_vec());
    let (mut mu, mut sigma) = (Vec::with_capacity(1), Vec::with_capacity(1));
    source.estimate(&design, states, rng, &mut mu, &mut sigma);
    (mu[0], sigma[0])
}

/// `n` rows of `pool` drawn uniformly with replacement.
///
/// # Panics
/// If `pool` has no rows.
pub fn sample_rows(pool: &Matrix, n: usize, rng: &mut impl Rng) -> Matrix {
    let mut out = Matrix::zeros(n, pool.cols);
    for i in 0..n {
        out.row_mut(i).copy_from_slice(pool.row(rng.random_range(0..pool.rows)));
    }
    out
}
