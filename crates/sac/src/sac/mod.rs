//! Twin-Q Soft Actor-Critic with target nets, exactly as rlkit's `SoftActorCritic` used by
//! Luck et al. (2019): fixed entropy temperature α, MSE critic losses, Adam, elementwise
//! gradient clamping (the reference hooks a clamp to ±1 on every Q and policy gradient),
//! Polyak-averaged targets after every update.
//!
//! With `[sac.dropout]` ([`CriticDropout`]) Q1 and Q2 become the probabilistic critic of the
//! seed (§3.2, §4.3): every pass through them carries dropout masks from [`Noise`]: U passes in
//! each Q loss, T target passes (or test mode), W passes in the policy loss (or test mode). The
//! extra population critics (Q′, ensembles) live outside `Sac` and reuse [`crate::loss`].

mod params;
mod update;

pub use params::SacParams;
pub use update::Noise;

use std::path::Path;

use coadapt_nn::{Adam, Mlp, NamedTensor, TensorMap};
use rand::Rng;
use serde::{Deserialize, Serialize};

use crate::SacError;
use crate::buffer::Batch;
use crate::critic::{Critic, q_spec};
use crate::policy::Policy;
use coadapt_params::Valid;
use update::Workspace;

/// What one update reports (means over the batch).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Losses {
    /// Q1's MSE to the soft Bellman target (`losses/q1`).
    pub q1: f32,
    /// Q2's MSE to the soft Bellman target (`losses/q2`).
    pub q2: f32,
    /// mean(α log π(ã|s) − min(Q1, Q2)(s, ã)) (`losses/policy`).
    pub policy: f32,
    /// Mean Q1(s, a) over the batch: a drifting value shows a diverging critic.
    pub q1_mean: f32,
    /// Mean log π(ã|s), the negative entropy estimate.
    pub log_pi: f32,
}

/// Twin-Q SAC: two [`Critic`]s (each a Q net, its target and its Adam), the policy and its Adam.
///
/// Field names are checkpoint prefixes: `q1.fc0.weight`, `q1_target.last_fc.bias`,
/// `policy.fc2.weight`, `adam.q1.exp_avg.fc0.weight`, `adam.policy.step`, ….
/// Q nets take `obs ++ action` (the observation already ends with ξ).
#[derive(Clone, Debug)]
pub struct Sac {
    params: SacParams,
    /// First critic Q1(s, a) with its target; the design search scores with `q1.net`.
    pub q1: Critic,
    /// Second critic Q2(s, a) with its target.
    pub q2: Critic,
    /// The tanh-Gaussian policy.
    pub policy: Policy,
    policy_adam: Adam,
    noise: Noise,
    ws: Workspace,
}

impl Sac {
    /// Fresh nets for `obs_dim` observations and `act_dim` actions, drawn from `rng` in the
    /// reference's order: q1, q2, q1_target, q2_target, policy. As in rlkit, the targets start
    /// from their own random weights, not as copies of q1 and q2.
    pub fn new(params: &Valid<SacParams>, obs_dim: usize, act_dim: usize, rng: &mut impl Rng) -> Self {
        let [q1, q2, q1_target, q2_target] =
            std::array::from_fn(|_| Mlp::new(&q_spec(params, obs_dim, act_dim), rng).with_precision(params.precision));
        let mut policy = Policy::new(obs_dim, act_dim, params.policy_hidden.clone(), params.hidden_bias_init, params.policy_last_init, rng);
        policy.net.set_precision(params.precision);
        let policy_adam = Adam::new(&policy.net, params.policy_lr);
        let ws = Workspace::new(&q1, &q2, &policy);
        let (q1, q2) = (Critic::with_target(q1, q1_target, params.q_lr), Critic::with_target(q2, q2_target, params.q_lr));
        Self { params: (**params).clone(), q1, q2, policy, policy_adam, noise: Noise::default(), ws }
    }

    /// The settings it was made with.
    pub fn params(&self) -> &SacParams {
        &self.params
    }

    /// Observation dimension (robot ++ ξ).
    pub fn obs_dim(&self) -> usize {
        self.policy.obs_dim()
    }

    /// Action dimension.
    pub fn act_dim(&self) -> usize {
        self.policy.act_dim()
    }

    /// Sets every optimiser's learning rate to `scale` × its configured one (`q_lr`,
    /// `policy_lr`): the divergence guard's smaller step after a rollback.
    pub fn set_lr_scale(&mut self, scale: f32) {
        self.q1.adam.lr = self.params.q_lr * scale;
        self.q2.adam.lr = self.params.q_lr * scale;
        self.policy_adam.lr = self.params.policy_lr * scale;
    }

    /// Updates completed since creation or the last [`Sac::copy_from`].
    pub fn updates(&self) -> u64 {
        self.policy_adam.step_count()
    }

    /// One SAC update on `batch`, with reparameterisation noise drawn from `rng` as
    /// [`Noise::fill`] does. See [`Sac::update_with_noise`].
    pub fn update(&mut self, batch: &Batch, rng: &mut impl Rng) -> Losses {
        self.update_bootstrapping(batch, rng, None)
    }

    /// [`Sac::update`] whose policy loss reads `policy_critic` alone, `mean(α log π − Q)`,
    /// instead of min(Q1, Q2): the ensemble's policy bootstraps from one member (the seed's
    /// §3.3). With a probabilistic critic its W passes take Q1's policy masks (Q2's are drawn
    /// all the same, so the random stream does not depend on the choice). The critics' own
    /// losses are unchanged. `None` is [`Sac::update`].
    pub fn update_bootstrapping(&mut self, batch: &Batch, rng: &mut impl Rng, policy_critic: Option<&Mlp>) -> Losses {
        let mut noise = std::mem::take(&mut self.noise);
        noise.fill(batch.len(), self.act_dim(), rng);
        if let Some(d) = &self.params.dropout {
            noise.q1.draw(d, &self.q1.net, batch.len(), rng);
            noise.q2.draw(d, &self.q2.net, batch.len(), rng);
        }
        let losses = self.update_inner(batch, &noise, policy_critic);
        self.noise = noise;
        losses
    }

    /// One SAC update on `batch` with the given noise (injectable, for exact comparisons).
    ///
    /// As in rlkit's `SoftActorCritic.train_from_torch` (policy step, then Q1, then Q2, then the
    /// targets), all three losses and their gradients are computed from the same pre-update
    /// networks, and only then are the optimisers stepped:
    ///
    /// - policy loss `mean(α log π(ã|s) − min(Q1, Q2)(s, ã))`, ã ~ π(·|s) reparameterised with
    ///   `noise.obs`: its gradient reaches the policy parameters only, through ã and log π and
    ///   through the pre-update Q1, Q2 (whose own parameter gradients from this loss are
    ///   discarded, as rlkit's `zero_grad` does);
    /// - Q_k loss `mean((Q_k(s, a) − y)²)` with
    ///   `y = reward_scale·r + (1 − terminal)·γ·(min(Q̄1, Q̄2)(s′, a′) − α log π(a′|s′))`,
    ///   a′ ~ π(·|s′) with `noise.next_obs`: y is a constant (detached), computed from the
    ///   pre-update policy and target nets; Q_k's gradient reaches Q_k's parameters only;
    /// - every gradient is clamped elementwise to `±grad_clamp` and stepped with its net's Adam;
    /// - then `Q̄_k ← τ Q_k + (1 − τ) Q̄_k` with the updated Q_k (or, with `hard_target_every`,
    ///   an exact copy every N updates).
    ///
    /// With a probabilistic critic, the Q_k loss is the mean of U passes with masks
    /// `noise.q_k.loss`, V̄ the mean of T target passes (`noise.q_k.target`; none: test mode),
    /// and the policy loss the mean over W passes (`noise.q_k.policy`) of the loss above.
    ///
    /// Independent work runs in pairs on two threads (`rayon::join`): policy(s′) ∥ policy(s),
    /// then everything of Q1 ∥ everything of Q2 (target and policy passes; then d/dã through it
    /// and its own loss's gradients), then the policy's backward and step ∥ the critics' steps. Results do not depend on the thread
    /// count, nor on the thread it is called from (outside a rayon pool, each `join` goes to the
    /// global pool through its injector queue).
    ///
    /// # Panics
    /// When the batch or the noise is shaped for other dimensions.
    pub fn update_with_noise(&mut self, batch: &Batch, noise: &Noise) -> Losses {
        self.update_inner(batch, noise, None)
    }

    /// Makes `self` an exact copy of `pop`'s networks (Q1, Q2, both targets, policy) and resets
    /// its optimisers (Alg. 4 lines 6–7: π_ind, Q_ind ← π_pop, Q_pop at each new design).
    ///
    /// # Panics
    /// When the two were built with other network shapes.
    pub fn copy_from(&mut self, pop: &Sac) {
        assert!(
            self.q1.net.layers().len() == pop.q1.net.layers().len() && self.policy.net.layers().len() == pop.policy.net.layers().len(),
            "Sac::copy_from: networks of other shapes"
        );
        for (mine, theirs) in [(&mut self.q1, &pop.q1), (&mut self.q2, &pop.q2)] {
            mine.net.copy_from(&theirs.net);
            mine.target.copy_from(&theirs.target);
            mine.adam.reset();
        }
        self.policy.net.copy_from(&pop.policy.net);
        self.policy_adam.reset();
    }

    /// Makes both critics copies of `net` and both target nets copies of `target` (a Q_ind
    /// that starts from an ensemble member that replaces Q_pop). The optimisers are left as
    /// they are: call it right after [`Sac::copy_from`], which resets them.
    ///
    /// # Panics
    /// When `net` or `target` has another shape than the critics.
    pub fn copy_critics_from(&mut self, net: &Mlp, target: &Mlp) {
        for critic in [&mut self.q1, &mut self.q2] {
            critic.net.copy_from(net);
            critic.target.copy_from(target);
        }
    }

    /// Every network and optimiser tensor, for checkpoints: `q1.*`, `q2.*`, `q1_target.*`,
    /// `q2_target.*`, `policy.*`, `adam.q1.*`, `adam.q2.*`, `adam.policy.*` (moments and step
    /// counts). The settings are not included: they come from the config.
    pub fn named_tensors(&self) -> Vec<NamedTensor<'_>> {
        let mut t = self.q1.named_tensors("q1");
        t.extend(self.q2.named_tensors("q2"));
        t.extend(self.policy.named_tensors("policy"));
        t.extend(self.policy_adam.named_tensors("adam.policy"));
        t
    }

    /// Loads what [`Sac::named_tensors`] wrote, all or nothing: on error `self` is unchanged.
    pub fn load_named(&mut self, tensors: &TensorMap) -> Result<(), SacError> {
        let (mut q1, mut q2, mut policy, mut policy_adam) =
            (self.q1.clone(), self.q2.clone(), self.policy.clone(), self.policy_adam.clone());
        q1.load_named("q1", tensors)?;
        q2.load_named("q2", tensors)?;
        policy.load_named("policy", tensors)?;
        policy_adam.load_named("adam.policy", tensors)?;
        (self.q1, self.q2, self.policy, self.policy_adam) = (q1, q2, policy, policy_adam);
        Ok(())
    }

    /// Saves the policy and the design it was trained for as safetensors (`policy.*` and
    /// `design`), atomically; [`Policy::load`] reads it back.
    pub fn save_policy(&self, path: &Path, xi: &[f32]) -> Result<(), SacError> {
        self.policy.save(path, xi)
    }
}
