//! The baseline's source: μ(ξ) = mean over start states of Q_pop1(s, tanh(mean π_pop(s)), ξ),
//! σ = 0.

use super::passes::check_nets;
use super::{Uncertainty, substitute_designs};
use coadapt_nn::{Matrix, Mlp, Tape};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

/// Q of the deterministic policy action, for observations that already carry ξ:
/// `q[i] = Q1(obs_i, tanh(mean π(obs_i)))`. The bridge between this crate and a trained agent;
/// [`PolicyQ`] implements it for two nn MLPs, and any `FnMut(&Matrix, &mut Vec<f32>)` is one.
pub trait QFunction {
    /// Writes one Q value per row of `observations` into `q` (replacing its contents).
    fn q_of_mean_action(&mut self, observations: &Matrix, q: &mut Vec<f32>);
}

impl<F: FnMut(&Matrix, &mut Vec<f32>)> QFunction for F {
    fn q_of_mean_action(&mut self, observations: &Matrix, q: &mut Vec<f32>) {
        self(observations, q)
    }
}

/// Deterministic Q_pop: every (candidate, state) pair goes through `q` as one batch per call
/// (700 particles × 32 states = 22 400 rows per PSO iteration), μ is the mean over the states.
pub struct DeterministicQ<Q> {
    q: Q,
    rows: Matrix,
    values: Vec<f32>,
}

impl<Q: QFunction> DeterministicQ<Q> {
    /// Wraps a Q function.
    pub fn new(q: Q) -> Self {
        Self { q, rows: Matrix::default(), values: Vec::new() }
    }
}

impl<Q: QFunction> Uncertainty for DeterministicQ<Q> {
    fn name(&self) -> &'static str {
        "deterministic-q"
    }

    fn estimate(&mut self, designs: &Matrix, states: &Matrix, _rng: &mut ChaCha8Rng, mu: &mut Vec<f32>, sigma: &mut Vec<f32>) {
        substitute_designs(designs, states, &mut self.rows);
        self.values.clear();
        self.q.q_of_mean_action(&self.rows, &mut self.values);
        assert_eq!(self.values.len(), self.rows.rows, "QFunction must write one value per row");
        mu.clear();
        let n = states.rows as f32;
        mu.extend(self.values.chunks_exact(states.rows).map(|q| q.iter().sum::<f32>() / n));
        sigma.clear();
        sigma.resize(designs.rows, 0.0);
    }
}

/// Nets that do not fit together as policy and Q.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum PolicyQError {
    /// The policy has fewer outputs than the action's mean needs.
    #[error("policy outputs {outputs} values, fewer than action_dim = {action_dim}")]
    PolicyOutput {
        /// The policy's output width.
        outputs: usize,
        /// The action width asked for.
        action_dim: usize,
    },
    /// Q's input is not observation ++ action.
    #[error("q input is {q_input} wide, need observation {observation} + action {action_dim}")]
    QInput {
        /// Q's input width.
        q_input: usize,
        /// The policy's input width (the observation).
        observation: usize,
        /// The action width.
        action_dim: usize,
    },
    /// Q does not output one value.
    #[error("q outputs {0} values, need 1")]
    QOutput(usize),
    /// A sampling source asked for zero passes.
    #[error("passes = 0: a sampling source needs at least 1")]
    NoPasses,
    /// The start-state-variance source asked for zero actions per state.
    #[error("actions = 0: the start-state-variance source samples at least 1 action per state")]
    NoActions,
    /// An ensemble source without members.
    #[error("an ensemble source needs at least one member")]
    NoMembers,
    /// A dropout probability outside [0, 1).
    #[error("dropout p = {0}: must be in [0, 1)")]
    DropoutP(f32),
    /// Per-layer dropout rates for another number of hidden layers than Q's.
    #[error("dropout rates are not one per hidden layer of q ({hidden})")]
    DropoutLayers {
        /// Q's hidden layers.
        hidden: usize,
    },
}

/// Rows per block: a block's policy output and Q input stay in cache. Measured on 22 400 rows,
/// 2 threads: 512 took 35 ms, 256 took 38 ms, whole halves 36 ms (quietest of three runs).
const BLOCK_ROWS: usize = 512;

/// [`QFunction`] from two nn MLPs: a policy whose first `action_dim` outputs are the mean of
/// the tanh-Gaussian (the rest, log-std, is ignored), and Q1 over `[observation, action]`.
///
/// Rows are split into one contiguous part per rayon thread, at least 512 rows each (the design
/// search is the one big inference batch of a run), and each part runs in blocks of 512 rows
/// through policy → tanh → Q, so a block's activations never leave the core's cache. Parts are
/// whole blocks, so every block is the one a single thread computes and the result does not
/// depend on the number of threads (as in `Mlp::predict_par`).
pub struct PolicyQ<'a> {
    policy: &'a Mlp,
    q: &'a Mlp,
    action_dim: usize,
    workers: Vec<Worker>,
}

/// One thread's scratch, kept between calls (no allocation in steady state).
#[derive(Default)]
struct Worker {
    observations: Matrix,
    policy_out: Matrix,
    q_in: Matrix,
    q_out: Matrix,
    tape: Tape,
}

impl<'a> PolicyQ<'a> {
    /// Checks that `q` takes the policy's input plus `action_dim` values and outputs one.
    pub fn new(policy: &'a Mlp, q: &'a Mlp, action_dim: usize) -> Result<Self, PolicyQError> {
        check_nets(policy, q, action_dim)?;
        let workers = (0..rayon::current_num_threads()).map(|_| Worker::default()).collect();
        Ok(Self { policy, q, action_dim, workers })
    }
}

impl QFunction for PolicyQ<'_> {
    fn q_of_mean_action(&mut self, observations: &Matrix, q: &mut Vec<f32>) {
        q.clear();
        q.resize(observations.rows, 0.0);
        if observations.rows == 0 {
            return;
        }
        // Small batches (one design's estimate) stay on one thread: splitting them costs more.
        let parts = (observations.rows / BLOCK_ROWS).clamp(1, self.workers.len());
        // A GEMM's last bits depend on its row count: a part must not cut a block.
        let part = observations.rows.div_ceil(parts).next_multiple_of(BLOCK_ROWS);
        let (policy, q_net, action_dim) = (self.policy, self.q, self.action_dim);
        q.par_chunks_mut(part).zip(self.workers.par_iter_mut()).enumerate().for_each(|(i, (out, worker))| {
            let first = i * part;
            for (b, block_out) in out.chunks_mut(BLOCK_ROWS).enumerate() {
                let rows = first + b * BLOCK_ROWS..first + b * BLOCK_ROWS + block_out.len();
                worker.run(policy, q_net, action_dim, observations, rows, block_out);
            }
        });
    }
}

impl Worker {
    /// Q of the mean action for `rows` of `observations`, into `out`.
    fn run(&mut self, policy: &Mlp, q: &Mlp, action_dim: usize, observations: &Matrix, rows: std::ops::Range<usize>, out: &mut [f32]) {
        let cols = observations.cols;
        let n = rows.len();
        self.observations.resize(n, cols);
        self.observations.data.copy_from_slice(&observations.data[rows.start * cols..rows.end * cols]);
        policy.predict(&self.observations, None, &mut self.policy_out, &mut self.tape);
        self.q_in.resize(n, cols + action_dim);
        let q_rows = self.q_in.data.chunks_exact_mut(cols + action_dim);
        let obs_rows = self.observations.data.chunks_exact(cols);
        for ((q_row, obs), pi) in q_rows.zip(obs_rows).zip(self.policy_out.data.chunks_exact(policy.output_dim())) {
            q_row[..cols].copy_from_slice(obs);
            for (a, &mean) in q_row[cols..].iter_mut().zip(&pi[..action_dim]) {
                *a = mean.tanh();
            }
        }
        q.predict(&self.q_in, None, &mut self.q_out, &mut self.tape);
        out.copy_from_slice(&self.q_out.data);
    }
}
