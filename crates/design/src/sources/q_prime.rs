//! Q′ with Monte-Carlo dropout (the seed's Eq. 3.4/3.5): T passes, each ONE posterior sample.
//! The rates are Q′'s: one p for every dropped layer, or the per-layer rates concrete dropout
//! learned.

use super::passes::{MeanActionRows, check_nets, extend_state_means, mean_std};
use super::{PolicyQError, Uncertainty, substitute_designs};
use coadapt_nn::{DropoutMasks, DropoutRates, Matrix, Mlp, Tape};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// μ(ξ), σ(ξ) from Q′'s dropout posterior. In each of the T passes one dropout mask is drawn
/// and shared by every (candidate, state) row, so a pass is one network drawn from the
/// posterior; the pass value of a candidate is the mean of Q′(s, tanh(mean π_pop(s, ξ)), ξ)
/// over the n start states. μ is the mean of the T pass values, σ their (population) standard
/// deviation. The policy runs once per row, not T times.
pub struct QPrime<'a> {
    policy: &'a Mlp,
    q: &'a Mlp,
    action_dim: usize,
    dropout: DropoutRates,
    passes: usize,
    observations: Matrix,
    rows: MeanActionRows,
    masks: Option<DropoutMasks>,
    q_out: Matrix,
    tape: Tape,
    pass_values: Vec<f32>,
}

impl<'a> QPrime<'a> {
    /// `policy` (π_pop: mean ++ log-std outputs), `q` (Q′ over observation ++ action), the
    /// dropout Q′ was trained with (a [`coadapt_nn::DropoutSpec`] or per-layer rates), and
    /// T = `passes` (at least 1).
    pub fn new(
        policy: &'a Mlp,
        q: &'a Mlp,
        action_dim: usize,
        dropout: impl Into<DropoutRates>,
        passes: usize,
    ) -> Result<Self, PolicyQError> {
        check_nets(policy, q, action_dim)?;
        let dropout = dropout.into();
        if let Some(p) = dropout.invalid() {
            return Err(PolicyQError::DropoutP(p));
        }
        if !dropout.fits(q) {
            return Err(PolicyQError::DropoutLayers { hidden: q.layers().len() - 1 });
        }
        if passes == 0 {
            return Err(PolicyQError::NoPasses);
        }
        Ok(Self {
            policy,
            q,
            action_dim,
            dropout,
            passes,
            observations: Matrix::default(),
            rows: MeanActionRows::default(),
            masks: None,
            q_out: Matrix::default(),
            tape: Tape::new(),
            pass_values: Vec::new(),
        })
    }
}

impl Uncertainty for QPrime<'_> {
    fn name(&self) -> &'static str {
        "q-prime"
    }

    fn estimate(&mut self, designs: &Matrix, states: &Matrix, rng: &mut ChaCha8Rng, mu: &mut Vec<f32>, sigma: &mut Vec<f32>) {
        substitute_designs(designs, states, &mut self.observations);
        self.rows.fill(self.policy, self.action_dim, &self.observations);
        self.pass_values.clear();
        for _ in 0..self.passes {
            // Allocated from a fixed stream (the caller's `rng` sees only the per-pass draws).
            let masks =
                self.masks.get_or_insert_with(|| DropoutMasks::sample_rates(&self.dropout, self.q, 1, &mut ChaCha8Rng::seed_from_u64(0)));
            masks.resample_rates(&self.dropout, self.q, 1, rng);
            self.q.predict_par(&self.rows.q_in, Some(&*masks), &mut self.q_out, &mut self.tape);
            extend_state_means(&self.q_out.data, states.rows, &mut self.pass_values);
        }
        mean_std(&self.pass_values, designs.rows, mu, sigma);
    }
}
