//! The start-state-variance source: σ is the spread of Q over the start states, each state's
//! Q averaged over A sampled policy actions.

use coadapt_design::{StartStateVariance, Uncertainty};
use coadapt_nn::{Matrix, Mlp, MlpSpec};
use coadapt_sac::Policy;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const ROBOT: usize = 4;
const DESIGN: usize = 2;
const ACT: usize = 2;

/// A random policy (wide log-std range) and a random Q with a large output layer, so that Q
/// depends visibly on the state and the action.
fn nets() -> (Policy, Mlp) {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let policy = Policy::new(ROBOT + DESIGN, ACT, vec![16], 0.1, 0.5, &mut rng);
    let spec = MlpSpec { input: ROBOT + DESIGN + ACT, hidden: vec![32, 32], output: 1, hidden_bias: 0.1, last_init: 1.0 };
    (policy, Mlp::new(&spec, &mut rng))
}

/// `n` start states: the robot part spread by `spread` around 0.3, the design part anything
/// (the source replaces it).
fn states(n: usize, spread: f32, rng: &mut ChaCha8Rng) -> Matrix {
    let data = (0..n * (ROBOT + DESIGN)).map(|_| 0.3 + spread * rng.random_range(-1.0f32..1.0)).collect();
    Matrix::from_vec(n, ROBOT + DESIGN, data)
}

fn sigma(source: &mut StartStateVariance<'_>, states: &Matrix, seed: u64) -> f32 {
    let designs = Matrix::from_vec(1, DESIGN, vec![1.0, 1.2]);
    let (mut mu, mut sigma) = (Vec::new(), Vec::new());
    source.estimate(&designs, states, &mut ChaCha8Rng::seed_from_u64(seed), &mut mu, &mut sigma);
    assert!(mu[0].is_finite() && sigma[0].is_finite());
    sigma[0]
}

/// Spread-out start states give a larger σ than one state repeated, whose σ comes from the
/// action sampling only and shrinks as A grows (about 1/√A).
#[test]
fn sigma_measures_the_spread_over_start_states() {
    let (policy, q) = nets();
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let spread = states(64, 1.0, &mut rng);
    let one = Matrix::from_vec(64, ROBOT + DESIGN, spread.row(0).repeat(64));
    let mut a50 = StartStateVariance::new(&policy, &q, 50).unwrap();
    let (s_spread, s_one) = (sigma(&mut a50, &spread, 3), sigma(&mut a50, &one, 3));
    assert!(s_spread > 5.0 * s_one, "spread {s_spread} vs one state {s_one}");
    let mut a1 = StartStateVariance::new(&policy, &q, 1).unwrap();
    let s_one_a1 = sigma(&mut a1, &one, 3);
    assert!(s_one_a1 > 3.0 * s_one, "A = 1: {s_one_a1}, A = 50: {s_one}");
}

/// μ, σ per candidate are the mean and std of that candidate's per-state values, and the
/// candidates are independent of each other's presence in the batch (same stream: same draws).
#[test]
fn mu_and_sigma_are_the_per_state_mean_and_std() {
    let (policy, q) = nets();
    let states = states(16, 0.8, &mut ChaCha8Rng::seed_from_u64(4));
    let designs = Matrix::from_vec(2, DESIGN, vec![0.9, 1.1, 1.6, 0.7]);
    let mut source = StartStateVariance::new(&policy, &q, 8).unwrap();
    let (mut mu, mut sigma) = (Vec::new(), Vec::new());
    source.estimate(&designs, &states, &mut ChaCha8Rng::seed_from_u64(5), &mut mu, &mut sigma);
    let values = source.state_values(&designs, &states, &mut ChaCha8Rng::seed_from_u64(5)).to_vec();
    for c in 0..2 {
        let v = &values[c * 16..(c + 1) * 16];
        let m = v.iter().sum::<f32>() / 16.0;
        let s = (v.iter().map(|x| (x - m).powi(2)).sum::<f32>() / 16.0).sqrt();
        assert!((mu[c] - m).abs() < 1e-4 * m.abs().max(1.0) && (sigma[c] - s).abs() < 1e-4 * s.max(1.0), "candidate {c}");
    }
    assert_ne!(mu[0], mu[1], "the design part of the states was replaced");
    assert!(StartStateVariance::new(&policy, &q, 0).is_err(), "A = 0 is refused");
}

/// Regression (issue 10 §2): the policy-action noise was drawn per (candidate, state, action)
/// row, so two candidates were compared on different draws and a candidate's estimate changed
/// with its position in the swarm. The noise is now one ε per (state, action), shared by every
/// candidate (common random numbers): a candidate's μ and σ do not depend on the others in the
/// batch, and the same stream gives the same estimate.
#[test]
fn every_candidate_is_scored_on_the_same_action_draws() {
    let (policy, q) = nets();
    let states = states(16, 0.8, &mut ChaCha8Rng::seed_from_u64(6));
    let xi = [1.3, 0.9];
    let mut source = StartStateVariance::new(&policy, &q, 8).unwrap();
    let estimate = |source: &mut StartStateVariance<'_>, designs: Vec<f32>| {
        let (mut mu, mut sigma) = (Vec::new(), Vec::new());
        let designs = Matrix::from_vec(designs.len() / DESIGN, DESIGN, designs);
        source.estimate(&designs, &states, &mut ChaCha8Rng::seed_from_u64(7), &mut mu, &mut sigma);
        (mu, sigma)
    };
    let (alone_mu, alone_sigma) = estimate(&mut source, xi.to_vec());
    let (mu, sigma) = estimate(&mut source, [vec![0.8, 1.9, 1.5, 1.5], xi.to_vec()].concat());
    // Equal up to the GEMM's rounding, which depends on the batch's row count; other draws
    // would move σ by ~1/√A of itself.
    let close = |a: f32, b: f32| (a - b).abs() <= 1e-5 * b.abs().max(1e-3);
    assert!(
        close(mu[2], alone_mu[0]) && close(sigma[2], alone_sigma[0]),
        "third of three {:?} vs alone {:?}",
        (mu[2], sigma[2]),
        (alone_mu[0], alone_sigma[0])
    );
}
