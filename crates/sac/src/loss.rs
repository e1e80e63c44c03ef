//! The SAC losses as small functions over plain slices, so that variants (Q′ with MC dropout,
//! ensembles trained on shares of a batch, U/T/W dropout passes) reuse them instead of copying
//! the update: a variant computes its own next-state value, calls [`soft_targets`], and regresses
//! each of its nets with [`critic_loss`].
//!
//! Float operations follow rlkit's expressions in order, so results match torch to rounding.

use coadapt_nn::Matrix;

/// Soft Bellman targets, rlkit's
/// `y = reward_scale · r + (1 − terminal) · γ · (next_value − α · log π(a′|s′))`,
/// where `next_value` is the target critics' value of (s′, a′) (for twin Q: min(Q̄1, Q̄2)).
#[allow(clippy::too_many_arguments)]
pub fn soft_targets(
    rewards: &[f32],
    terminals: &[f32],
    next_value: &[f32],
    next_log_prob: &[f32],
    discount: f32,
    alpha: f32,
    reward_scale: f32,
    out: &mut Vec<f32>,
) {
    out.clear();
    let rows = rewards.iter().zip(terminals).zip(next_value).zip(next_log_prob);
    out.extend(rows.map(|(((&r, &t), &v), &lp)| reward_scale * r + (1.0 - t) * discount * (v - alpha * lp)));
}

/// Elementwise minimum of two critics' values (column vectors) into `out`.
pub fn min_value(a: &Matrix, b: &Matrix, out: &mut Vec<f32>) {
    out.clear();
    out.extend(a.data.iter().zip(&b.data).map(|(&x, &y)| x.min(y)));
}

/// Critic loss `mean((q − y)²)` (torch's `MSELoss`) for predictions `q` and targets `y`, with
/// its gradient `2 (q − y) / n` written into `grad` (shaped like `q`).
pub fn critic_loss(q: &Matrix, targets: &[f32], grad: &mut Matrix) -> f32 {
    assert_eq!(q.len(), targets.len(), "critic_loss: one target per prediction");
    grad.resize(q.rows, q.cols);
    let n = targets.len() as f32;
    let mut sum = 0.0;
    for ((g, &q), &y) in grad.data.iter_mut().zip(&q.data).zip(targets) {
        let e = q - y;
        sum += e * e;
        *g = 2.0 * e / n;
    }
    sum / n
}

/// Policy loss `mean(α · log π(ã|s) − min(Q1, Q2)(s, ã))` and its gradients: d/dq1 and d/dq2
/// (shaped like `q1`, `q2`; a tie splits the gradient in halves, as torch's `min` does) and
/// d/d log π per row.
pub fn policy_loss(
    log_prob: &[f32],
    q1: &Matrix,
    q2: &Matrix,
    alpha: f32,
    grad_q1: &mut Matrix,
    grad_q2: &mut Matrix,
    grad_log_prob: &mut Vec<f32>,
) -> f32 {
    let n = log_prob.len();
    assert!(q1.len() == n && q2.len() == n, "policy_loss: one value per row");
    grad_q1.resize(q1.rows, q1.cols);
    grad_q2.resize(q2.rows, q2.cols);
    grad_log_prob.clear();
    grad_log_prob.resize(n, alpha / n as f32);
    let g = -1.0 / n as f32;
    let mut sum = 0.0;
    let rows = log_prob.iter().zip(&q1.data).zip(&q2.data).zip(grad_q1.data.iter_mut().zip(grad_q2.data.iter_mut()));
    for (((&lp, &a), &b), (ga, gb)) in rows {
        sum += alpha * lp - a.min(b);
        (*ga, *gb) = match a.partial_cmp(&b) {
            Some(std::cmp::Ordering::Less) => (g, 0.0),
            Some(std::cmp::Ordering::Greater) => (0.0, g),
            _ => (0.5 * g, 0.5 * g),
        };
    }
    sum / n as f32
}

/// Policy loss `mean(α · log π(ã|s) − Q(s, ã))` of one critic and its gradients d/dQ and
/// d/d log π (the ensemble's policy reads one member: min(Q, Q) without its second pass).
pub fn policy_loss_one_critic(log_prob: &[f32], q: &Matrix, alpha: f32, grad_q: &mut Matrix, grad_log_prob: &mut Vec<f32>) -> f32 {
    let n = log_prob.len();
    assert!(q.len() == n, "policy_loss_one_critic: one value per row");
    grad_q.resize(q.rows, q.cols);
    grad_q.data.fill(-1.0 / n as f32);
    grad_log_prob.clear();
    grad_log_prob.resize(n, alpha / n as f32);
    let sum: f32 = log_prob.iter().zip(&q.data).fold(0.0, |sum, (&lp, &v)| sum + (alpha * lp - v));
    sum / n as f32
}

/// Rows `obs ++ actions`: the input of a Q network.
pub fn q_input(obs: &Matrix, actions: &Matrix, out: &mut Matrix) {
    assert_eq!(obs.rows, actions.rows, "q_input: one action per observation");
    out.resize(obs.rows, obs.cols + actions.cols);
    for ((dst, o), a) in
        out.data.chunks_exact_mut(out.cols).zip(obs.data.chunks_exact(obs.cols)).zip(actions.data.chunks_exact(actions.cols))
    {
        dst[..o.len()].copy_from_slice(o);
        dst[o.len()..].copy_from_slice(a);
    }
}

/// d loss / d action from the Q nets' input gradients (`rows × (obs + act)`, at least one):
/// the sum of their action columns, into `out` (`rows × act`).
pub fn action_grads(grad_inputs: &[&Matrix], obs_dim: usize, out: &mut Matrix) {
    let (first, rest) = grad_inputs.split_first().expect("action_grads: at least one critic");
    let act = first.cols - obs_dim;
    out.resize(first.rows, act);
    for (dst, g) in out.data.chunks_exact_mut(act).zip(first.data.chunks_exact(first.cols)) {
        dst.copy_from_slice(&g[obs_dim..]);
    }
    for m in rest {
        for (dst, g) in out.data.chunks_exact_mut(act).zip(m.data.chunks_exact(m.cols)) {
            dst.iter_mut().zip(&g[obs_dim..]).for_each(|(d, x)| *d += x);
        }
    }
}
