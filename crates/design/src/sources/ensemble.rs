//! The Q-ensemble source (the seed's §3.3, and Osband et al.'s randomised priors where the
//! members have them): the members' disagreement is σ.

use super::passes::{MeanActionRows, check_nets, extend_state_means, mean_std};
use super::{PolicyQError, Uncertainty, substitute_designs};
use coadapt_nn::{Matrix, Mlp, Tape};
use coadapt_sac::EnsembleMember;
use rand_chacha::ChaCha8Rng;

/// μ(ξ) = mean over the N members of each member's mean over the start states of
/// Q_k(s, tanh(mean π_pop(s, ξ)), ξ); σ(ξ) = the (population) standard deviation of those N
/// means. A member with a prior is Q_k = f_k + β·p_k. The policy runs once per row, shared by
/// the members.
pub struct Ensemble<'a> {
    policy: &'a Mlp,
    members: Vec<EnsembleMember<'a>>,
    action_dim: usize,
    observations: Matrix,
    rows: MeanActionRows,
    q_out: Matrix,
    prior_out: Matrix,
    tape: Tape,
    member_values: Vec<f32>,
}

impl<'a> Ensemble<'a> {
    /// `policy` (π_pop) and the members (at least one; each net and prior over observation ++
    /// action).
    pub fn new(policy: &'a Mlp, members: Vec<EnsembleMember<'a>>, action_dim: usize) -> Result<Self, PolicyQError> {
        if members.is_empty() {
            return Err(PolicyQError::NoMembers);
        }
        for m in &members {
            check_nets(policy, m.net, action_dim)?;
            m.prior.map_or(Ok(()), |(prior, _)| check_nets(policy, prior, action_dim))?;
        }
        Ok(Self {
            policy,
            members,
            action_dim,
            observations: Matrix::default(),
            rows: MeanActionRows::default(),
            q_out: Matrix::default(),
            prior_out: Matrix::default(),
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
        for m in &self.members {
            m.net.predict_par(&self.rows.q_in, None, &mut self.q_out, &mut self.tape);
            if let Some((prior, beta)) = m.prior {
                prior.predict_par(&self.rows.q_in, None, &mut self.prior_out, &mut self.tape);
                self.q_out.data.iter_mut().zip(&self.prior_out.data).for_each(|(q, p)| *q += beta * p);
            }
            extend_state_means(&self.q_out.data, states.rows, &mut self.member_values);
        }
        mean_std(&self.member_values, designs.rows, mu, sigma);
    }
}
