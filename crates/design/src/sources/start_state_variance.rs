//! The start-state-variance heuristic (the seed's §4.2): the spread of Q_pop over the start
//! states, taken as a proxy for how uncertain the critic is about a design.

use super::passes::{check_nets, extend_state_means, mean_and_std};
use super::{PolicyQError, Uncertainty, substitute_designs};
use coadapt_nn::{Matrix, Mlp, Tape};
use coadapt_sac::Policy;
use coadapt_sac::loss::q_input;
use coadapt_sac::policy::{fill_normal, squash};
use rand_chacha::ChaCha8Rng;

/// μ(ξ), σ(ξ) over the n start states: for each state s, Q̄(s, ξ) is the mean of
/// Q_pop1(s, a_k, ξ) over A actions a_k ~ π_pop(·|s, ξ); μ is the mean of Q̄ over the states and
/// σ their (population) standard deviation. The policy network runs once per (candidate,
/// state) row; only its A samples differ.
pub struct StartStateVariance<'a> {
    policy: &'a Policy,
    q: &'a Mlp,
    actions: usize,
    observations: Matrix,
    policy_out: Matrix,
    repeated_out: Matrix,
    repeated_obs: Matrix,
    state_noise: Matrix,
    noise: Matrix,
    sampled: Matrix,
    log_prob: Vec<f32>,
    q_in: Matrix,
    q_out: Matrix,
    tape: Tape,
    state_values: Vec<f32>,
}

impl<'a> StartStateVariance<'a> {
    /// π_pop, Q_pop1 and A = `actions` (at least 1) sampled actions per state.
    pub fn new(policy: &'a Policy, q: &'a Mlp, actions: usize) -> Result<Self, PolicyQError> {
        check_nets(&policy.net, q, policy.act_dim())?;
        if actions == 0 {
            return Err(PolicyQError::NoActions);
        }
        Ok(Self {
            policy,
            q,
            actions,
            observations: Matrix::default(),
            policy_out: Matrix::default(),
            repeated_out: Matrix::default(),
            repeated_obs: Matrix::default(),
            state_noise: Matrix::default(),
            noise: Matrix::default(),
            sampled: Matrix::default(),
            log_prob: Vec::new(),
            q_in: Matrix::default(),
            q_out: Matrix::default(),
            tape: Tape::new(),
            state_values: Vec::new(),
        })
    }

    /// Q̄(s, ξ) for every (candidate, state) row of `designs` × `states`, candidate-major.
    pub fn state_values(&mut self, designs: &Matrix, states: &Matrix, rng: &mut ChaCha8Rng) -> &[f32] {
        substitute_designs(designs, states, &mut self.observations);
        self.policy.net.predict_par(&self.observations, None, &mut self.policy_out, &mut self.tape);
        repeat_rows(&self.policy_out, self.actions, &mut self.repeated_out);
        repeat_rows(&self.observations, self.actions, &mut self.repeated_obs);
        // One ε per (state, action sample), the same for every candidate: candidates are then
        // compared on common random numbers, and a replayed stream replays the estimate.
        fill_normal(&mut self.state_noise, states.rows * self.actions, self.policy.act_dim(), rng);
        tile_rows(&self.state_noise, designs.rows, &mut self.noise);
        squash(&self.repeated_out, &self.noise, &mut self.sampled, &mut self.log_prob);
        q_input(&self.repeated_obs, &self.sampled, &mut self.q_in);
        self.q.predict_par(&self.q_in, None, &mut self.q_out, &mut self.tape);
        self.state_values.clear();
        extend_state_means(&self.q_out.data, self.actions, &mut self.state_values);
        &self.state_values
    }
}

impl Uncertainty for StartStateVariance<'_> {
    fn name(&self) -> &'static str {
        "start-state-variance"
    }

    fn estimate(&mut self, designs: &Matrix, states: &Matrix, rng: &mut ChaCha8Rng, mu: &mut Vec<f32>, sigma: &mut Vec<f32>) {
        let n = states.rows;
        let values = self.state_values(designs, states, rng);
        mu.clear();
        sigma.clear();
        for per_state in values.chunks_exact(n) {
            let (m, s) = mean_and_std(per_state.iter().copied());
            mu.push(m);
            sigma.push(s);
        }
    }
}

/// All of `m`, `k` times over, into `out`.
fn tile_rows(m: &Matrix, k: usize, out: &mut Matrix) {
    out.resize(m.rows * k, m.cols);
    out.data.chunks_exact_mut(m.data.len()).for_each(|d| d.copy_from_slice(&m.data));
}

/// Each row of `m` `k` times in a row, into `out`.
fn repeat_rows(m: &Matrix, k: usize, out: &mut Matrix) {
    out.resize(m.rows * k, m.cols);
    for (dst, row) in out.data.chunks_exact_mut(m.cols * k).zip(m.data.chunks_exact(m.cols)) {
        dst.chunks_exact_mut(m.cols).for_each(|d| d.copy_from_slice(row));
    }
}
