//! The Q-ensemble: N population critics, member k trained on its own data from each population
//! batch, with targets from its own target net and a′ from π_pop, as SAC does. Their
//! disagreement on a design is its σ. Its [`EnsembleRole`] says what else reads it:
//! - `replace` (the seed's §3.3, used for its Fig. 4.9; the default): the ensemble stands in for
//!   Q_pop. π_pop's policy loss reads member `policy_critic`, and at each new design Q_ind (both
//!   arms and their targets) starts as a copy of that member.
//! - `beside` (§4.4): the ensemble sits beside SAC's twin Q_pop and only gives σ; with
//!   `policy_critic = "twin-q"` nothing bootstraps from it.
//!
//! With `prior_scale` β > 0 it is an ensemble with randomised prior functions (Osband,
//! Aslanides, Cassirer, NeurIPS 2018): member k is Q_k = f_k + β·p_k, where p_k is a random net
//! drawn once and never trained. Where data pins the members down they agree; away from it each
//! keeps its own prior, so their spread is an uncertainty that data removes, unlike a dropout
//! rate's (Osband 2016). Each member then trains on its own bootstrap mask of every batch
//! (`data = { bootstrap = { p } }`), not on a disjoint share.
use coadapt_nn::{Grads, Matrix, Mlp, MlpSpec, NamedTensor, Tape, TensorMap};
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
    /// β: the weight of each member's fixed random prior net, Q_k = f_k + β·p_k (finite,
    /// 0 to 1000; default 0: no prior, the seed's ensemble). β > 0 needs `role = "beside"` with
    /// `policy_critic = "twin-q"`: nothing bootstraps from a member with a prior.
    pub prior_scale: f32,
    /// Which rows of each population batch member k trains on: `"shares"` (the default, the
    /// seed's: rows k·⌊B/N⌋ .. (k+1)·⌊B/N⌋) or `{ bootstrap = { p = 0.5 } }` (each row with
    /// probability p, drawn per member and batch: Osband et al.'s double-or-nothing bootstrap
    /// at p = 0.5).
    pub data: MemberData,
}

/// The rows of a population batch an ensemble member trains on (`data = "shares"` or
/// `data = { bootstrap = { p = 0.5 } }`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields)]
pub enum MemberData {
    /// Member k gets the k-th of N disjoint, equal, contiguous shares (the seed's §3.3).
    #[default]
    Shares,
    /// Member k gets each row with probability `p`, its own mask per batch.
    Bootstrap {
        /// The probability of a row, in (0, 1].
        p: f32,
    },
}

/// Largest prior scale β accepted: far above any Q scale of these bodies.
const MAX_PRIOR_SCALE: f32 = 1000.0;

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
        Self { members: 3, role: EnsembleRole::Replace, policy_critic: PolicyCritic::Member(0), prior_scale: 0.0, data: MemberData::Shares }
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
        let beta = self.prior_scale;
        require(beta.is_finite() && (0.0..=MAX_PRIOR_SCALE).contains(&beta), "prior_scale", beta, "finite, 0 to 1000")?;
        if beta > 0.0 {
            require(
                self.role == EnsembleRole::Beside && self.policy_critic == PolicyCritic::TwinQ,
                "prior_scale",
                beta,
                "0 unless role = \"beside\" and policy_critic = \"twin-q\" (nothing may bootstrap from a member with a prior)",
            )?;
        }
        if let MemberData::Bootstrap { p } = self.data {
            require(p > 0.0 && p <= 1.0, "data.bootstrap.p", p, "in (0, 1]")?;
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
    rows: Vec<usize>,
    share_in: Matrix,
    share_next: Matrix,
    share_rewards: Vec<f32>,
    share_terminals: Vec<f32>,
    share_log_prob: Vec<f32>,
    target_out: Matrix,
    prior_out: Matrix,
    tape: Tape,
    targets: Vec<f32>,
    grad_q: Matrix,
    grads: Option<Grads>,
}

/// N critics with their targets and optimisers, and their fixed priors where β > 0.
/// Checkpoint names: `ensemble.{k}.*`, `ensemble.{k}_target.*`, `adam.ensemble.{k}.*`,
/// `ensemble.{k}_prior.*`.
#[derive(Clone, Debug)]
pub struct EnsembleCritics {
    sac: SacParams,
    members: Vec<Critic>,
    /// p_k, one per member where β > 0, else none.
    priors: Vec<Mlp>,
    prior_scale: f32,
    data: MemberData,
    role: EnsembleRole,
    policy_critic: PolicyCritic,
    ws: Workspace,
}

/// One member as a value function: its trained net f_k and, where it has one, its prior p_k
/// with weight β (Q_k = f_k + β·p_k).
#[derive(Clone, Copy, Debug)]
pub struct EnsembleMember<'a> {
    /// The trained net f_k.
    pub net: &'a Mlp,
    /// The fixed prior p_k and β.
    pub prior: Option<(&'a Mlp, f32)>,
}

impl EnsembleCritics {
    /// Sets every member's learning rate to `scale` × SAC's `q_lr` (the divergence guard's
    /// smaller step).
    pub fn set_lr_scale(&mut self, scale: f32) {
        let lr = self.sac.q_lr * scale;
        self.members.iter_mut().for_each(|m| m.adam.lr = lr);
    }

    /// N fresh critics shaped as SAC's Q nets, drawn from `rng` one after another, then (where
    /// β > 0) their N priors.
    ///
    /// A prior is a Q-shaped net whose last layer is drawn as its hidden ones are (uniform in
    /// ±1/√fan-in), not at SAC's tiny `q_last_init`: its output must vary over inputs by O(1) so
    /// that β sets its scale.
    pub fn new(params: &Valid<EnsembleParams>, sac: &Valid<SacParams>, obs_dim: usize, act_dim: usize, rng: &mut impl Rng) -> Self {
        let spec = q_spec(sac, obs_dim, act_dim);
        let members = (0..params.members).map(|_| Critic::new(&spec, sac.q_lr, sac.precision, rng)).collect();
        let last_width = *spec.hidden.last().unwrap_or(&spec.input);
        let prior_spec = MlpSpec { last_init: 1.0 / (last_width as f32).sqrt(), ..spec };
        let priors = if params.prior_scale > 0.0 {
            (0..params.members).map(|_| Mlp::new(&prior_spec, rng).with_precision(sac.precision)).collect()
        } else {
            Vec::new()
        };
        Self {
            sac: (**sac).clone(),
            members,
            priors,
            prior_scale: params.prior_scale,
            data: params.data,
            role: params.role,
            policy_critic: params.policy_critic,
            ws: Workspace::default(),
        }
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

    /// The members as value functions (each with its prior, where it has one).
    pub fn members(&self) -> impl ExactSizeIterator<Item = EnsembleMember<'_>> {
        let beta = self.prior_scale;
        self.members.iter().enumerate().map(move |(k, c)| EnsembleMember { net: &c.net, prior: self.priors.get(k).map(|p| (p, beta)) })
    }

    /// One update of every member: a′ ~ π_pop(·|s′) for the whole batch (noise from `rng`),
    /// then member k regresses its rows ([`MemberData`]: its share, or its bootstrap mask drawn
    /// from `rng`) to `y = reward_scale·r + (1 − terminal)·γ·(Q̄_k(s′, a′) − α log π(a′|s′))`
    /// and takes a clamped Adam step, its target then following as SAC's do (Polyak τ, or a
    /// hard copy every `sac.hard_target_every` updates). With a prior, Q̄_k = f̄_k + β·p_k and
    /// f_k regresses to y − β·p_k(s, a), so that f_k + β·p_k fits y. Returns the members' mean
    /// loss.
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
            member_rows(self.data, k, share, batch.len(), rng, &mut ws.rows);
            if ws.rows.is_empty() {
                continue; // a bootstrap mask that drew no row: nothing to fit this time
            }
            gather_rows(&ws.q_in, &ws.rows, &mut ws.share_in);
            gather_rows(&ws.q_in_next, &ws.rows, &mut ws.share_next);
            gather(&batch.rewards, &ws.rows, &mut ws.share_rewards);
            gather(&batch.terminals, &ws.rows, &mut ws.share_terminals);
            gather(&ws.pi_next.log_prob, &ws.rows, &mut ws.share_log_prob);
            member.target.predict(&ws.share_next, None, &mut ws.target_out, &mut ws.tape);
            let prior = self.priors.get(k).map(|p| (p, self.prior_scale));
            if let Some((p, beta)) = prior {
                add_scaled_output(p, beta, &ws.share_next, &mut ws.prior_out, &mut ws.tape, &mut ws.target_out.data);
            }
            soft_targets(
                &ws.share_rewards,
                &ws.share_terminals,
                &ws.target_out.data,
                &ws.share_log_prob,
                sac.discount,
                sac.alpha,
                sac.reward_scale,
                &mut ws.targets,
            );
            if let Some((p, beta)) = prior {
                add_scaled_output(p, -beta, &ws.share_in, &mut ws.prior_out, &mut ws.tape, &mut ws.targets);
            }
            let q = member.net.forward(&ws.share_in, None, &mut ws.tape);
            loss += critic_loss(q, &ws.targets, &mut ws.grad_q);
            let grads = ws.grads.get_or_insert_with(|| Grads::zeros_like(&member.net));
            grads.zero();
            member.net.backward(&ws.tape, &ws.grad_q, grads, None);
            member.step(grads, sac.grad_clamp, follow);
        }
        loss / n as f32
    }

    /// Every network and optimiser tensor, for checkpoints (the priors too: they are drawn
    /// once, and a resumed run must keep them).
    pub fn named_tensors(&self) -> Vec<NamedTensor<'_>> {
        let members = self.members.iter().enumerate().flat_map(|(k, c)| c.named_tensors(&format!("ensemble.{k}")));
        let priors = self.priors.iter().enumerate().flat_map(|(k, p)| p.named_tensors(&format!("ensemble.{k}_prior")));
        members.chain(priors).collect()
    }

    /// Loads what [`EnsembleCritics::named_tensors`] wrote, all or nothing.
    pub fn load_named(&mut self, tensors: &TensorMap) -> Result<(), SacError> {
        let (mut members, mut priors) = (self.members.clone(), self.priors.clone());
        for (k, c) in members.iter_mut().enumerate() {
            c.load_named(&format!("ensemble.{k}"), tensors)?;
        }
        for (k, p) in priors.iter_mut().enumerate() {
            p.load_named(&format!("ensemble.{k}_prior"), tensors)?;
        }
        (self.members, self.priors) = (members, priors);
        Ok(())
    }
}

/// The batch rows member `k` trains on: its share `k·share .. (k+1)·share`, or each of the
/// `rows` with probability p (one uniform draw per row from `rng`).
fn member_rows(data: MemberData, k: usize, share: usize, rows: usize, rng: &mut impl Rng, out: &mut Vec<usize>) {
    out.clear();
    match data {
        MemberData::Shares => out.extend(k * share..(k + 1) * share),
        MemberData::Bootstrap { p } => out.extend((0..rows).filter(|_| rng.random::<f32>() < p)),
    }
}

/// Rows `rows` of `src`, in that order, into `dst`.
fn gather_rows(src: &Matrix, rows: &[usize], dst: &mut Matrix) {
    dst.resize(rows.len(), src.cols);
    for (out, &r) in dst.data.chunks_exact_mut(src.cols).zip(rows) {
        out.copy_from_slice(src.row(r));
    }
}

/// Elements `rows` of `src`, in that order, into `dst`.
fn gather(src: &[f32], rows: &[usize], dst: &mut Vec<f32>) {
    dst.clear();
    dst.extend(rows.iter().map(|&r| src[r]));
}

/// `values[i] += scale · prior(x_i)`: a member's prior term on rows `x` (`out`: scratch).
fn add_scaled_output(prior: &Mlp, scale: f32, x: &Matrix, out: &mut Matrix, tape: &mut Tape, values: &mut [f32]) {
    prior.predict(x, None, out, tape);
    values.iter_mut().zip(&out.data).for_each(|(v, p)| *v += scale * p);
}
