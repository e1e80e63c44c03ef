//! The divergence guard: after each episode's updates, a non-finite or exploding critic loss
//! or Q value rolls the run back to its last checkpoint with smaller learning rates, and stops
//! it with a clear error after `max_rollbacks` rollbacks (the seed reports Q-loss blow-ups with
//! dropout critics). A reproduction reports divergence instead of repairing it:
//! `guard.action = "log"` records it and trains on, `"stop"` ends the run at the first one.

use crate::losses::{EpisodeLosses, MetricKind};
use coadapt_params::{Check, Invalid, require};
use serde::{Deserialize, Serialize};

/// When an episode's updates count as diverged and what to do about it (`[guard]`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GuardParams {
    /// A critic loss (individual or population Q1/Q2, Q′, ensemble; mean over the episode's
    /// updates) above this is a divergence, as is any non-finite loss. Healthy losses here stay
    /// below ~10. > 0.
    pub max_critic_loss: f32,
    /// |mean Q1(s, a)| over the episode's batches above this is a divergence (returns here are
    /// at most a few hundred). > 0.
    pub max_abs_q: f32,
    /// Every learning rate is multiplied by this at each rollback, in (0, 1].
    pub lr_factor: f32,
    /// Rollbacks allowed in a run; the next divergence stops it with an error.
    pub max_rollbacks: u32,
    /// What a divergence does: "rollback" (the default), "log" or "stop".
    pub action: GuardAction,
}

/// The guard's answer to a divergence (`guard.action`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum GuardAction {
    /// Back to the last checkpoint with every learning rate × `lr_factor`; an error after
    /// `max_rollbacks`.
    #[default]
    Rollback,
    /// Record the divergence (`guard/diverged_value`, `guard/diverged_at`) and train on, so that
    /// the losses show the blow-up as it happened (the seed's Fig. 4.6; its probabilistic-critic
    /// sweeps ran this way).
    Log,
    /// End the run with an error naming the diverged value.
    Stop,
}

impl Default for GuardParams {
    fn default() -> Self {
        Self { max_critic_loss: 1e4, max_abs_q: 1e5, lr_factor: 0.5, max_rollbacks: 3, action: GuardAction::Rollback }
    }
}

/// What the guard has done so far in a run (kept in checkpoints, so a resume continues with
/// the reduced learning rates).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct GuardState {
    /// Factor on every configured learning rate (1 until the first rollback).
    pub lr_scale: f32,
    /// Rollbacks done.
    pub rollbacks: u32,
}

impl Default for GuardState {
    fn default() -> Self {
        Self { lr_scale: 1.0, rollbacks: 0 }
    }
}

/// A diverged value: which one (its metrics name) and what it was.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Divergence {
    /// The metric, e.g. `losses/pop_q1`.
    pub what: &'static str,
    /// Its value (possibly NaN or ±inf).
    pub value: f32,
}

/// The first diverged value of an episode's losses, if any: a critic loss over
/// `max_critic_loss`, a non-finite policy loss, or a |mean Q1(s, a)| over `max_abs_q`
/// (checked in that order).
pub fn check(params: &GuardParams, l: &EpisodeLosses) -> Option<Divergence> {
    let metrics = l.metrics();
    let limits =
        [(MetricKind::CriticLoss, params.max_critic_loss), (MetricKind::PolicyLoss, f32::INFINITY), (MetricKind::QMean, params.max_abs_q)];
    limits.into_iter().find_map(|(kind, limit)| {
        metrics
            .iter()
            .filter(|m| m.kind == kind)
            .find(|m| !m.value.is_finite() || m.value.abs() > limit)
            .map(|m| Divergence { what: m.name, value: m.value })
    })
}

impl Check for GuardParams {
    /// Checks every field; the error names it.
    fn validate(&self) -> Result<(), Invalid> {
        let positive = |v: f32| v.is_finite() && v > 0.0;
        require(positive(self.max_critic_loss), "max_critic_loss", self.max_critic_loss, "finite and > 0")?;
        require(positive(self.max_abs_q), "max_abs_q", self.max_abs_q, "finite and > 0")?;
        require(self.lr_factor > 0.0 && self.lr_factor <= 1.0, "lr_factor", self.lr_factor, "in (0, 1]")
    }
}
