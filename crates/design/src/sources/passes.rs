//! Shared steps of the sampling sources: the policy's mean action once per (candidate, state)
//! row, per-candidate means over the states, and μ, σ over passes or members.

use coadapt_nn::{Matrix, Mlp, Tape};

use super::PolicyQError;

/// Checks that `q` takes the policy's input plus `action_dim` values and outputs one.
pub(crate) fn check_nets(policy: &Mlp, q: &Mlp, action_dim: usize) -> Result<(), PolicyQError> {
    if policy.output_dim() < action_dim {
        return Err(PolicyQError::PolicyOutput { outputs: policy.output_dim(), action_dim });
    }
    let observation = policy.input_dim();
    if q.input_dim() != observation + action_dim {
        return Err(PolicyQError::QInput { q_input: q.input_dim(), observation, action_dim });
    }
    if q.output_dim() != 1 {
        return Err(PolicyQError::QOutput(q.output_dim()));
    }
    Ok(())
}

/// Scratch of [`MeanActionRows::fill`].
#[derive(Default)]
pub(crate) struct MeanActionRows {
    policy_out: Matrix,
    tape: Tape,
    /// `[obs, tanh(mean π(obs))]`, one row per observation: the input of the Q nets.
    pub q_in: Matrix,
}

impl MeanActionRows {
    /// Runs the policy once over `observations` (on rayon's threads) and writes the Q input rows.
    pub fn fill(&mut self, policy: &Mlp, action_dim: usize, observations: &Matrix) {
        policy.predict_par(observations, None, &mut self.policy_out, &mut self.tape);
        let cols = observations.cols;
        self.q_in.resize(observations.rows, cols + action_dim);
        let q_rows = self.q_in.data.chunks_exact_mut(cols + action_dim);
        let obs_rows = observations.data.chunks_exact(cols);
        for ((q_row, obs), pi) in q_rows.zip(obs_rows).zip(self.policy_out.data.chunks_exact(policy.output_dim())) {
            q_row[..cols].copy_from_slice(obs);
            q_row[cols..].iter_mut().zip(&pi[..action_dim]).for_each(|(a, &mean)| *a = mean.tanh());
        }
    }
}

/// Appends to `out` the mean of each block of `n` consecutive values (one candidate's states).
pub(crate) fn extend_state_means(values: &[f32], n: usize, out: &mut Vec<f32>) {
    out.extend(values.chunks_exact(n).map(|q| q.iter().sum::<f32>() / n as f32));
}

/// μ and σ per candidate from K values each, stored sample-major (`values[k · C + c]`): the
/// mean and the population standard deviation (1/K) of the K values.
///
/// Deviations are taken from the first sample, so K identical values give σ = 0 and μ equal to
/// that value exactly (a plain mean of equal floats can round away from them).
pub(crate) fn mean_std(values: &[f32], candidates: usize, mu: &mut Vec<f32>, sigma: &mut Vec<f32>) {
    let k = values.len() / candidates;
    assert_eq!(k * candidates, values.len(), "mean_std: values must be K × candidates");
    mu.clear();
    sigma.clear();
    for c in 0..candidates {
        let (m, s) = mean_and_std((0..k).map(|j| values[j * candidates + c]));
        mu.push(m);
        sigma.push(s);
    }
}

/// Mean and population standard deviation (1/K) of `values` (at least one), in f64 around the
/// first value, so that K identical values give σ = 0 and μ equal to that value exactly.
pub fn mean_and_std(values: impl Iterator<Item = f32> + Clone) -> (f32, f32) {
    let mut all = values.clone();
    let first = f64::from(all.next().expect("mean_and_std: no values"));
    let k = 1 + all.count();
    let deviations = values.map(|v| f64::from(v) - first);
    let mean_dev = deviations.clone().sum::<f64>() / k as f64;
    let var = deviations.map(|d| (d - mean_dev).powi(2)).sum::<f64>() / k as f64;
    ((first + mean_dev) as f32, var.sqrt() as f32)
}
