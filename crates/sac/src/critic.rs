//! A critic with its target net and Adam, and how a target follows its critic: the building
//! blocks of SAC's twin Q, Q′ and the ensemble.

use coadapt_nn::{Adam, Grads, Mlp, MlpSpec, NamedTensor, Precision, TensorMap};
use rand::Rng;
use serde::{Deserialize, Serialize};

use crate::{SacError, SacParams};
use coadapt_params::{Check, Invalid, require};

/// How a target net follows its critic.
///
/// In TOML: `target_update = { soft = { tau = 0.005 } }` or `{ hard = { every = 400 } }`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields)]
pub enum TargetUpdate {
    /// Polyak averaging after every update: `θ̄ ← τ θ + (1 − τ) θ̄`.
    Soft {
        /// τ, in (0, 1].
        tau: f32,
    },
    /// An exact copy every `every` updates.
    Hard {
        /// Updates between copies, at least 1.
        every: u64,
    },
}

impl TargetUpdate {
    /// Moves `target` toward `net` after update number `step` (1-based).
    pub(crate) fn apply(&self, net: &Mlp, target: &mut Mlp, step: u64) {
        match *self {
            Self::Soft { tau } => target.soft_update_from(net, tau),
            Self::Hard { every } if step.is_multiple_of(every) => target.copy_from(net),
            Self::Hard { .. } => {}
        }
    }
}

impl Check for TargetUpdate {
    fn validate(&self) -> Result<(), Invalid> {
        match *self {
            Self::Soft { tau } => require(tau > 0.0 && tau <= 1.0, "target_update.soft.tau", tau, "in (0, 1]"),
            Self::Hard { every } => require(every >= 1, "target_update.hard.every", every, "at least 1"),
        }
    }
}

/// The shape and init of SAC's Q nets (`obs ++ action → 1`), which the extra critics share.
pub(crate) fn q_spec(sac: &SacParams, obs_dim: usize, act_dim: usize) -> MlpSpec {
    MlpSpec {
        input: obs_dim + act_dim,
        hidden: sac.q_hidden.clone(),
        output: 1,
        hidden_bias: sac.hidden_bias_init,
        last_init: sac.q_last_init,
    }
}

/// A Q network with its target net and its optimiser: each of SAC's twin critics, Q′, and
/// every ensemble member. Checkpoint names: `{name}.*`, `{name}_target.*`, `adam.{name}.*`.
#[derive(Clone, Debug, PartialEq)]
pub struct Critic {
    /// The critic Q(s, a).
    pub net: Mlp,
    /// Its target net Q̄, which follows it ([`TargetUpdate`]).
    pub target: Mlp,
    /// Its Adam.
    pub adam: Adam,
}

impl Critic {
    /// A fresh critic of `spec` whose target starts as an exact copy of it.
    pub(crate) fn new(spec: &MlpSpec, lr: f32, precision: Precision, rng: &mut impl Rng) -> Self {
        let net = Mlp::new(spec, rng).with_precision(precision);
        let adam = Adam::new(&net, lr);
        Self { target: net.clone(), net, adam }
    }

    /// A critic of `net` and its own `target` (SAC draws its targets at random, as rlkit does).
    pub(crate) fn with_target(net: Mlp, target: Mlp, lr: f32) -> Self {
        let adam = Adam::new(&net, lr);
        Self { net, target, adam }
    }

    /// Clamps `grads` elementwise to `±clamp`, takes one Adam step, then moves the target
    /// (`follow`).
    pub(crate) fn step(&mut self, grads: &mut Grads, clamp: f32, follow: TargetUpdate) {
        grads.clamp(clamp);
        self.adam.step(&mut self.net, grads);
        follow.apply(&self.net, &mut self.target, self.adam.step_count());
    }

    /// `"{name}.*"`, `"{name}_target.*"` and `"adam.{name}.*"`.
    pub(crate) fn named_tensors(&self, name: &str) -> Vec<NamedTensor<'_>> {
        let mut t = self.net.named_tensors(name);
        t.extend(self.target.named_tensors(&format!("{name}_target")));
        t.extend(self.adam.named_tensors(&format!("adam.{name}")));
        t
    }

    /// Loads what [`Critic::named_tensors`] wrote, all or nothing.
    pub(crate) fn load_named(&mut self, name: &str, tensors: &TensorMap) -> Result<(), SacError> {
        let mut loaded = self.clone();
        loaded.net.load_named(name, tensors)?;
        loaded.target.load_named(&format!("{name}_target"), tensors)?;
        loaded.adam.load_named(&format!("adam.{name}"), tensors)?;
        *self = loaded;
        Ok(())
    }
}
