//! The uncertainty sources on a toy 1-D regression with a gap in the data, learnt by the real
//! critics of coadapt-sac: the "design" is the input x itself (observation = [x], whose last
//! column is the design), the policy's mean action is exactly 0, and every transition is
//! terminal, so the soft Bellman target is the reward y(x) and Q′/the ensemble regress y(x).

use coadapt_design::{Ensemble, PolicyQError, QPrime, Uncertainty};
use coadapt_nn::{ConcreteSpec, DropoutMasks, DropoutRates, DropoutSpec, Matrix, Mlp, MlpSpec, Tape};
use coadapt_params::Check;
use coadapt_sac::{
    Batch, EnsembleCritics, EnsembleParams, EnsembleRole, MemberData, Policy, PolicyCritic, QPrimeCritic, QPrimeParams, SacParams,
};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// The regressed function.
fn y(x: f32) -> f32 {
    (2.0 * x).sin() + 0.5 * x
}

/// Training inputs: [-2, -0.75] ∪ [0.75, 2], or all of [-2, 2] with `fill_gap`.
fn data(fill_gap: bool) -> Vec<f32> {
    let grid = (0..=80).map(|i| -2.0 + 4.0 * i as f32 / 80.0);
    grid.filter(|x| fill_gap || x.abs() >= 0.75).collect()
}

/// A policy whose mean (and log-std) output is exactly 0: its last layer is all zeros.
fn zero_policy(rng: &mut ChaCha8Rng) -> Policy {
    Policy::new(1, 1, vec![8], 0.1, 0.0, rng)
}

fn sac_params() -> coadapt_params::Valid<SacParams> {
    SacParams { q_hidden: vec![64, 64], q_lr: 1e-3, discount: 0.0, ..SacParams::default() }.check().unwrap()
}

/// A batch of 64 points drawn from `xs`, all terminal, action 0, reward y(x).
fn batch(xs: &[f32], rng: &mut ChaCha8Rng) -> Batch {
    let x: Vec<f32> = (0..64).map(|_| xs[rng.random_range(0..xs.len())]).collect();
    Batch {
        obs: Matrix::from_vec(64, 1, x.clone()),
        actions: Matrix::zeros(64, 1),
        rewards: x.iter().map(|&x| y(x)).collect(),
        next_obs: Matrix::from_vec(64, 1, x),
        terminals: vec![1.0; 64],
    }
}

fn q_prime(p: f32, xs: &[f32], updates: usize, seed: u64) -> (Policy, QPrimeCritic) {
    trained_q_prime(QPrimeParams { p, ..QPrimeParams::default() }, xs, updates, seed)
}

fn trained_q_prime(params: QPrimeParams, xs: &[f32], updates: usize, seed: u64) -> (Policy, QPrimeCritic) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let policy = zero_policy(&mut rng);
    let params = params.check().unwrap();
    let mut q = QPrimeCritic::new(&params, &sac_params(), 1, 1, &mut rng);
    for _ in 0..updates {
        q.update(&batch(xs, &mut rng), &policy, &mut rng);
    }
    (policy, q)
}

fn ensemble(xs: &[f32], updates: usize, seed: u64) -> (Policy, EnsembleCritics, ChaCha8Rng) {
    trained_ensemble(EnsembleParams { members: 3, ..Default::default() }, xs, updates, seed)
}

fn trained_ensemble(params: EnsembleParams, xs: &[f32], updates: usize, seed: u64) -> (Policy, EnsembleCritics, ChaCha8Rng) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let policy = zero_policy(&mut rng);
    let params = params.check().unwrap();
    let mut e = EnsembleCritics::new(&params, &sac_params(), 1, 1, &mut rng);
    train_more(&mut e, &policy, xs, updates, &mut rng);
    (policy, e, rng)
}

fn train_more(e: &mut EnsembleCritics, policy: &Policy, xs: &[f32], updates: usize, rng: &mut ChaCha8Rng) {
    for _ in 0..updates {
        e.update(&batch(xs, rng), policy, rng);
    }
}

/// The randomised-prior ensemble of the comparison (`configs/ensemble-prior.toml`): K = 5,
/// β = 3, bootstrap p = 0.5, beside SAC's twin Q.
fn prior_params() -> EnsembleParams {
    EnsembleParams {
        members: 5,
        role: EnsembleRole::Beside,
        policy_critic: PolicyCritic::TwinQ,
        prior_scale: 3.0,
        data: MemberData::Bootstrap { p: 0.5 },
    }
}

fn ensemble_sigma(e: &EnsembleCritics, policy: &Policy, xs: &[f32]) -> Vec<f32> {
    sigma_at(&mut Ensemble::new(&policy.net, e.members().collect(), 1).unwrap(), xs)
}

/// σ of the source at each x (one start state: the observation is replaced by x anyway).
fn sigma_at(source: &mut dyn Uncertainty, xs: &[f32]) -> Vec<f32> {
    let designs = Matrix::from_vec(xs.len(), 1, xs.to_vec());
    let (mut mu, mut sigma) = (Vec::new(), Vec::new());
    source.estimate(&designs, &Matrix::zeros(1, 1), &mut ChaCha8Rng::seed_from_u64(9), &mut mu, &mut sigma);
    assert!(mu.iter().chain(&sigma).all(|v| v.is_finite()));
    sigma
}

fn mean(v: &[f32]) -> f32 {
    v.iter().sum::<f32>() / v.len() as f32
}

const GAP: [f32; 3] = [-0.25, 0.0, 0.25];
const ON_DATA: [f32; 6] = [-1.75, -1.25, -1.0, 1.0, 1.25, 1.75];

fn q_prime_sigma(q: &QPrimeCritic, policy: &Policy, xs: &[f32]) -> Vec<f32> {
    let mut source = QPrime::new(&policy.net, q.net(), 1, q.dropout(), 100).unwrap();
    sigma_at(&mut source, xs)
}

#[test]
fn mc_dropout_sigma_is_larger_in_the_gap_than_on_the_data() {
    let (policy, q) = q_prime(0.2, &data(false), 3000, 1);
    let (gap, on) = (mean(&q_prime_sigma(&q, &policy, &GAP)), mean(&q_prime_sigma(&q, &policy, &ON_DATA)));
    assert!(gap > 1.5 * on, "σ in the gap {gap} vs on the data {on}");
}

#[test]
fn mc_dropout_sigma_in_the_gap_shrinks_when_the_gap_is_filled() {
    let (policy, gapped) = q_prime(0.2, &data(false), 3000, 2);
    let (_, filled) = q_prime(0.2, &data(true), 3000, 2);
    let (before, after) = (mean(&q_prime_sigma(&gapped, &policy, &GAP)), mean(&q_prime_sigma(&filled, &policy, &GAP)));
    assert!(after < 0.8 * before, "σ in the gap: {before} without data there, {after} with");
}

/// Concrete dropout's Q′: the source reads the learned per-layer rates, and its σ still
/// separates the gap from the data.
#[test]
fn concrete_q_prime_sigma_is_larger_in_the_gap_than_on_the_data() {
    let params = QPrimeParams { p: 0.2, concrete: Some(ConcreteSpec::default()), ..QPrimeParams::default() };
    let (policy, q) = trained_q_prime(params, &data(false), 3000, 1);
    let rates = q.rates().unwrap();
    assert!(rates.iter().all(|r| r.1 > 0.0 && r.1 < 1.0 && (r.1 - 0.2).abs() > 1e-3), "{rates:?}");
    assert_eq!(q.dropout(), DropoutRates::PerLayer(rates.iter().map(|r| Some(r.1)).collect()));
    let (gap, on) = (mean(&q_prime_sigma(&q, &policy, &GAP)), mean(&q_prime_sigma(&q, &policy, &ON_DATA)));
    assert!(gap > 1.5 * on, "σ in the gap {gap} vs on the data {on} (rates {rates:?})");
}

#[test]
fn p_zero_gives_sigma_exactly_zero() {
    let (policy, q) = q_prime(0.0, &data(false), 300, 3);
    let sigma = q_prime_sigma(&q, &policy, &[-1.5, -0.3, 0.0, 0.7, 1.9]);
    assert!(sigma.iter().all(|&s| s == 0.0), "{sigma:?}");
}

#[test]
fn ensemble_sigma_is_larger_in_the_gap_than_on_the_data() {
    let (policy, e, _) = ensemble(&data(false), 3000, 4);
    let mut source = Ensemble::new(&policy.net, e.members().collect(), 1).unwrap();
    let (gap, on) = (mean(&sigma_at(&mut source, &GAP)), mean(&sigma_at(&mut source, &ON_DATA)));
    assert!(gap > 1.5 * on, "σ in the gap {gap} vs on the data {on}");
}

#[test]
fn identical_ensemble_members_give_sigma_exactly_zero() {
    let (policy, e, _) = ensemble(&data(false), 100, 5);
    let first = e.members().next().unwrap();
    let mut source = Ensemble::new(&policy.net, vec![first; 3], 1).unwrap();
    let sigma = sigma_at(&mut source, &[-1.5, -0.3, 0.0, 0.7, 1.9]);
    assert!(sigma.iter().all(|&s| s == 0.0), "{sigma:?}");
}

/// Osband et al.'s claim, the reason the randomised-prior ensemble exists: its σ is an
/// uncertainty that data removes. The same members, trained on with the gap filled, lose most
/// of their spread there, while it stays where it was on the data.
#[test]
fn prior_ensemble_sigma_falls_where_data_is_added() {
    let (policy, mut e, mut rng) = trained_ensemble(prior_params(), &data(false), 2000, 6);
    let before = mean(&ensemble_sigma(&e, &policy, &GAP));
    let on_before = mean(&ensemble_sigma(&e, &policy, &ON_DATA));
    train_more(&mut e, &policy, &data(true), 2000, &mut rng);
    let after = mean(&ensemble_sigma(&e, &policy, &GAP));
    assert!(after < 0.5 * before, "σ in the gap: {before} before data there, {after} after");
    assert!(before > 2.0 * on_before, "σ in the gap {before} vs on the data {on_before}");
}

/// Away from the data the members keep their own priors, so σ grows with the distance to the
/// nearest training input (data on [-2, -0.75] ∪ [0.75, 2]; points 0.5, 1.5 and 3 beyond 2).
#[test]
fn prior_ensemble_sigma_grows_with_distance_from_the_data() {
    let (policy, e, _) = trained_ensemble(prior_params(), &data(false), 2000, 7);
    let sigma = ensemble_sigma(&e, &policy, &[1.5, 2.5, 3.5, 5.0]);
    assert!(sigma.windows(2).all(|w| w[0] < w[1]), "σ at distance 0, 0.5, 1.5, 3 from the data: {sigma:?}");
    assert!(sigma[3] > 4.0 * sigma[0], "{sigma:?}");
}

/// A prior is drawn once and never trained: updates leave it bit for bit as drawn, and a
/// member's value is its net plus β times its prior.
#[test]
fn priors_are_fixed_and_added_with_their_scale() {
    let (policy, e0, _) = trained_ensemble(prior_params(), &data(false), 0, 8);
    let (_, e, _) = trained_ensemble(prior_params(), &data(false), 50, 8);
    for (m0, m) in e0.members().zip(e.members()) {
        let ((p0, b0), (p, b)) = (m0.prior.unwrap(), m.prior.unwrap());
        assert_eq!((p0, b0), (p, b));
        assert_ne!(m0.net, m.net, "the nets train");
    }
    let x = Matrix::from_vec(2, 2, vec![0.3, 0.0, -1.0, 0.0]);
    let (mut out, mut tape) = (Matrix::default(), Tape::new());
    let member = e.members().next().unwrap();
    let (prior, beta) = member.prior.unwrap();
    member.net.predict(&x, None, &mut out, &mut tape);
    let f = out.data.clone();
    prior.predict(&x, None, &mut out, &mut tape);
    let q: Vec<f32> = f.iter().zip(&out.data).map(|(f, p)| f + beta * p).collect();
    let single = Ensemble::new(&policy.net, vec![member], 1).unwrap();
    let mut single = single;
    let (mut mu, mut sigma) = (Vec::new(), Vec::new());
    single.estimate(&Matrix::from_vec(2, 1, vec![0.3, -1.0]), &Matrix::zeros(1, 1), &mut ChaCha8Rng::seed_from_u64(0), &mut mu, &mut sigma);
    for (a, b) in mu.iter().zip(&q) {
        assert!((a - b).abs() <= 1e-5 * b.abs().max(1.0), "μ {mu:?} vs f + βp {q:?}");
    }
}

/// Eq. 3.4/3.5 on a net with a 3-D design: each pass draws ONE mask for every candidate and
/// state, so recomputing every candidate on its own with the same masks gives the same pass
/// values; μ and σ are their mean and population std.
#[test]
fn each_q_prime_pass_shares_one_mask_across_candidates_and_states() {
    shares_one_mask_per_pass(DropoutSpec { p: 0.3, last_hidden: true }.into());
}

/// The same with per-layer rates (what concrete dropout learns): each layer's p drives its mask.
#[test]
fn each_q_prime_pass_with_per_layer_rates_shares_one_mask_across_candidates_and_states() {
    shares_one_mask_per_pass(DropoutRates::PerLayer(vec![Some(0.1), Some(0.45)]));
}

fn shares_one_mask_per_pass(spec: DropoutRates) {
    let (obs, act, design) = (5, 2, 3);
    let mut rng = ChaCha8Rng::seed_from_u64(6);
    let policy = Mlp::new(&MlpSpec::rlkit(obs, vec![16, 16], 2 * act), &mut rng);
    let q = Mlp::new(&MlpSpec { last_init: 0.5, ..MlpSpec::rlkit(obs + act, vec![32, 32], 1) }, &mut rng);
    let states = Matrix::from_vec(4, obs, (0..4 * obs).map(|_| rng.random_range(-1.0..1.0)).collect());
    let designs = Matrix::from_vec(6, design, (0..6 * design).map(|_| rng.random_range(0.5..1.5)).collect());
    let passes = 4;
    let (mut mu, mut sigma) = (Vec::new(), Vec::new());
    let seed_rng = ChaCha8Rng::seed_from_u64(7);
    QPrime::new(&policy, &q, act, spec.clone(), passes).unwrap().estimate(&designs, &states, &mut seed_rng.clone(), &mut mu, &mut sigma);

    // The same draws: one mask set per pass from the caller's stream.
    let mut r = seed_rng;
    let mut masks = DropoutMasks::sample_rates(&spec, &q, 1, &mut ChaCha8Rng::seed_from_u64(123));
    let mut pass_values = vec![vec![0.0f64; designs.rows]; passes];
    let mut tape = Tape::new();
    for values in &mut pass_values {
        masks.resample_rates(&spec, &q, 1, &mut r);
        for (c, value) in values.iter_mut().enumerate() {
            for s in 0..states.rows {
                let mut o = states.row(s).to_vec();
                o[obs - design..].copy_from_slice(designs.row(c));
                let mut pi = Matrix::default();
                policy.predict(&Matrix::from_vec(1, obs, o.clone()), None, &mut pi, &mut tape);
                o.extend(pi.data[..act].iter().map(|m| m.tanh()));
                let mut out = Matrix::default();
                q.predict(&Matrix::from_vec(1, obs + act, o), Some(&masks), &mut out, &mut tape);
                *value += f64::from(out.data[0]) / states.rows as f64;
            }
        }
    }
    for c in 0..designs.rows {
        let v: Vec<f64> = pass_values.iter().map(|p| p[c]).collect();
        let m = v.iter().sum::<f64>() / passes as f64;
        let sd = (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / passes as f64).sqrt();
        assert!((f64::from(mu[c]) - m).abs() < 1e-4, "μ[{c}] = {} vs {m}", mu[c]);
        assert!((f64::from(sigma[c]) - sd).abs() < 1e-4, "σ[{c}] = {} vs {sd}", sigma[c]);
        assert!(sd > 1e-3, "the passes must differ for this test to mean anything");
    }
}

#[test]
fn per_layer_rates_for_another_net_or_outside_the_unit_interval_are_refused() {
    let mut rng = ChaCha8Rng::seed_from_u64(8);
    let policy = Mlp::new(&MlpSpec::rlkit(3, vec![8], 2), &mut rng);
    let q = Mlp::new(&MlpSpec::rlkit(4, vec![8, 8], 1), &mut rng);
    let source = |rates: Vec<Option<f32>>| QPrime::new(&policy, &q, 1, DropoutRates::PerLayer(rates), 4).err();
    assert_eq!(source(vec![Some(0.1)]), Some(PolicyQError::DropoutLayers { hidden: 2 }));
    assert_eq!(source(vec![Some(1.0), None]), Some(PolicyQError::DropoutP(1.0)));
    assert_eq!(source(vec![Some(0.1), None]), None);
}
