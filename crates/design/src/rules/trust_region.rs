//! The trust region (TuRBO, Eriksson et al., NeurIPS 2019): the swarm searches only a box
//! around the best design so far. The box is a fraction `side` of each dimension's range; its
//! side doubles after a design that beats the best so far and halves after two in a row that
//! do not, and it restarts at its initial side once it falls below its minimum.
//!
//! Its state is a function of the history alone ([`Region::of`]): a resumed run, which has
//! the same history, has the same box, and nothing needs checkpointing.

use super::confidence::ByObjective;
use super::{Inputs, Observed, Plan, Rule};
use crate::objective::Objective;
use crate::select::SelectError;

/// Failures in a row after which the side halves (the rule; TuRBO scales it with the
/// dimension and batch).
pub const FAILURES_TO_HALVE: usize = 2;

/// The box's side lengths, fractions of each range.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sides {
    /// After the presets, and after a restart.
    pub initial: f32,
    /// Below it the box restarts.
    pub min: f32,
    /// It never doubles beyond it.
    pub max: f32,
}

/// The rule of [`Objective::TrustRegion`].
pub struct TrustRegion {
    /// Weight λ of σ in μ − λσ.
    pub lambda: f32,
    /// The side lengths.
    pub sides: Sides,
}

/// The trust region of one decision.
#[derive(Clone, Debug, PartialEq)]
pub struct Region {
    /// Its centre: the best design so far.
    pub centre: Vec<f32>,
    /// Its side, a fraction of each range.
    pub side: f32,
}

impl Region {
    /// The region after `history`, whose first `presets` designs are the presets: centred on
    /// the best of them at `sides.initial`, then, design by design, doubled (at most to
    /// `sides.max`) by a new best and halved by [`FAILURES_TO_HALVE`] non-improving designs in a
    /// row, restarting at `sides.initial` below `sides.min`. Every chosen design counts, also
    /// ones another rule chose (the random explorations of an alternating schedule). `None`
    /// when `history` holds no preset.
    pub fn of(history: &[Observed], presets: usize, sides: Sides) -> Option<Self> {
        let best_preset = history.get(..presets)?.iter().max_by(|a, b| a.value.total_cmp(&b.value))?;
        let (mut best, mut side, mut failures) = (best_preset, sides.initial, 0);
        for design in &history[presets..] {
            if design.value > best.value {
                (best, side, failures) = (design, (2.0 * side).min(sides.max), 0);
                continue;
            }
            failures += 1;
            if failures == FAILURES_TO_HALVE {
                (side, failures) = (side / 2.0, 0);
                if side < sides.min {
                    side = sides.initial;
                }
            }
        }
        Some(Self { centre: best.xi.clone(), side })
    }

    /// The box `centre ± side/2 · range` per dimension, clipped to `bounds`.
    pub fn bounds(&self, bounds: &[(f32, f32)]) -> Vec<(f32, f32)> {
        let half = |lo: f32, hi: f32| 0.5 * self.side * (hi - lo);
        bounds.iter().zip(&self.centre).map(|(&(lo, hi), &c)| ((c - half(lo, hi)).max(lo), (c + half(lo, hi)).min(hi))).collect()
    }
}

impl Rule for TrustRegion {
    fn plan(&self, inputs: Inputs<'_>) -> Result<Option<Plan>, SelectError> {
        let history = inputs.history.len();
        let region = Region::of(inputs.history, inputs.presets, self.sides).ok_or(SelectError::NoPresets { history })?;
        let score = Objective::Lcb { lambda: self.lambda };
        Ok(Some(Plan { bounds: region.bounds(inputs.bounds), acquisition: Box::new(ByObjective(score)) }))
    }
}
