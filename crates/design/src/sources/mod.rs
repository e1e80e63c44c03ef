//! Design-uncertainty sources: for candidate designs and start states, μ(ξ) and σ(ξ).
//!
//! A method is a source plus two objectives and a schedule ([`crate::SelectionParams`]); adding
//! one adds a source here and never touches the loop.

mod deterministic_q;
mod ensemble;
mod passes;
mod q_prime;
mod start_state_variance;

pub use deterministic_q::{DeterministicQ, PolicyQ, PolicyQError, QFunction};
pub use ensemble::Ensemble;
pub use passes::mean_and_std;
pub use q_prime::QPrime;
pub use start_state_variance::StartStateVariance;

use coadapt_nn::Matrix;
use rand_chacha::ChaCha8Rng;

/// Answers, for a batch of candidate designs and a batch of start states: μ(ξ) and σ(ξ).
pub trait Uncertainty {
    /// Name in configs and logs, kebab-case (e.g. `"deterministic-q"`).
    fn name(&self) -> &'static str;

    /// Writes one μ and one σ per row of `designs` into `mu` and `sigma` (replacing their
    /// contents).
    ///
    /// - `designs`: candidates × design_dim.
    /// - `states`: n ≥ 1 start states, full observations whose last design_dim columns are ξ;
    ///   the source replaces that part by each candidate (see [`substitute_designs`]).
    /// - `rng`: whatever the source samples (dropout masks, policy actions).
    fn estimate(&mut self, designs: &Matrix, states: &Matrix, rng: &mut ChaCha8Rng, mu: &mut Vec<f32>, sigma: &mut Vec<f32>);
}

/// Fills `rows` with every (candidate, state) pair: row `c · n + s` is state `s` with its last
/// `designs.cols` columns replaced by candidate `c`. Candidate-major, so each candidate's n rows
/// are contiguous and a per-candidate mean is a chunked reduction.
///
/// # Panics
/// If the states are narrower than the designs (a programmer error; selection checks shapes).
pub fn substitute_designs(designs: &Matrix, states: &Matrix, rows: &mut Matrix) {
    assert!(designs.cols <= states.cols, "states ({} cols) must end with the design ({} cols)", states.cols, designs.cols);
    let xi_at = states.cols - designs.cols;
    rows.resize(designs.rows * states.rows, states.cols);
    let mut out = rows.data.chunks_exact_mut(states.cols);
    for xi in designs.data.chunks_exact(designs.cols) {
        for (state, row) in states.data.chunks_exact(states.cols).zip(&mut out) {
            row[..xi_at].copy_from_slice(&state[..xi_at]);
            row[xi_at..].copy_from_slice(xi);
        }
    }
}
