//! Particle swarm **maximisation** with a bulk objective: the whole swarm is scored in one call,
//! so a design search can run one batched network forward per iteration.
//!
//! Semantics are those of pyswarms' `GlobalBestPSO` as the reference calls it (star topology,
//! no velocity clamp): positions start uniform in the bounds, velocities uniform in `[0, 1)`;
//! each iteration scores the swarm, updates personal and global bests, then moves every particle
//! with `v ← w·v + c1·r1·(p_best − x) + c2·r2·(g_best − x)`, `r1, r2 ~ U[0, 1)` per coordinate,
//! and clips `x + v` to the bounds (the rule; the velocity is kept unclipped, as in
//! pyswarms). `iterations` counts swarm evaluations, so the reference's 250 iterations are
//! 250 × 700 scores.
//!
//! # Why not argmin's `ParticleSwarm`
//! argmin 0.11's PSO was checked first, as the issue asks, and measured on this machine
//! (2-core Xeon, 700 particles × 250 iterations, 6-D sphere, release, best of 20): its swarm
//! bookkeeping costs 41 ms per search against 4.7 ms here (it allocates a `Vec` per particle and
//! per vector operation). Both are noise next to the seconds of network work, and both found
//! the sphere's optimum, so the decision rests on exactness against the reference instead:
//! - its velocities start uniform in ±(upper − lower), not pyswarms' `[0, 1)`, and the
//!   initial population can only be replaced by evaluating it outside the solver;
//! - it has no stall stop: the early stop below needs a wrapping `Solver`;
//! - its cost takes `&self`, so the scratch buffers of a batched forward need a `RefCell`;
//! - it minimises, and its best-so-far history needs an observer.
//!
//! The tests in `tests/pso.rs` pin the update rule, the velocity start and the early stop.

use coadapt_nn::Matrix;
use coadapt_params::{Invalid, at_least, at_most, require};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// Settings of the swarm, unchecked; [`PsoParams::check`] turns them into a [`Pso`].
/// The default is the reference: 700 particles, 250 iterations, c1 0.5, c2 0.3, w 0.9.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PsoParams {
    /// Particles in the swarm, each one candidate design (reference: 700). At least 1.
    pub particles: usize,
    /// Evaluations of the whole swarm, the initial one included (reference: 250). At least 1.
    pub iterations: usize,
    /// Cognitive weight c1: pull toward each particle's own best (reference: 0.5). Finite, ≥ 0.
    pub c1: f32,
    /// Social weight c2: pull toward the swarm's best (reference: 0.3). Finite, ≥ 0.
    pub c2: f32,
    /// Inertia weight w on the previous velocity (reference: 0.9). Finite, ≥ 0.
    pub w: f32,
    /// Optional early stop; absent (the reference) spends the full budget.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub early_stop: Option<EarlyStop>,
}

/// Stop the search when the best score has not gained for a while.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EarlyStop {
    /// Stop after this many consecutive iterations without a gain in the best score. At least 1.
    pub patience: usize,
    /// A gain counts only above `rel_tol · (1 + |best|)` (pyswarms' `ftol`); 0 counts any gain.
    /// Finite, ≥ 0.
    #[serde(default)]
    pub rel_tol: f32,
}

/// Most particles a swarm may have: the whole swarm is scored in one batch, so a typo such as
/// `particles = 7000000000` would otherwise abort on allocation instead of failing the check.
pub const MAX_PARTICLES: usize = 1 << 20;

impl Default for PsoParams {
    fn default() -> Self {
        Self { particles: 700, iterations: 250, c1: 0.5, c2: 0.3, w: 0.9, early_stop: None }
    }
}

/// Search bounds that cannot be searched.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum BoundsError {
    /// No dimension at all.
    #[error("bounds: empty, need at least one dimension")]
    Empty,
    /// A bound is not finite, or lower > upper.
    #[error("bounds[{index}] = ({lower}, {upper}): need finite lower <= upper")]
    Invalid {
        /// The dimension.
        index: usize,
        /// Its lower bound.
        lower: f32,
        /// Its upper bound.
        upper: f32,
    },
}

impl PsoParams {
    /// Validates every field (linfa style): the only way to get a [`Pso`]. The fields are
    /// named `pso.…`, as in a method's config section.
    pub fn check(self) -> Result<Pso, Invalid> {
        at_least("pso.particles", self.particles, 1)?;
        at_most("pso.particles", self.particles, MAX_PARTICLES, "the swarm is one batch of every network pass")?;
        at_least("pso.iterations", self.iterations, 1)?;
        for (field, value) in [("pso.c1", self.c1), ("pso.c2", self.c2), ("pso.w", self.w)] {
            require(value.is_finite() && value >= 0.0, field, value, "finite and >= 0")?;
        }
        if let Some(stop) = self.early_stop {
            at_least("pso.early_stop.patience", stop.patience, 1)?;
            let tol = stop.rel_tol;
            require(tol.is_finite() && tol >= 0.0, "pso.early_stop.rel_tol", tol, "finite and >= 0")?;
        }
        Ok(Pso { params: self })
    }
}

/// Checks that every `(lower, upper)` is finite and ordered.
pub fn check_bounds(bounds: &[(f32, f32)]) -> Result<(), BoundsError> {
    if bounds.is_empty() {
        return Err(BoundsError::Empty);
    }
    match bounds.iter().position(|&(lo, hi)| !(lo.is_finite() && hi.is_finite() && lo <= hi)) {
        Some(index) => Err(BoundsError::Invalid { index, lower: bounds[index].0, upper: bounds[index].1 }),
        None => Ok(()),
    }
}

/// What a search found.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PsoResult {
    /// Best position seen, inside the bounds.
    pub best: Vec<f32>,
    /// Its score; −∞ when no score beat −∞ (NaN scores never win).
    pub best_score: f32,
    /// Swarm evaluations done: `iterations`, or fewer after an early stop.
    pub iterations: usize,
    /// Best score after each evaluation (one entry per iteration, non-decreasing).
    pub history: Vec<f32>,
}

/// A validated particle swarm optimiser; see the module docs for its update rule.
#[derive(Clone, Debug, PartialEq)]
pub struct Pso {
    params: PsoParams,
}

impl Pso {
    /// The settings it runs with.
    pub fn params(&self) -> &PsoParams {
        &self.params
    }

    /// Maximises `objective` inside `bounds`.
    ///
    /// - `bounds`: `(lower, upper)` per dimension.
    /// - `objective(particles, scores)`: `particles` is `particles × dim`; write one score per row
    ///   into `scores` (it arrives empty).
    /// - `rng`: the only randomness; the same state gives the same result.
    ///
    /// # Panics
    /// If `objective` writes other than one score per particle (a programmer error).
    pub fn maximize(
        &self,
        bounds: &[(f32, f32)],
        objective: &mut dyn FnMut(&Matrix, &mut Vec<f32>),
        rng: &mut ChaCha8Rng,
    ) -> Result<PsoResult, BoundsError> {
        check_bounds(bounds)?;
        let p = &self.params;
        let mut swarm = Swarm::new(p.particles, bounds, rng);
        let mut best = Best { score: f32::NEG_INFINITY, position: swarm.position.row(0).to_vec() };
        let mut scores = Vec::with_capacity(p.particles);
        let mut history = Vec::with_capacity(p.iterations);
        let mut stalled = 0;
        for iteration in 0..p.iterations {
            if iteration > 0 {
                swarm.step(p, &best.position, bounds, rng);
            }
            scores.clear();
            objective(&swarm.position, &mut scores);
            assert_eq!(scores.len(), p.particles, "objective must write one score per particle");
            let before = best.score;
            swarm.record(&scores, &mut best);
            history.push(best.score);
            if let Some(stop) = p.early_stop {
                stalled = if gained(before, best.score, stop.rel_tol) { 0 } else { stalled + 1 };
                if stalled >= stop.patience {
                    break;
                }
            }
        }
        Ok(PsoResult { best: best.position, best_score: best.score, iterations: history.len(), history })
    }
}

/// Whether `after` beats `before` by more than the relative tolerance (pyswarms' `ftol` rule).
fn gained(before: f32, after: f32, rel_tol: f32) -> bool {
    if before == f32::NEG_INFINITY {
        return after > before;
    }
    after - before > rel_tol * (1.0 + before.abs())
}

/// The swarm's best so far.
struct Best {
    score: f32,
    position: Vec<f32>,
}

/// Positions, velocities and personal bests, one row per particle (flat, to keep the moves cheap).
struct Swarm {
    position: Matrix,
    velocity: Vec<f32>,
    own_best: Vec<f32>,
    own_best_score: Vec<f32>,
}

impl Swarm {
    /// Positions uniform in the bounds; velocities uniform in `[0, 1)` (pyswarms, no clamp).
    fn new(particles: usize, bounds: &[(f32, f32)], rng: &mut ChaCha8Rng) -> Self {
        let dim = bounds.len();
        let mut position = Matrix::zeros(particles, dim);
        for row in position.data.chunks_exact_mut(dim) {
            for (x, &(lo, hi)) in row.iter_mut().zip(bounds) {
                *x = uniform(lo, hi, rng);
            }
        }
        let velocity = (0..particles * dim).map(|_| rng.random::<f32>()).collect();
        let own_best = position.data.clone();
        Self { position, velocity, own_best, own_best_score: vec![f32::NEG_INFINITY; particles] }
    }

    /// One velocity and position update of every particle, positions clipped to the bounds.
    fn step(&mut self, p: &PsoParams, global: &[f32], bounds: &[(f32, f32)], rng: &mut ChaCha8Rng) {
        let dim = bounds.len();
        let rows = self.position.data.chunks_exact_mut(dim);
        let velocities = self.velocity.chunks_exact_mut(dim);
        for ((x, v), own) in rows.zip(velocities).zip(self.own_best.chunks_exact(dim)) {
            for j in 0..dim {
                let (r1, r2): (f32, f32) = (rng.random(), rng.random());
                v[j] = p.w * v[j] + p.c1 * r1 * (own[j] - x[j]) + p.c2 * r2 * (global[j] - x[j]);
                x[j] = (x[j] + v[j]).clamp(bounds[j].0, bounds[j].1);
            }
        }
    }

    /// Updates personal bests and the global best from this evaluation's `scores`.
    /// A strict `>` keeps the earliest (and, within one evaluation, the lowest-index) maximum.
    fn record(&mut self, scores: &[f32], best: &mut Best) {
        let dim = self.position.cols;
        for (i, &score) in scores.iter().enumerate() {
            if score > self.own_best_score[i] {
                self.own_best_score[i] = score;
                self.own_best[i * dim..(i + 1) * dim].copy_from_slice(self.position.row(i));
                if score > best.score {
                    best.score = score;
                    best.position.copy_from_slice(self.position.row(i));
                }
            }
        }
    }
}

/// A draw from `U[lo, hi]` (exactly `lo` when the interval is empty, never a panic); the `min`
/// guards against f32 rounding past `hi`.
pub(crate) fn uniform(lo: f32, hi: f32, rng: &mut impl Rng) -> f32 {
    (lo + (hi - lo) * rng.random::<f32>()).min(hi)
}
