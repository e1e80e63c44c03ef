//! Q′ and the Q-ensemble as critics: they learn, their settings are validated, their target
//! updates do what the config says, and their checkpoints round-trip.

mod common;

use coadapt_nn::{ConcreteSpec, DropoutRates, from_safetensors_bytes, to_safetensors_bytes};
use coadapt_params::Check;
use coadapt_sac::{
    Batch, EnsembleCritics, EnsembleParams, EnsembleRole, MemberData, Policy, PolicyCritic, QPrimeCritic, QPrimeParams, SacParams,
    TargetUpdate,
};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

const OBS: usize = 7;
const ACT: usize = 2;

fn sac() -> coadapt_params::Valid<SacParams> {
    SacParams { q_hidden: vec![32, 32], q_lr: 1e-3, ..SacParams::default() }.check().unwrap()
}

/// [`sac`] with γ = 0: the target is the reward, fixed, so the loss on a fixed batch must fall
/// (a bootstrapped target moves as the critic learns).
fn myopic() -> coadapt_params::Valid<SacParams> {
    SacParams { discount: 0.0, ..sac().into_inner() }.check().unwrap()
}

/// A fixed batch of 128 random transitions with reward = a smooth function of (s, a), some
/// terminal, so the target mixes reward and bootstrapped value.
fn fixed_batch(rng: &mut ChaCha8Rng) -> Batch {
    let n = 128;
    common::uniform_batch(rng, n, (OBS, ACT), |obs, actions, _| {
        let rewards = (0..n).map(|i| obs.row(i)[0] + 0.5 * actions.row(i)[1]).collect();
        (rewards, (0..n).map(|i| f32::from(u8::from(i % 4 == 0))).collect())
    })
}

fn policy(rng: &mut ChaCha8Rng) -> Policy {
    Policy::new(OBS, ACT, vec![16, 16], 0.1, 1e-3, rng)
}

fn mean(v: &[f32]) -> f32 {
    v.iter().sum::<f32>() / v.len() as f32
}

#[test]
fn q_prime_training_reduces_its_loss_on_a_fixed_batch() {
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let (batch, pi) = (fixed_batch(&mut rng), policy(&mut rng));
    let params = QPrimeParams { loss_passes: 3, target_passes: 4, ..QPrimeParams::default() }.check().unwrap();
    let mut q = QPrimeCritic::new(&params, &myopic(), OBS, ACT, &mut rng);
    let losses: Vec<f32> = (0..1000).map(|_| q.update(&batch, &pi, &mut rng)).collect();
    assert!(losses.iter().all(|l| l.is_finite()));
    // The dropout noise (p = 0.2) keeps a floor under the loss: halving it is real learning.
    let (first, last) = (mean(&losses[..10]), mean(&losses[990..]));
    assert!(last < 0.5 * first, "loss {first} -> {last}");
    assert_eq!(q.updates(), 1000);
}

/// Q′ with concrete dropout from p = 0.2 on both hidden layers of [`sac`]'s Q nets.
fn concrete_params() -> coadapt_params::Valid<QPrimeParams> {
    QPrimeParams { p: 0.2, loss_passes: 2, target_passes: 2, concrete: Some(ConcreteSpec::default()), ..QPrimeParams::default() }
        .check()
        .unwrap()
}

/// The test at the critic: on a small regression (γ = 0, fixed batch) the learned rates
/// move from 0.2 and stay finite and strictly inside (0, 1), the loss falls, and the Bernoulli
/// passes (targets, design search) use the learned rates.
#[test]
fn concrete_q_prime_learns_its_rates_inside_the_unit_interval() {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let (batch, pi) = (fixed_batch(&mut rng), policy(&mut rng));
    let mut q = QPrimeCritic::new(&concrete_params(), &myopic(), OBS, ACT, &mut rng);
    let start = q.rates().expect("concrete dropout learns its rates");
    assert_eq!(start.iter().map(|r| r.0).collect::<Vec<_>>(), [0, 1]);
    assert!(start.iter().all(|r| (r.1 - 0.2).abs() < 1e-6), "{start:?}");
    let mut losses = Vec::new();
    for _ in 0..1000 {
        losses.push(q.update(&batch, &pi, &mut rng));
        let rates = q.rates().unwrap();
        assert!(rates.iter().all(|r| r.1.is_finite() && r.1 > 0.0 && r.1 < 1.0), "a rate left (0, 1): {rates:?}");
    }
    let rates = q.rates().unwrap();
    assert!(rates.iter().all(|r| (r.1 - 0.2).abs() > 0.02), "rates did not move: {rates:?}");
    let (first, last) = (mean(&losses[..10]), mean(&losses[990..]));
    assert!(losses.iter().all(|l| l.is_finite()) && last < 0.5 * first, "loss {first} -> {last}");
    let per_layer = rates.iter().map(|r| Some(r.1)).collect();
    assert_eq!(q.dropout(), DropoutRates::PerLayer(per_layer));
}

#[test]
fn ensemble_training_reduces_its_loss_on_a_fixed_batch() {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let (batch, pi) = (fixed_batch(&mut rng), policy(&mut rng));
    let mut e = EnsembleCritics::new(&EnsembleParams::default().check().unwrap(), &myopic(), OBS, ACT, &mut rng);
    let losses: Vec<f32> = (0..400).map(|_| e.update(&batch, &pi, &mut rng)).collect();
    let (first, last) = (mean(&losses[..10]), mean(&losses[390..]));
    assert!(last < 0.2 * first, "loss {first} -> {last}");
    assert_eq!(e.members().len(), 3);
}

#[test]
fn a_hard_target_update_copies_every_n_steps() {
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let (batch, pi) = (fixed_batch(&mut rng), policy(&mut rng));
    let params = QPrimeParams { target_update: TargetUpdate::Hard { every: 3 }, ..QPrimeParams::default() }.check().unwrap();
    let mut q = QPrimeCritic::new(&params, &sac(), OBS, ACT, &mut rng);
    let target_of = |q: &QPrimeCritic| {
        let t = q.named_tensors();
        let bytes = to_safetensors_bytes(&t).unwrap();
        let map = from_safetensors_bytes(&bytes).unwrap();
        (map["q_prime.fc0.weight"].1.clone(), map["q_prime_target.fc0.weight"].1.clone())
    };
    for step in 1..=6 {
        q.update(&batch, &pi, &mut rng);
        let (net, target) = target_of(&q);
        assert_eq!(net == target, step % 3 == 0, "after update {step}");
    }
}

/// Saving and loading mid-training continues exactly: same next loss, bit for bit (a fresh Q′
/// must draw the same random numbers on its first update as one that has trained).
#[test]
fn checkpoints_round_trip_exactly() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let (batch, pi) = (fixed_batch(&mut rng), policy(&mut rng));
    let qp = QPrimeParams::default().check().unwrap();
    let ep = EnsembleParams { members: 2, ..Default::default() }.check().unwrap();
    let mut q = QPrimeCritic::new(&qp, &sac(), OBS, ACT, &mut rng);
    let mut e = EnsembleCritics::new(&ep, &sac(), OBS, ACT, &mut rng);
    for _ in 0..5 {
        q.update(&batch, &pi, &mut rng);
        e.update(&batch, &pi, &mut rng);
    }
    let mut tensors = q.named_tensors();
    tensors.extend(e.named_tensors());
    let map = from_safetensors_bytes(&to_safetensors_bytes(&tensors).unwrap()).unwrap();
    let mut fresh = ChaCha8Rng::seed_from_u64(99);
    let (mut q2, mut e2) = (QPrimeCritic::new(&qp, &sac(), OBS, ACT, &mut fresh), EnsembleCritics::new(&ep, &sac(), OBS, ACT, &mut fresh));
    q2.load_named(&map).unwrap();
    e2.load_named(&map).unwrap();
    assert_eq!(q2.updates(), 5);
    let (mut r1, mut r2) = (ChaCha8Rng::seed_from_u64(4), ChaCha8Rng::seed_from_u64(4));
    assert_eq!(q.update(&batch, &pi, &mut r1).to_bits(), q2.update(&batch, &pi, &mut r2).to_bits());
    assert_eq!(e.update(&batch, &pi, &mut r1).to_bits(), e2.update(&batch, &pi, &mut r2).to_bits());
}

/// A concrete Q′ checkpoint holds the logits and their Adam, and continues exactly.
#[test]
fn concrete_checkpoints_round_trip_exactly() {
    let mut rng = ChaCha8Rng::seed_from_u64(6);
    let (batch, pi) = (fixed_batch(&mut rng), policy(&mut rng));
    let params = concrete_params();
    let mut q = QPrimeCritic::new(&params, &sac(), OBS, ACT, &mut rng);
    for _ in 0..5 {
        q.update(&batch, &pi, &mut rng);
    }
    let map = from_safetensors_bytes(&to_safetensors_bytes(&q.named_tensors()).unwrap()).unwrap();
    for key in [
        "q_prime.fc0.dropout_logit",
        "q_prime.fc1.dropout_logit",
        "adam.q_prime.dropout_logit.exp_avg",
        "adam.q_prime.dropout_logit.exp_avg_sq",
        "adam.q_prime.dropout_logit.step",
    ] {
        assert!(map.contains_key(key), "{key} missing");
    }
    let mut q2 = QPrimeCritic::new(&params, &sac(), OBS, ACT, &mut ChaCha8Rng::seed_from_u64(98));
    assert_ne!(q2.rates(), q.rates());
    q2.load_named(&map).unwrap();
    assert_eq!(q2.rates(), q.rates());
    assert_eq!(q2.dropout(), q.dropout());
    let (mut r1, mut r2) = (ChaCha8Rng::seed_from_u64(7), ChaCha8Rng::seed_from_u64(7));
    for _ in 0..3 {
        assert_eq!(q.update(&batch, &pi, &mut r1).to_bits(), q2.update(&batch, &pi, &mut r2).to_bits());
    }
    assert_eq!(q2.rates(), q.rates());
    // A fixed-p checkpoint lacks the logits: loading it into a concrete Q′ fails, unchanged.
    let plain = QPrimeCritic::new(&QPrimeParams::default().check().unwrap(), &sac(), OBS, ACT, &mut rng);
    let plain_map = from_safetensors_bytes(&to_safetensors_bytes(&plain.named_tensors()).unwrap()).unwrap();
    let before = q2.rates();
    assert!(q2.load_named(&plain_map).is_err());
    assert_eq!(q2.rates(), before);
}

#[test]
fn invalid_settings_name_the_field() {
    let err = |p: QPrimeParams| p.check().expect_err("an invalid field").field;
    assert_eq!(err(QPrimeParams { p: 1.0, ..QPrimeParams::default() }), "p");
    assert_eq!(err(QPrimeParams { p: -0.1, ..QPrimeParams::default() }), "p");
    assert_eq!(err(QPrimeParams { loss_passes: 0, ..QPrimeParams::default() }), "loss_passes");
    assert_eq!(err(QPrimeParams { target_passes: 0, ..QPrimeParams::default() }), "target_passes");
    assert_eq!(err(QPrimeParams { target_update: TargetUpdate::Soft { tau: 0.0 }, ..QPrimeParams::default() }), "target_update.soft.tau");
    assert_eq!(err(QPrimeParams { target_update: TargetUpdate::Hard { every: 0 }, ..QPrimeParams::default() }), "target_update.hard.every");
    let concrete = |spec: ConcreteSpec| QPrimeParams { concrete: Some(spec), ..QPrimeParams::default() };
    assert_eq!(err(QPrimeParams { p: 0.0, ..concrete(ConcreteSpec::default()) }), "p");
    assert_eq!(err(concrete(ConcreteSpec { temperature: -0.1, ..ConcreteSpec::default() })), "concrete.temperature");
    assert_eq!(err(concrete(ConcreteSpec { dropout_regularizer: -1.0, ..ConcreteSpec::default() })), "concrete.dropout_regularizer");
    let field = |p: EnsembleParams| p.check().expect_err("an invalid field").field;
    assert_eq!(field(EnsembleParams { members: 0, ..EnsembleParams::default() }), "members");
    assert_eq!(
        field(EnsembleParams { members: 3, policy_critic: PolicyCritic::Member(3), ..EnsembleParams::default() }),
        "policy_critic.member"
    );
    let prior = |prior_scale, data| EnsembleParams {
        role: EnsembleRole::Beside,
        policy_critic: PolicyCritic::TwinQ,
        prior_scale,
        data,
        ..EnsembleParams::default()
    };
    assert_eq!(field(prior(-1.0, MemberData::Shares)), "prior_scale");
    assert_eq!(field(prior(f32::NAN, MemberData::Shares)), "prior_scale");
    assert_eq!(field(prior(3.0, MemberData::Bootstrap { p: 0.0 })), "data.bootstrap.p");
    assert_eq!(field(prior(3.0, MemberData::Bootstrap { p: 1.5 })), "data.bootstrap.p");
    assert!(prior(3.0, MemberData::Bootstrap { p: 1.0 }).check().is_ok());
    let replacing = EnsembleParams { prior_scale: 3.0, ..EnsembleParams::default() };
    assert_eq!(field(replacing), "prior_scale", "a member with a prior must not stand in for Q_pop");
}

/// A randomised-prior ensemble's checkpoint holds its priors (drawn once, never trained), and
/// a run resumed from it continues bit for bit, bootstrap masks included.
#[test]
fn prior_ensemble_checkpoints_round_trip_exactly() {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let (batch, pi) = (fixed_batch(&mut rng), policy(&mut rng));
    let params = EnsembleParams {
        members: 3,
        role: EnsembleRole::Beside,
        policy_critic: PolicyCritic::TwinQ,
        prior_scale: 3.0,
        data: MemberData::Bootstrap { p: 0.5 },
    };
    let params = params.check().unwrap();
    let mut e = EnsembleCritics::new(&params, &sac(), OBS, ACT, &mut rng);
    for _ in 0..5 {
        e.update(&batch, &pi, &mut rng);
    }
    let tensors = e.named_tensors();
    assert!(tensors.iter().any(|t| t.name == "ensemble.2_prior.fc0.weight"), "the priors are saved");
    let map = from_safetensors_bytes(&to_safetensors_bytes(&tensors).unwrap()).unwrap();
    let mut e2 = EnsembleCritics::new(&params, &sac(), OBS, ACT, &mut ChaCha8Rng::seed_from_u64(99));
    e2.load_named(&map).unwrap();
    let (mut r1, mut r2) = (ChaCha8Rng::seed_from_u64(4), ChaCha8Rng::seed_from_u64(4));
    assert_eq!(e.update(&batch, &pi, &mut r1).to_bits(), e2.update(&batch, &pi, &mut r2).to_bits());
    for (a, b) in e.members().zip(e2.members()) {
        assert_eq!(a.prior, b.prior);
    }
}

/// The tensor `name` of a critic's checkpoint.
fn tensor(tensors: Vec<coadapt_nn::NamedTensor<'_>>, name: &str) -> Vec<f32> {
    let map = from_safetensors_bytes(&to_safetensors_bytes(&tensors).unwrap()).unwrap();
    map[name].1.clone()
}

/// Regression (issue 10 §6): the ensemble's members always followed their critics by Polyak τ,
/// silently ignoring `sac.hard_target_every`. They now follow as SAC's own targets do.
#[test]
fn ensemble_members_follow_sacs_hard_target_copies() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let (batch, pi) = (fixed_batch(&mut rng), policy(&mut rng));
    let hard = SacParams { hard_target_every: Some(3), ..sac().into_inner() }.check().unwrap();
    let mut e = EnsembleCritics::new(&EnsembleParams::default().check().unwrap(), &hard, OBS, ACT, &mut rng);
    for step in 1..=6 {
        e.update(&batch, &pi, &mut rng);
        for k in 0..3 {
            let net = tensor(e.named_tensors(), &format!("ensemble.{k}.fc0.weight"));
            let target = tensor(e.named_tensors(), &format!("ensemble.{k}_target.fc0.weight"));
            assert_eq!(net == target, step % 3 == 0, "member {k} after update {step}");
        }
    }
}

/// `role = "replace"` (the default, the seed's §3.3) makes a member Q_ind's starting point and
/// needs a member for π_pop; `"beside"` leaves Q_ind to Q_pop and may leave π_pop to SAC's twin.
#[test]
fn the_ensembles_role_says_who_reads_it() {
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    let build = |p: EnsembleParams, rng: &mut ChaCha8Rng| EnsembleCritics::new(&p.check().unwrap(), &sac(), OBS, ACT, rng);
    let replace = build(EnsembleParams { policy_critic: PolicyCritic::Member(2), ..EnsembleParams::default() }, &mut rng);
    let (net, target) = replace.individual_critic().expect("a replacing ensemble seeds Q_ind");
    assert_eq!(net, replace.members().nth(2).unwrap().net, "from the member π_pop reads");
    assert_eq!(replace.policy_critic(), Some(net));
    assert_eq!(tensor(replace.named_tensors(), "ensemble.2_target.fc0.weight"), target.layers()[0].weight.data);
    let beside =
        build(EnsembleParams { role: EnsembleRole::Beside, policy_critic: PolicyCritic::TwinQ, ..EnsembleParams::default() }, &mut rng);
    assert!(beside.individual_critic().is_none() && beside.policy_critic().is_none(), "nothing reads it but σ");
    let err = EnsembleParams { policy_critic: PolicyCritic::TwinQ, ..EnsembleParams::default() }.check().unwrap_err();
    assert_eq!(err.field, "policy_critic", "{err}");
}

/// Regression (issue 10 §6): after a rollback, concrete Q′'s dropout-logit optimiser kept its
/// full learning rate (`set_lr_scale` scaled only the weights' Adam). At half the rate, the first
/// step now moves every learned rate about half as far.
#[test]
fn a_smaller_learning_rate_also_slows_the_learned_dropout_rates() {
    let mut rng = ChaCha8Rng::seed_from_u64(6);
    let (batch, pi) = (fixed_batch(&mut rng), policy(&mut rng));
    let full = QPrimeCritic::new(&concrete_params(), &myopic(), OBS, ACT, &mut rng);
    let mut half = full.clone();
    half.set_lr_scale(0.5);
    let start = full.rates().unwrap();
    let moved = |mut q: QPrimeCritic| {
        q.update(&batch, &pi, &mut ChaCha8Rng::seed_from_u64(7));
        q.rates().unwrap().iter().zip(&start).map(|(a, b)| (a.1 - b.1).abs()).collect::<Vec<f32>>()
    };
    let (d_full, d_half) = (moved(full), moved(half));
    for (f, h) in d_full.iter().zip(&d_half) {
        // Adam's first step is lr × sign(g) (up to ε): half the rate, half the move.
        assert!(*f > 0.0 && (h / f - 0.5).abs() < 0.05, "moves {d_full:?} at lr, {d_half:?} at lr/2");
    }
}
