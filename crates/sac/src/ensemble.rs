//! The Q-ensemble: N population critics, member k trained on its own 1/N share of each
//! population batch, with targets from its own target net and a′ from π_pop, as SAC does. Their
//! disagreement on a design is its σ. Its [`EnsembleRole`] says what else reads it:
//! - `replace` (the seed's §3.3, used for its Fig. 4.9; the default): the ensemble stands in for
//!   Q_pop. π_pop's policy loss reads member `policy_critic`, and at each new design Q_ind (both
//!   arms and their targets) starts as a copy of that member.
//! - `beside` (§4.4): the ensemble sits beside SAC's twin Q_pop and only gives σ; with
//!   `policy_critic = "twin-q"` nothing bootstraps from it.

use coadapt_nn::{Grads, Matrix, Mlp, NamedTensor, Tape, TensorMap};
use rand::Rng;
use serde::{Deserialize, Serialize};

use crate::buffer::Batch;
use crate::critic::{Critic, q_spec};
use crate::loss::{critic_loss, q_input, soft_targets};
use crate::policy::{Policy, PolicySample, fill_normal};
use crate::{SacError, SacParams};
use coadapt_params::{Check, Invalid, Valid, require};

/// Ensemble settings; widths, init, learning rate, clamp, γ, α and τ are SAC's.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EnsembleParams {
    /// N: members, at least 1 and at most the population batch (each needs a row of it).
    pub members: usize,
    /// What the ensemble stands for: `"replace"` (Q_pop's stand-in: π_pop and Q_ind read a
    /// member; the default) or `"beside"` (beside SAC's twin Q_pop).
    pub role: EnsembleRole,
    /// The critic π_pop's policy loss bootstraps from: one member (`{ member = k }`, default
    /// member 0; the only choice with `role = "replace"`), or SAC's own twin Q (`"twin-q"`).
    pub policy_critic: PolicyCritic,
}

/// What a Q-ensemble stands for in the population (`role = "replace"` or `"beside"`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum EnsembleRole {
    /// The seed's §3.3 (its Fig. 4.9): π_pop's loss reads member `policy_critic`, and each new
    /// design's Q_ind starts as a copy of it. SAC's twin Q_pop still trains beside it, read by
    /// nothing in the loop, so that analyses of Q_pop keep a trained critic to read.
    #[default]
    Replace,
    /// The seed's §4.4: the ensemble only gives σ; SAC's twin Q_pop is the population critic.
    Beside,
}

/// Which critic the population policy's loss reads (`policy_critic = { member = 0 }` or
/// `"twin-q"`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields)]
pub enum PolicyCritic {
    /// SAC's min(Q1, Q2), as without an ensemble.
    TwinQ,
    /// Ensemble member k (0-based).
    Member(usize),
}

impl Default for EnsembleParams {
    fn default() -> Self {
        Self { members: 3, role: EnsembleRole::Replace, policy_critic: PolicyCritic::Member(0) }
    }
}

impl Check for EnsembleParams {
    /// Checks every field.
    fn validate(&self) -> Result<(), Invalid> {
        require(self.members >= 1, "members", self.members, "at least 1")?;
        match self.policy_critic {
            PolicyCritic::Member(k) => require(k < self.members, "policy_critic.member", k, "below members (0-based)")?,
            PolicyCritic::TwinQ => require(
                self.role == EnsembleRole::Beside,
                "policy_critic",
                "twin-q",
                "a member ({ member = k }) with role = \"replace\": the ensemble stands in for SAC's twin Q",
            )?,
        }
        Ok(())
    }
}

/// Scratch of an update.
#[derive(Clone, Debug, Default)]
struct Workspace {
    noise: Matrix,
    pi_next: PolicySample,
    q_in: Matrix,
    q_in_next: Matrix,
    share_in: Matrix,
    share_next: Matrix,
    target_out: Matrix,
    tape: Tape,
    targets: Vec<f32>,
    grad_q: Matrix,
    grads: Option<Grads>,
}

/// N critics with their targets and optimisers. Checkpoint names: `ensemble.{k}.*`,
/// `ensemble.{k}_target.*`, `adam.ensemble.{k}.*`.
#[derive(Clone, Debug)]
pub struct EnsembleCritics {
    sac: SacParams,
    members: Vec<Critic>,
    role: EnsembleRole,
    policy_critic: PolicyCritic,
    ws: Workspace,
}

impl EnsembleCritics {
    /// Sets every member's learning rate to `scale` × SAC's `q_lr` (the divergence guard's
    /// smaller step).
    pub fn set_lr_scale(&mut self, scale: f32) {
        let lr = self.sac.q_lr * scale;
        self.members.iter_mut().for_each(|m| m.adam.lr = lr);
    }

    /// N fresh critics shaped as SAC's Q nets, drawn from `rng` one after another.
    pub fn new(params: &Valid<EnsembleParams>, sac: &Valid<SacParams>, obs_dim: usize, act_dim: usize, rng: &mut impl Rng) -> Self {
        let spec = q_spec(sac, obs_dim, act_dim);
        let members = (0..params.members).map(|_| Critic::new(&spec, sac.q_lr, sac.precision, rng)).collect();
        Self { sac: (**sac).clone(), members, role: params.role, policy_critic: params.policy_critic, ws: Workspace::default() }
    }

    /// The member π_pop bootstraps from (`None`: SAC's twin Q).
    pub fn policy_critic(&self) -> Option<&Mlp> {
        match self.policy_critic {
            PolicyCritic::TwinQ => None,
            PolicyCritic::Member(k) => Some(&self.members[k].net),
        }
    }

    /// The member each new design's Q_ind starts from, net and target (`role = "replace"`;
    /// `None` beside SAC's twin, whose Q_pop Q_ind copies).
    pub fn individual_critic(&self) -> Option<(&Mlp, &Mlp)> {
        match (self.role, self.policy_critic) {
            (EnsembleRole::Replace, PolicyCritic::Member(k)) => Some((&self.members[k].net, &self.members[k].target)),
            _ => None,
        }
    }

    /// The member networks.
    pub fn nets(&self) -> impl ExactSizeIterator<Item = &Mlp> {
        self.members.iter().map(|c| &c.net)
    }

    /// One update of every member: a′ ~ π_pop(·|s′) for the whole batch (noise from `rng`),
    /// then member k regresses rows `k·⌊B/N⌋ .. (k+1)·⌊B/N⌋` to
    /// `y = reward_scale·r + (1 − terminal)·γ·(Q̄_k(s′, a′) − α log π(a′|s′))` and takes a
    /// clamped Adam step, its target then following as SAC's do (Polyak τ, or a hard copy every
    /// `sac.hard_target_every` updates). Returns the members' mean loss.
    ///
    /// # Panics
    /// When the batch has fewer rows than members, or is shaped for other dimensions.
    pub fn update(&mut self, batch: &Batch, policy: &Policy, rng: &mut impl Rng) -> f32 {
        let (sac, ws) = (&self.sac, &mut self.ws);
        let follow = sac.target_update();
        let n = self.members.len();
        let share = batch.len() / n;
        assert!(share >= 1, "EnsembleCritics::update: {} rows for {n} members", batch.len());
        fill_normal(&mut ws.noise, batch.len(), policy.act_dim(), rng);
        policy.sample_no_grad(&batch.next_obs, &ws.noise, &mut ws.pi_next);
        q_input(&batch.next_obs, &ws.pi_next.actions, &mut ws.q_in_next);
        q_input(&batch.obs, &batch.actions, &mut ws.q_in);
        let mut loss = 0.0;
        for (k, member) in self.members.iter_mut().enumerate() {
            let rows = k * share..(k + 1) * share;
            copy_rows(&ws.q_in, rows.clone(), &mut ws.share_in);
            copy_rows(&ws.q_in_next, rows.clone(), &mut ws.share_next);
            member.target.predict(&ws.share_next, None, &mut ws.target_out, &mut ws.tape);
            soft_targets(
                &batch.rewards[rows.clone()],
                &batch.terminals[rows.clone()],
                &ws.target_out.data,
                &ws.pi_next.log_prob[rows],
                sac.discount,
                sac.alpha,
                sac.reward_scale,
                &mut ws.targets,
            );
            let q = member.net.forward(&ws.share_in, None, &mut ws.tape);
            loss += critic_loss(q, &ws.targets, &mut ws.grad_q);
            let grads = ws.grads.get_or_insert_with(|| Grads::zeros_like(&member.net));
            grads.zero();
            member.net.backward(&ws.tape, &ws.grad_q, grads, None);
            member.step(grads, sac.grad_clamp, follow);
        }
        loss / n as f32
    }

    /// Every network and optimiser tensor, for checkpoints.
    pub fn named_tensors(&self) -> Vec<NamedTensor<'_>> {
        self.members.iter().enumerate().flat_map(|(k, c)| c.named_tensors(&format!("ensemble.{k}"))).collect()
    }

    /// Loads what [`EnsembleCritics::named_tensors`] wrote, all or nothing.
    pub fn load_named(&mut self, tensors: &TensorMap) -> Result<(), SacError> {
        let mut members = self.members.clone();
        for (k, c) in members.iter_mut().enumerate() {
            c.load_named(&format!("ensemble.{k}"), tensors)?;
        }
        self.members = members;
        Ok(())
    }
}

/// Rows `rows` of `src` into `dst`.
fn copy_rows(src: &Matrix, rows: std::ops::Range<usize>, dst: &mut Matrix) {
    dst.resize(rows.len(), src.cols);
    dst.data.copy_from_slice(&src.data[rows.start * src.cols..rows.end * src.cols]);
}
