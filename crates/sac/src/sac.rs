//! Twin-Q Soft Actor-Critic with target nets, exactly as rlkit's `SoftActorCritic` used by
//! Luck et al. (2019): fixed entropy temperature α, MSE critic losses, Adam, elementwise
//! gradient clamping (the reference hooks a clamp to ±1 on every Q and policy gradient),
//! Polyak-averaged targets after every update.
//!
//! With `[sac.dropout]` ([`CriticDropout`]) Q1 and Q2 become the probabilistic critic of the
//! seed (§3.2, §4.3): every pass through them carries dropout masks from [`Noise`]: U passes in
//! each Q loss, T target passes (or test mode), W passes in the policy loss (or test mode). The
//! extra population critics (Q′, ensembles) live outside `Sac` and reuse [`crate::loss`].

use std::path::Path;

use coadapt_nn::{
    Adam, DropoutMasks, Grads, Matrix, Mlp, MlpSpec, NamedTensor, Precision, Tape, TensorMap,
};
use rand::Rng;
use serde::{Deserialize, Serialize};

use crate::SacError;
use crate::buffer::Batch;
use crate::dropout::{CriticDropout, CriticMasks, PolicyReduce, UMode};
use crate::qprime::TargetUpdate;
use crate::loss::{action_grads, critic_loss, min_value, policy_loss, q_input, soft_targets};
use crate::params::{Valid, require};
use crate::policy::{Policy, PolicySample, fill_normal};

/// SAC settings; the defaults are rlkit's as the reference (Luck et al. 2019) uses them.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SacParams {
    /// Hidden ReLU layer widths of each Q network.
    pub q_hidden: Vec<usize>,
    /// Hidden ReLU layer widths of the policy network.
    pub policy_hidden: Vec<usize>,
    /// Arithmetic of every network's matrix products: `"f32"`, `"bf16"` (bf16 operands with
    /// fp32 accumulation on AMX, for the products at least 16 wide; fp32 on a CPU without AMX)
    /// or `"auto"` (bf16 where the CPU has AMX, else f32). Weights, Adam state, targets and
    /// checkpoints stay fp32 at every precision, so a checkpoint loads under any of them.
    pub precision: Precision,
    /// Adam learning rate of the Q networks.
    pub q_lr: f32,
    /// Adam learning rate of the policy.
    pub policy_lr: f32,
    /// Discount γ of the soft Bellman target.
    pub discount: f32,
    /// Factor on the rewards in the target.
    pub reward_scale: f32,
    /// Fixed entropy temperature α (no automatic tuning).
    pub alpha: f32,
    /// Polyak coefficient τ of the soft target update, done after every update.
    pub tau: f32,
    /// Gradients are clamped elementwise to `[-grad_clamp, grad_clamp]` before each Adam step.
    pub grad_clamp: f32,
    /// Initial value of every hidden bias (rlkit: 0.1).
    pub hidden_bias_init: f32,
    /// Q output weights and bias start uniform in `±q_last_init` (rlkit: 3e-3).
    pub q_last_init: f32,
    /// Policy output weights and bias start uniform in `±policy_last_init` (rlkit: 1e-3).
    pub policy_last_init: f32,
    /// When set, each target net becomes an exact copy of its critic every this many updates
    /// instead of the τ-average after each (the seed's hard target update; at least 1).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub hard_target_every: Option<u64>,
    /// MC dropout inside Q1 and Q2: the probabilistic critic (`[sac.dropout]`). Absent:
    /// deterministic critics.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub dropout: Option<CriticDropout>,
}

/// Widest hidden layer a config may ask for.
const MAX_WIDTH: usize = 1 << 16;

impl Default for SacParams {
    fn default() -> Self {
        Self {
            q_hidden: vec![200; 3],
            policy_hidden: vec![200; 3],
            precision: Precision::F32,
            q_lr: 3e-4,
            policy_lr: 3e-4,
            discount: 0.99,
            reward_scale: 1.0,
            alpha: 0.01,
            tau: 0.005,
            grad_clamp: 1.0,
            hidden_bias_init: 0.1,
            q_last_init: 3e-3,
            policy_last_init: 1e-3,
            hard_target_every: None,
            dropout: None,
        }
    }
}

impl SacParams {
    /// How every target net of the twin critics (and of the ensemble members) follows its
    /// critic: a hard copy every `hard_target_every` updates when set, else Polyak τ.
    pub fn target_update(&self) -> TargetUpdate {
        match self.hard_target_every {
            Some(every) => TargetUpdate::Hard { every },
            None => TargetUpdate::Soft { tau: self.tau },
        }
    }

    /// Checks every field; the error names the first field out of range.
    pub fn check(self) -> Result<Valid<Self>, SacError> {
        // The upper bound turns a typo such as `[2000000000]` into an error, not an abort on
        // allocation.
        let widths_ok = |w: &[usize]| w.iter().all(|&n| (1..=MAX_WIDTH).contains(&n));
        require(
            widths_ok(&self.q_hidden),
            "q_hidden",
            format!("{:?}", self.q_hidden),
            "widths in 1..=65536",
        )?;
        require(
            widths_ok(&self.policy_hidden),
            "policy_hidden",
            format!("{:?}", self.policy_hidden),
            "widths in 1..=65536",
        )?;
        let positive = |v: f32| v.is_finite() && v > 0.0;
        require(positive(self.q_lr), "q_lr", self.q_lr, "finite and > 0")?;
        require(
            positive(self.policy_lr),
            "policy_lr",
            self.policy_lr,
            "finite and > 0",
        )?;
        require(
            (0.0..=1.0).contains(&self.discount),
            "discount",
            self.discount,
            "in [0, 1]",
        )?;
        require(
            self.reward_scale.is_finite(),
            "reward_scale",
            self.reward_scale,
            "finite",
        )?;
        require(
            self.alpha.is_finite() && self.alpha >= 0.0,
            "alpha",
            self.alpha,
            "finite and >= 0",
        )?;
        require(
            self.tau > 0.0 && self.tau <= 1.0,
            "tau",
            self.tau,
            "in (0, 1]",
        )?;
        require(
            self.grad_clamp > 0.0,
            "grad_clamp",
            self.grad_clamp,
            "> 0 (inf: no clamping)",
        )?;
        require(
            self.hidden_bias_init.is_finite(),
            "hidden_bias_init",
            self.hidden_bias_init,
            "finite",
        )?;
        let init_ok = |v: f32| v.is_finite() && v >= 0.0;
        require(
            init_ok(self.q_last_init),
            "q_last_init",
            self.q_last_init,
            "finite and >= 0",
        )?;
        require(
            init_ok(self.policy_last_init),
            "policy_last_init",
            self.policy_last_init,
            "finite and >= 0",
        )?;
        if let Some(every) = self.hard_target_every {
            require(every >= 1, "hard_target_every", every, "at least 1")?;
        }
        if let Some(d) = &self.dropout {
            d.check()?;
        }
        Ok(Valid::checked(self))
    }
}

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

/// The noise of one update: ε for π(·|s) and for π(·|s′) (`rows × act`), and with a
/// probabilistic critic the dropout masks of every pass through Q1, Q2 and their targets.
#[derive(Clone, Debug, Default)]
pub struct Noise {
    /// ε of the policy pass on the batch observations (the policy loss).
    pub obs: Matrix,
    /// ε of the policy pass on the next observations (the targets).
    pub next_obs: Matrix,
    /// Q1's (and Q̄1's) dropout masks; empty for deterministic critics.
    pub q1: CriticMasks,
    /// Q2's (and Q̄2's) dropout masks; empty for deterministic critics.
    pub q2: CriticMasks,
}

impl Noise {
    /// Draws N(0, 1) noise for `rows` transitions: first `obs` (row-major), then `next_obs`.
    pub fn fill(&mut self, rows: usize, act_dim: usize, rng: &mut impl Rng) {
        fill_normal(&mut self.obs, rows, act_dim, rng);
        fill_normal(&mut self.next_obs, rows, act_dim, rng);
    }
}

/// Adam state of every trained net (target nets have none).
#[derive(Clone, Debug, PartialEq)]
struct Optimizers {
    q1: Adam,
    q2: Adam,
    policy: Adam,
}

/// A critic's pass on (s, a) and the gradients of its own loss.
#[derive(Clone, Debug)]
struct CriticPass {
    tape: Tape,
    /// d critic loss / d Q(s, a).
    grad_q: Matrix,
    /// d critic loss / d parameters.
    grads: Grads,
}

/// A critic's pass on (s, ã), through which the policy loss reaches the policy.
#[derive(Clone, Debug, Default)]
struct PolicyPass {
    tape: Tape,
    /// d policy loss / d Q(s, ã).
    grad_q: Matrix,
    /// d policy loss / d (s, ã).
    grad_input: Matrix,
}

impl PolicyPass {
    /// d policy loss / d (s, ã) from `grad_q`. The critic's parameter gradients of this loss
    /// are never formed: rlkit discards them (zero_grad before the critic step).
    fn backward(&mut self, q: &Mlp) {
        q.backward_input(&mut self.tape, &self.grad_q, &mut self.grad_input);
    }
}

/// Per-critic scratch of an update.
#[derive(Clone, Debug)]
struct CriticScratch {
    own: CriticPass,
    /// One per policy-loss pass (W; 1 without dropout or in test mode).
    for_policy: Vec<PolicyPass>,
    /// V̄(s′, a′) of this critic's target net: the mean of its target passes.
    target: Matrix,
    target_pass: Matrix,
    target_scratch: Tape,
}

impl CriticScratch {
    fn new(net: &Mlp) -> Self {
        Self {
            own: CriticPass {
                tape: Tape::new(),
                grad_q: Matrix::default(),
                grads: Grads::zeros_like(net),
            },
            for_policy: vec![PolicyPass::default()],
            target: Matrix::default(),
            target_pass: Matrix::default(),
            target_scratch: Tape::new(),
        }
    }

    /// V̄(s′, a′): the mean of `count` passes of `target` on `x_next`.
    fn target_value(&mut self, target: &Mlp, x_next: &Matrix, masks: &[DropoutMasks], count: usize) {
        for (i, m) in CriticMasks::passes(masks, count).enumerate() {
            let out = if i == 0 { &mut self.target } else { &mut self.target_pass };
            target.predict(x_next, m, out, &mut self.target_scratch);
            if i > 0 {
                add_into(&mut self.target, &self.target_pass);
            }
        }
        if count > 1 {
            let k = count as f32;
            self.target.data.iter_mut().for_each(|v| *v /= k);
        }
    }

    /// The critic's `count` passes on the policy's actions (s, ã), kept for the policy loss.
    fn policy_forwards(&mut self, q: &Mlp, x_new: &Matrix, masks: &[DropoutMasks], count: usize) {
        self.for_policy.resize_with(count, PolicyPass::default);
        for (pass, m) in self.for_policy.iter_mut().zip(CriticMasks::passes(masks, count)) {
            q.forward(x_new, m, &mut pass.tape);
        }
    }

    /// d policy loss / d (s, ã) summed over the policy passes, into `for_policy[0].grad_input`.
    fn policy_backward(&mut self, q: &Mlp) {
        for pass in &mut self.for_policy {
            pass.backward(q);
        }
        let (first, rest) = self.for_policy.split_at_mut(1);
        rest.iter().for_each(|pass| add_into(&mut first[0].grad_input, &pass.grad_input));
    }

    /// `count` passes of the critic's own loss on (s, a) against `targets`: their gradients,
    /// averaged, into `own.grads`. Returns the mean loss and the mean Q(s, a).
    fn own_passes(&mut self, q: &Mlp, x: &Matrix, targets: &[f32], masks: &[DropoutMasks], count: usize) -> (f32, f32) {
        let own = &mut self.own;
        own.grads.zero();
        let (mut loss, mut q_mean) = (0.0, 0.0);
        for m in CriticMasks::passes(masks, count) {
            let out = q.forward(x, m, &mut own.tape);
            q_mean += mean(&out.data);
            loss += critic_loss(own.tape.output(), targets, &mut own.grad_q);
            if count > 1 {
                let k = count as f32;
                own.grad_q.data.iter_mut().for_each(|g| *g /= k);
            }
            q.backward(&own.tape, &own.grad_q, &mut own.grads, None);
        }
        let k = count as f32;
        (loss / k, q_mean / k)
    }
}

/// `acc += x`, elementwise.
fn add_into(acc: &mut Matrix, x: &Matrix) {
    acc.data.iter_mut().zip(&x.data).for_each(|(a, b)| *a += b);
}

/// Buffers of an update, kept between updates so that steady state allocates nothing.
#[derive(Clone, Debug)]
struct Workspace {
    q_in: Matrix,
    q_in_new: Matrix,
    q_in_next: Matrix,
    pi: PolicySample,
    pi_next: PolicySample,
    c1: CriticScratch,
    c2: CriticScratch,
    next_value: Vec<f32>,
    targets: Vec<f32>,
    grad_actions: Matrix,
    grad_log_prob: Vec<f32>,
    policy_grads: Grads,
    pass_means: PassMeans,
}

/// Q1's and Q2's means over the W policy passes and d loss / d mean (min-of-means only).
#[derive(Clone, Debug, Default)]
struct PassMeans {
    q: [Matrix; 2],
    grad: [Matrix; 2],
}

/// Twin-Q SAC: Q networks `q1`, `q2`, their targets, the policy, and an Adam per trained net.
///
/// Field names are checkpoint prefixes: `q1.fc0.weight`, `q1_target.last_fc.bias`,
/// `policy.fc2.weight`, `adam.q1.exp_avg.fc0.weight`, `adam.policy.step`, ….
/// Q nets take `obs ++ action` (the observation already ends with ξ).
#[derive(Clone, Debug)]
pub struct Sac {
    params: SacParams,
    /// First critic Q1(s, a); the design search scores with it.
    pub q1: Mlp,
    /// Second critic Q2(s, a).
    pub q2: Mlp,
    /// Polyak-averaged copy of Q1 for the targets.
    pub q1_target: Mlp,
    /// Polyak-averaged copy of Q2 for the targets.
    pub q2_target: Mlp,
    /// The tanh-Gaussian policy.
    pub policy: Policy,
    adam: Optimizers,
    noise: Noise,
    ws: Workspace,
}

impl Sac {
    /// Fresh nets for `obs_dim` observations and `act_dim` actions, drawn from `rng` in the
    /// reference's order: q1, q2, q1_target, q2_target, policy. As in rlkit, the targets start
    /// from their own random weights, not as copies of q1 and q2.
    pub fn new(
        params: &Valid<SacParams>,
        obs_dim: usize,
        act_dim: usize,
        rng: &mut impl Rng,
    ) -> Self {
        let q_spec = MlpSpec {
            input: obs_dim + act_dim,
            hidden: params.q_hidden.clone(),
            output: 1,
            hidden_bias: params.hidden_bias_init,
            last_init: params.q_last_init,
        };
        let [q1, q2, q1_target, q2_target] =
            std::array::from_fn(|_| Mlp::new(&q_spec, rng).with_precision(params.precision));
        let mut policy = Policy::new(
            obs_dim,
            act_dim,
            params.policy_hidden.clone(),
            params.hidden_bias_init,
            params.policy_last_init,
            rng,
        );
        policy.net.set_precision(params.precision);
        let adam = Optimizers {
            q1: Adam::new(&q1, params.q_lr),
            q2: Adam::new(&q2, params.q_lr),
            policy: Adam::new(&policy.net, params.policy_lr),
        };
        let ws = Workspace {
            q_in: Matrix::default(),
            q_in_new: Matrix::default(),
            q_in_next: Matrix::default(),
            pi: PolicySample::default(),
            pi_next: PolicySample::default(),
            c1: CriticScratch::new(&q1),
            c2: CriticScratch::new(&q2),
            next_value: Vec::new(),
            targets: Vec::new(),
            grad_actions: Matrix::default(),
            grad_log_prob: Vec::new(),
            policy_grads: Grads::zeros_like(&policy.net),
            pass_means: PassMeans::default(),
        };
        Self {
            params: (**params).clone(),
            q1,
            q2,
            q1_target,
            q2_target,
            policy,
            adam,
            noise: Noise::default(),
            ws,
        }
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
        self.adam.q1.lr = self.params.q_lr * scale;
        self.adam.q2.lr = self.params.q_lr * scale;
        self.adam.policy.lr = self.params.policy_lr * scale;
    }

    /// Updates completed since creation or the last [`Sac::copy_from`].
    pub fn updates(&self) -> u64 {
        self.adam.policy.step_count()
    }

    /// One SAC update on `batch`, with reparameterisation noise drawn from `rng` as
    /// [`Noise::fill`] does. See [`Sac::update_with_noise`].
    pub fn update(&mut self, batch: &Batch, rng: &mut impl Rng) -> Losses {
        self.update_bootstrapping(batch, rng, None)
    }

    /// [`Sac::update`] whose policy loss reads `policy_critic` (both of its min's arms) instead
    /// of min(Q1, Q2): the ensemble's policy bootstraps from one member (the seed's §3.3). The
    /// critics' own losses are unchanged. `None` is [`Sac::update`].
    pub fn update_bootstrapping(&mut self, batch: &Batch, rng: &mut impl Rng, policy_critic: Option<&Mlp>) -> Losses {
        let mut noise = std::mem::take(&mut self.noise);
        noise.fill(batch.len(), self.act_dim(), rng);
        if let Some(d) = &self.params.dropout {
            noise.q1.draw(d, &self.q1, batch.len(), rng);
            noise.q2.draw(d, &self.q2, batch.len(), rng);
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

    fn update_inner(&mut self, batch: &Batch, noise: &Noise, policy_critic: Option<&Mlp>) -> Losses {
        let n = batch.len();
        assert_eq!(
            batch.obs.shape(),
            [n, self.obs_dim()],
            "Sac::update: obs has the wrong shape"
        );
        assert_eq!(
            batch.actions.shape(),
            [n, self.act_dim()],
            "Sac::update: actions have the wrong shape"
        );
        assert_eq!(
            batch.next_obs.shape(),
            [n, self.obs_dim()],
            "Sac::update: next_obs has the wrong shape"
        );
        assert_eq!(
            batch.terminals.len(),
            n,
            "Sac::update: one terminal per row"
        );
        let p = &self.params;
        let ws = &mut self.ws;
        let (q1, q2, q1_target, q2_target, policy) = (
            &self.q1,
            &self.q2,
            &self.q1_target,
            &self.q2_target,
            &self.policy,
        );
        q_input(&batch.obs, &batch.actions, &mut ws.q_in);
        let passes = PassCounts::of(p.dropout.as_ref());
        // Whose values the policy loss reads: the twin critics, or one critic in both arms of
        // the min (whose tie rule then gives it the whole gradient, half through each arm).
        let (pq1, pq2) = policy_critic.map_or((q1, q2), |q| (q, q));

        // The policy on s′ and on s.
        rayon::join(
            || {
                policy.sample_no_grad(&batch.next_obs, &noise.next_obs, &mut ws.pi_next);
                q_input(&batch.next_obs, &ws.pi_next.actions, &mut ws.q_in_next);
            },
            || {
                policy.sample(&batch.obs, &noise.obs, &mut ws.pi);
                q_input(&batch.obs, &ws.pi.actions, &mut ws.q_in_new);
            },
        );
        // Per critic: its target on (s′, a′) and its passes on the policy's actions (s, ã).
        rayon::join(
            || {
                let c = &mut ws.c1;
                c.target_value(q1_target, &ws.q_in_next, &noise.q1.target, passes.target);
                c.policy_forwards(pq1, &ws.q_in_new, &noise.q1.policy, passes.policy);
            },
            || {
                let c = &mut ws.c2;
                c.target_value(q2_target, &ws.q_in_next, &noise.q2.target, passes.target);
                c.policy_forwards(pq2, &ws.q_in_new, &noise.q2.policy, passes.policy);
            },
        );

        min_value(&ws.c1.target, &ws.c2.target, &mut ws.next_value);
        soft_targets(
            &batch.rewards,
            &batch.terminals,
            &ws.next_value,
            &ws.pi_next.log_prob,
            p.discount,
            p.alpha,
            p.reward_scale,
            &mut ws.targets,
        );
        let policy = policy_loss_over_passes(
            [&mut ws.c1, &mut ws.c2],
            &ws.pi.log_prob,
            p.alpha,
            passes.reduce,
            &mut ws.pass_means,
            &mut ws.grad_log_prob,
        );

        // Gradients at the pre-update parameters, one critic per thread (equal work): d policy
        // loss / d (s, ã) through it, and its own loss's passes with their parameter gradients.
        let targets = &ws.targets;
        let (own1, own2) = rayon::join(
            || {
                ws.c1.policy_backward(pq1);
                ws.c1.own_passes(q1, &ws.q_in, targets, &noise.q1.loss, passes.loss)
            },
            || {
                ws.c2.policy_backward(pq2);
                ws.c2.own_passes(q2, &ws.q_in, targets, &noise.q2.loss, passes.loss)
            },
        );
        action_grads(
            [&ws.c1.for_policy[0].grad_input, &ws.c2.for_policy[0].grad_input],
            batch.obs.cols,
            &mut ws.grad_actions,
        );

        // Nothing reads Q1, Q2 any more: the policy's gradient and step ∥ the critics' steps.
        let clamp = p.grad_clamp;
        let follow = p.target_update();
        rayon::join(
            || {
                ws.policy_grads.zero();
                self.policy.backward(
                    &mut ws.pi,
                    &ws.grad_actions,
                    &ws.grad_log_prob,
                    &mut ws.policy_grads,
                );
                ws.policy_grads.clamp(clamp);
                self.adam
                    .policy
                    .step(&mut self.policy.net, &ws.policy_grads);
            },
            || {
                step_critic(
                    &mut self.q1,
                    &mut self.q1_target,
                    &mut self.adam.q1,
                    &mut ws.c1.own.grads,
                    clamp,
                    follow,
                );
                step_critic(
                    &mut self.q2,
                    &mut self.q2_target,
                    &mut self.adam.q2,
                    &mut ws.c2.own.grads,
                    clamp,
                    follow,
                );
            },
        );
        // `u_mode = steps`: the further critic steps, pass u on the same batch and targets.
        let (mut sum1, mut sum2) = (own1, own2);
        for u in 1..=passes.extra_steps {
            let (x, targets) = (&ws.q_in, &ws.targets);
            let (c1, c2) = (&mut ws.c1, &mut ws.c2);
            let (e1, e2) = rayon::join(
                || {
                    let l = c1.own_passes(&self.q1, x, targets, &noise.q1.loss[u..=u], 1);
                    step_critic(&mut self.q1, &mut self.q1_target, &mut self.adam.q1, &mut c1.own.grads, clamp, follow);
                    l
                },
                || {
                    let l = c2.own_passes(&self.q2, x, targets, &noise.q2.loss[u..=u], 1);
                    step_critic(&mut self.q2, &mut self.q2_target, &mut self.adam.q2, &mut c2.own.grads, clamp, follow);
                    l
                },
            );
            (sum1, sum2) = ((sum1.0 + e1.0, sum1.1 + e1.1), (sum2.0 + e2.0, sum2.1 + e2.1));
        }
        let k = (1 + passes.extra_steps) as f32;
        Losses {
            q1: sum1.0 / k,
            q2: sum2.0 / k,
            policy,
            q1_mean: sum1.1 / k,
            log_pi: mean(&ws.pi.log_prob),
        }
    }

    /// Makes `self` an exact copy of `pop`'s networks (Q1, Q2, both targets, policy) and resets
    /// its optimisers (Alg. 4 lines 6–7: π_ind, Q_ind ← π_pop, Q_pop at each new design).
    ///
    /// # Panics
    /// When the two were built with other network shapes.
    pub fn copy_from(&mut self, pop: &Sac) {
        assert!(
            self.q1.layers.len() == pop.q1.layers.len()
                && self.policy.net.layers.len() == pop.policy.net.layers.len(),
            "Sac::copy_from: networks of other shapes"
        );
        self.q1.copy_from(&pop.q1);
        self.q2.copy_from(&pop.q2);
        self.q1_target.copy_from(&pop.q1_target);
        self.q2_target.copy_from(&pop.q2_target);
        self.policy.net.copy_from(&pop.policy.net);
        self.adam.q1.reset();
        self.adam.q2.reset();
        self.adam.policy.reset();
    }

    /// Makes both critics copies of `net` and both target nets copies of `target` (a Q_ind
    /// that starts from an ensemble member that replaces Q_pop). The optimisers are left as
    /// they are: call it right after [`Sac::copy_from`], which resets them.
    ///
    /// # Panics
    /// When `net` or `target` has another shape than the critics.
    pub fn copy_critics_from(&mut self, net: &Mlp, target: &Mlp) {
        self.q1.copy_from(net);
        self.q2.copy_from(net);
        self.q1_target.copy_from(target);
        self.q2_target.copy_from(target);
    }

    /// Every network and optimiser tensor, for checkpoints: `q1.*`, `q2.*`, `q1_target.*`,
    /// `q2_target.*`, `policy.*`, `adam.q1.*`, `adam.q2.*`, `adam.policy.*` (moments and step
    /// counts). The settings are not included: they come from the config.
    pub fn named_tensors(&self) -> Vec<NamedTensor<'_>> {
        let mut t = self.q1.named_tensors("q1");
        t.extend(self.q2.named_tensors("q2"));
        t.extend(self.q1_target.named_tensors("q1_target"));
        t.extend(self.q2_target.named_tensors("q2_target"));
        t.extend(self.policy.named_tensors("policy"));
        t.extend(self.adam.q1.named_tensors("adam.q1"));
        t.extend(self.adam.q2.named_tensors("adam.q2"));
        t.extend(self.adam.policy.named_tensors("adam.policy"));
        t
    }

    /// Loads what [`Sac::named_tensors`] wrote, all or nothing: on error `self` is unchanged.
    pub fn load_named(&mut self, tensors: &TensorMap) -> Result<(), SacError> {
        let (mut q1, mut q2, mut q1_target, mut q2_target) = (
            self.q1.clone(),
            self.q2.clone(),
            self.q1_target.clone(),
            self.q2_target.clone(),
        );
        let mut policy = self.policy.clone();
        let mut adam = self.adam.clone();
        q1.load_named("q1", tensors)?;
        q2.load_named("q2", tensors)?;
        q1_target.load_named("q1_target", tensors)?;
        q2_target.load_named("q2_target", tensors)?;
        policy.load_named("policy", tensors)?;
        adam.q1.load_named("adam.q1", tensors)?;
        adam.q2.load_named("adam.q2", tensors)?;
        adam.policy.load_named("adam.policy", tensors)?;
        (
            self.q1,
            self.q2,
            self.q1_target,
            self.q2_target,
            self.policy,
            self.adam,
        ) = (q1, q2, q1_target, q2_target, policy, adam);
        Ok(())
    }

    /// Saves the policy and the design it was trained for as safetensors (`policy.*` and
    /// `design`), atomically; [`Policy::load`] reads it back.
    pub fn save_policy(&self, path: &Path, xi: &[f32]) -> Result<(), SacError> {
        self.policy.save(path, xi)
    }
}

/// Clamps `grads`, steps `net` with Adam, then moves its target (`follow`).
fn step_critic(
    net: &mut Mlp,
    target: &mut Mlp,
    adam: &mut Adam,
    grads: &mut Grads,
    clamp: f32,
    follow: TargetUpdate,
) {
    grads.clamp(clamp);
    adam.step(net, grads);
    follow.apply(net, target, adam.step_count());
}

/// Passes per update through each critic: U on (s, a) (in one loss, or one per gradient step),
/// T of its target, W on (s, ã), and how the W are reduced. All 1 for deterministic critics.
#[derive(Clone, Copy, Debug)]
struct PassCounts {
    /// Passes in the one loss of the update's own gradient step.
    loss: usize,
    /// Further gradient steps on the same batch and targets, one pass each (`u_mode = steps`).
    extra_steps: usize,
    target: usize,
    policy: usize,
    reduce: PolicyReduce,
}

impl PassCounts {
    fn of(dropout: Option<&CriticDropout>) -> Self {
        let deterministic = Self { loss: 1, extra_steps: 0, target: 1, policy: 1, reduce: PolicyReduce::MinOfMeans };
        dropout.map_or(deterministic, |d| Self {
            loss: if d.u_mode == UMode::Steps { 1 } else { d.loss_passes },
            extra_steps: if d.u_mode == UMode::Steps { d.loss_passes - 1 } else { 0 },
            target: d.targets.count(),
            policy: d.policy.count(),
            reduce: d.policy_reduce,
        })
    }
}

/// The policy loss over the critics' W policy passes, with d/dQ of every pass (pass w pairs
/// Q1's and Q2's w-th pass); d/d log π is the same in every pass.
/// - [`PolicyReduce::MinOfMeans`]: the loss of min(mean_w Q1_w, mean_w Q2_w); each pass gets
///   1/W of its critic's d/d mean.
/// - [`PolicyReduce::MeanOfMins`]: the mean over w of each pass's loss, each pass's d/dQ
///   scaled by 1/W.
fn policy_loss_over_passes(
    [c1, c2]: [&mut CriticScratch; 2],
    log_prob: &[f32],
    alpha: f32,
    reduce: PolicyReduce,
    means: &mut PassMeans,
    grad_log_prob: &mut Vec<f32>,
) -> f32 {
    let w = c1.for_policy.len();
    if w == 1 || reduce == PolicyReduce::MeanOfMins {
        let mut loss = 0.0;
        for (a, b) in c1.for_policy.iter_mut().zip(&mut c2.for_policy) {
            loss += policy_loss(log_prob, a.tape.output(), b.tape.output(), alpha, &mut a.grad_q, &mut b.grad_q, grad_log_prob);
            scale(&mut a.grad_q, w);
            scale(&mut b.grad_q, w);
        }
        return loss / w as f32;
    }
    for (c, mean) in [&*c1, &*c2].into_iter().zip(&mut means.q) {
        let first = c.for_policy[0].tape.output();
        mean.resize(first.rows, first.cols);
        mean.data.copy_from_slice(&first.data);
        c.for_policy[1..].iter().for_each(|pass| add_into(mean, pass.tape.output()));
        scale(mean, w);
    }
    let [g1, g2] = &mut means.grad;
    let loss = policy_loss(log_prob, &means.q[0], &means.q[1], alpha, g1, g2, grad_log_prob);
    for (c, grad) in [c1, c2].into_iter().zip(&means.grad) {
        for pass in &mut c.for_policy {
            pass.grad_q.resize(grad.rows, grad.cols);
            pass.grad_q.data.copy_from_slice(&grad.data);
            scale(&mut pass.grad_q, w);
        }
    }
    loss
}

/// `m /= k` elementwise (nothing for k = 1).
fn scale(m: &mut Matrix, k: usize) {
    if k > 1 {
        let k = k as f32;
        m.data.iter_mut().for_each(|v| *v /= k);
    }
}

fn mean(v: &[f32]) -> f32 {
    v.iter().sum::<f32>() / v.len() as f32
}
