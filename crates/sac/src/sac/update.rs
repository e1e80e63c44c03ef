//! One SAC update: its noise, its scratch and the update itself ([`Sac::update_with_noise`]
//! documents the steps).

use coadapt_nn::{DropoutMasks, Grads, Matrix, Mlp, Tape};
use rand::Rng;

use super::{Losses, Sac};
use crate::buffer::Batch;
use crate::dropout::{CriticDropout, CriticMasks, PolicyReduce, UMode};
use crate::loss::{action_grads, min_value, policy_loss, policy_loss_one_critic, q_input, soft_targets};
use crate::mc::{Drawn, LossScratch, PassScratch, add_into, loss_passes, mean, mean_prediction, scale};
use crate::policy::{Policy, PolicySample, fill_normal};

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

/// A critic's passes on (s, a) and the gradients of its own loss.
#[derive(Clone, Debug)]
struct CriticPass {
    /// The tape of the latest pass and d critic loss / d Q(s, a).
    scratch: LossScratch,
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
    target_scratch: PassScratch,
}

impl CriticScratch {
    fn new(net: &Mlp) -> Self {
        Self {
            own: CriticPass { scratch: LossScratch::default(), grads: Grads::zeros_like(net) },
            for_policy: vec![PolicyPass::default()],
            target: Matrix::default(),
            target_scratch: PassScratch::default(),
        }
    }

    /// V̄(s′, a′): the mean of `count` passes of `target` on `x_next`.
    fn target_value(&mut self, target: &Mlp, x_next: &Matrix, masks: &[DropoutMasks], count: usize) {
        mean_prediction(target, x_next, count, &mut Drawn::new(masks), &mut self.target, &mut self.target_scratch);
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
        loss_passes(q, x, targets, count, &mut Drawn::new(masks), &mut own.scratch, &mut own.grads)
    }
}

/// Buffers of an update, kept between updates so that steady state allocates nothing.
#[derive(Clone, Debug)]
pub(super) struct Workspace {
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

impl Workspace {
    /// Empty buffers for an update of critics shaped as `q1`, `q2` and of `policy`.
    pub(super) fn new(q1: &Mlp, q2: &Mlp, policy: &Policy) -> Self {
        Self {
            q_in: Matrix::default(),
            q_in_new: Matrix::default(),
            q_in_next: Matrix::default(),
            pi: PolicySample::default(),
            pi_next: PolicySample::default(),
            c1: CriticScratch::new(q1),
            c2: CriticScratch::new(q2),
            next_value: Vec::new(),
            targets: Vec::new(),
            grad_actions: Matrix::default(),
            grad_log_prob: Vec::new(),
            policy_grads: Grads::zeros_like(&policy.net),
            pass_means: PassMeans::default(),
        }
    }
}

impl Sac {
    pub(super) fn update_inner(&mut self, batch: &Batch, noise: &Noise, policy_critic: Option<&Mlp>) -> Losses {
        let n = batch.len();
        assert_eq!(batch.obs.shape(), [n, self.obs_dim()], "Sac::update: obs has the wrong shape");
        assert_eq!(batch.actions.shape(), [n, self.act_dim()], "Sac::update: actions have the wrong shape");
        assert_eq!(batch.next_obs.shape(), [n, self.obs_dim()], "Sac::update: next_obs has the wrong shape");
        assert_eq!(batch.terminals.len(), n, "Sac::update: one terminal per row");
        let p = &self.params;
        let ws = &mut self.ws;
        let (q1, q2, q1_target, q2_target, policy) = (&self.q1.net, &self.q2.net, &self.q1.target, &self.q2.target, &self.policy);
        q_input(&batch.obs, &batch.actions, &mut ws.q_in);
        let passes = PassCounts::of(p.dropout.as_ref());
        // Whose values the policy loss reads: min(Q1, Q2), or one critic alone (in Q1's slot,
        // with Q1's policy masks).
        let twin = policy_critic.is_none();
        let pq1 = policy_critic.unwrap_or(q1);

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
                if twin {
                    c.policy_forwards(q2, &ws.q_in_new, &noise.q2.policy, passes.policy);
                }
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
        let (log_prob, glp) = (&ws.pi.log_prob, &mut ws.grad_log_prob);
        let policy = match twin {
            true => policy_loss_over_passes([&mut ws.c1, &mut ws.c2], log_prob, p.alpha, passes.reduce, &mut ws.pass_means, glp),
            false => one_critic_policy_loss(&mut ws.c1, log_prob, p.alpha, glp),
        };

        // Gradients at the pre-update parameters, one critic per thread (equal work): d policy
        // loss / d (s, ã) through it, and its own loss's passes with their parameter gradients.
        let targets = &ws.targets;
        let (own1, own2) = rayon::join(
            || {
                ws.c1.policy_backward(pq1);
                ws.c1.own_passes(q1, &ws.q_in, targets, &noise.q1.loss, passes.loss)
            },
            || {
                if twin {
                    ws.c2.policy_backward(q2);
                }
                ws.c2.own_passes(q2, &ws.q_in, targets, &noise.q2.loss, passes.loss)
            },
        );
        let grad_inputs = [&ws.c1.for_policy[0].grad_input, &ws.c2.for_policy[0].grad_input];
        action_grads(&grad_inputs[..if twin { 2 } else { 1 }], batch.obs.cols, &mut ws.grad_actions);

        // Nothing reads Q1, Q2 any more: the policy's gradient and step ∥ the critics' steps.
        let clamp = p.grad_clamp;
        let follow = p.target_update();
        rayon::join(
            || {
                ws.policy_grads.zero();
                self.policy.backward(&mut ws.pi, &ws.grad_actions, &ws.grad_log_prob, &mut ws.policy_grads);
                ws.policy_grads.clamp(clamp);
                self.policy_adam.step(&mut self.policy.net, &ws.policy_grads);
            },
            || {
                self.q1.step(&mut ws.c1.own.grads, clamp, follow);
                self.q2.step(&mut ws.c2.own.grads, clamp, follow);
            },
        );
        // `u_mode = steps`: the further critic steps, pass u on the same batch and targets.
        let (mut sum1, mut sum2) = (own1, own2);
        for u in 1..=passes.extra_steps {
            let (x, targets) = (&ws.q_in, &ws.targets);
            let (c1, c2) = (&mut ws.c1, &mut ws.c2);
            let (e1, e2) = rayon::join(
                || {
                    let l = c1.own_passes(&self.q1.net, x, targets, &noise.q1.loss[u..=u], 1);
                    self.q1.step(&mut c1.own.grads, clamp, follow);
                    l
                },
                || {
                    let l = c2.own_passes(&self.q2.net, x, targets, &noise.q2.loss[u..=u], 1);
                    self.q2.step(&mut c2.own.grads, clamp, follow);
                    l
                },
            );
            (sum1, sum2) = ((sum1.0 + e1.0, sum1.1 + e1.1), (sum2.0 + e2.0, sum2.1 + e2.1));
        }
        let k = (1 + passes.extra_steps) as f32;
        Losses { q1: sum1.0 / k, q2: sum2.0 / k, policy, q1_mean: sum1.1 / k, log_pi: mean(&ws.pi.log_prob) }
    }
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

/// The policy loss of one critic over its W policy passes: their mean, each pass's d/dQ
/// scaled by 1/W (min-of-means and mean-of-mins agree for one critic).
fn one_critic_policy_loss(c: &mut CriticScratch, log_prob: &[f32], alpha: f32, grad_log_prob: &mut Vec<f32>) -> f32 {
    let w = c.for_policy.len();
    let mut loss = 0.0;
    for pass in &mut c.for_policy {
        loss += policy_loss_one_critic(log_prob, pass.tape.output(), alpha, &mut pass.grad_q, grad_log_prob);
        scale(&mut pass.grad_q, w);
    }
    loss / w as f32
}
