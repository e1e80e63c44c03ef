//! The Q-ensemble source (the seed's §3.3): the members' disagreement is σ.

use super::passes::{MeanActionRows, check_nets, extend_state_means, mean_std};
use super::{PolicyQError, Uncertainty, substitute_designs};
use coadapt_nn::{Matrix, Mlp, Tape};
use rand_chacha::ChaCha8Rng;

/// μ(ξ) = mean over the N members of each member's mean over the start states of
/// Q_k(s, tanh(mean π_pop(s, ξ)), ξ); σ(ξ) = the (population) standard deviation of those N
/// means. The policy runs once per row, shared by the members.
pub struct Ensemble<'a> {
    policy: &'a Mlp,
    members: Vec<&'a Mlp>,
    action_dim: usize,
    observations: Matrix,
    rows: MeanActionRows,
    q_out: Matrix,
    tape: Tape,
    member_values: Vec<f32>,
}

impl<'a> Ensemble<'a> {
    /// `policy` (π_pop) and the member critics (at least one, each over observation ++ action).
    pub fn new(policy: &'a Mlp, members: Vec<&'a Mlp>, action_dim: usize) -> Result<Self, PolicyQError> {
        if members.is_empty() {
            return Err(PolicyQError::NoMembers);
        }
        for q in &members {
            check_nets(policy, q, action_dim)?;
        }
        Ok(Self {
            policy,
            members,
            action_dim,
            observations: Matrix::default(),
            rows: MeanActionRows::default(),
            q_out: Matrix::default(),
            tape: Tape::new(),
            member_values: Vec::new(),
        })
    }
}

impl Uncertainty for Ensemble<'_> {
    fn name(&self) -> &'static str {
        "ensemble"
    }

    fn estimate(&mut self, designs: &Matrix, states: &Matrix, _rng: &mut ChaCha8Rng, mu: &mut Vec<f32>, sigma: &mut Vec<f32>) {
        substitute_designs(designs, states, &mut self.observations);
        self.rows.fill(self.policy, self.action_dim, &self.observations);
        self.member_values.clear();
        for q in &self.members {
            q.predict_par(&self.rows.q_in, None, &mut self.q_out, &mut self.tape);
            extend_state_means(&self.q_out.data, states.rows, &mut self.member_values);
        }
        mean_std(&self.member_values, designs.rows, mu, sigma);
    }
}
