//! The probabilistic SAC critic (MC dropout inside Q1/Q2): its passes, targets and learning.

mod common;

use coadapt_params::Check;
use coadapt_sac::{Batch, CriticDropout, CriticMasks, Noise, Passes, PolicyReduce, Sac, SacParams, UMode};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const OBS: usize = 6;
const ACT: usize = 2;
const ROWS: usize = 32;

fn params(dropout: Option<CriticDropout>) -> SacParams {
    SacParams { q_hidden: vec![24, 24], policy_hidden: vec![24, 24], dropout, ..SacParams::default() }
}

fn new_sac(params: &SacParams) -> Sac {
    Sac::new(&params.clone().check().unwrap(), OBS, ACT, &mut ChaCha8Rng::seed_from_u64(3))
}

fn random_batch(rng: &mut ChaCha8Rng) -> Batch {
    common::uniform_batch(rng, ROWS, (OBS, ACT), |_, _, rng| ((0..ROWS).map(|_| rng.random_range(-1.0..1.0)).collect(), vec![0.0; ROWS]))
}

fn bits(sac: &Sac) -> Vec<(String, Vec<u32>)> {
    sac.named_tensors().into_iter().map(|t| (t.name, t.data.iter().map(|v| v.to_bits()).collect())).collect()
}

fn mc(passes: usize) -> Passes {
    Passes::Mc { passes }
}

/// With p = 0 every mask is exactly 1 and draws nothing from the stream: the probabilistic
/// critic is then rlkit's SAC, bit for bit.
#[test]
fn p_zero_is_the_deterministic_critic_bitwise() {
    let dropout = CriticDropout { p: 0.0, loss_passes: 1, targets: mc(1), policy: mc(1), ..Default::default() };
    let (mut plain, mut prob) = (new_sac(&params(None)), new_sac(&params(Some(dropout))));
    let (mut r1, mut r2) = (ChaCha8Rng::seed_from_u64(9), ChaCha8Rng::seed_from_u64(9));
    for _ in 0..5 {
        let (b1, b2) = (random_batch(&mut r1), random_batch(&mut r2));
        assert_eq!(plain.update(&b1, &mut r1), prob.update(&b2, &mut r2));
    }
    assert_eq!(bits(&plain), bits(&prob));
}

/// U, T and W passes average: with every pass given the same masks, U = T = W = 2 is one pass
/// up to rounding (the second half of a gradient is accumulated into the first inside the
/// matmul, which rounds differently from one product); a wrong average is off by far more.
#[test]
fn passes_with_the_same_masks_are_one_pass() {
    let one = CriticDropout { p: 0.3, loss_passes: 1, targets: mc(1), policy: mc(1), ..Default::default() };
    let two = CriticDropout { loss_passes: 2, targets: mc(2), policy: mc(2), ..one.clone() };
    let (mut a, mut b) = (new_sac(&params(Some(one.clone()))), new_sac(&params(Some(two))));
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    for _ in 0..3 {
        let batch = random_batch(&mut rng);
        let mut noise = Noise::default();
        noise.fill(ROWS, ACT, &mut rng);
        noise.q1.draw(&one, &a.q1.net, ROWS, &mut rng);
        noise.q2.draw(&one, &a.q2.net, ROWS, &mut rng);
        let doubled = |m: &CriticMasks| CriticMasks {
            loss: [m.loss.clone(), m.loss.clone()].concat(),
            target: [m.target.clone(), m.target.clone()].concat(),
            policy: [m.policy.clone(), m.policy.clone()].concat(),
        };
        let noise2 = Noise { q1: doubled(&noise.q1), q2: doubled(&noise.q2), ..noise.clone() };
        let (la, lb) = (a.update_with_noise(&batch, &noise), b.update_with_noise(&batch, &noise2));
        for (x, y) in [(la.q1, lb.q1), (la.q2, lb.q2), (la.policy, lb.policy), (la.q1_mean, lb.q1_mean)] {
            assert!((x - y).abs() <= 1e-6 * x.abs().max(1e-3), "losses {la:?} vs {lb:?}");
        }
    }
    for (ta, tb) in a.named_tensors().iter().zip(b.named_tensors()) {
        let worst = ta.data.iter().zip(tb.data).map(|(x, y)| (x - y).abs()).fold(0.0f32, f32::max);
        assert!(worst < 1e-6, "{}: off by {worst}", ta.name);
    }
}

/// Masks matter: p > 0 gives another update than test mode everywhere, and the U passes of a
/// loss use different masks (their mean loss differs from a single pass's).
#[test]
fn dropout_changes_the_update() {
    let test_mode = CriticDropout { p: 0.3, loss_passes: 1, targets: Passes::TestMode, policy: Passes::TestMode, ..Default::default() };
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let batch = random_batch(&mut rng);
    let (mut plain, mut prob) = (new_sac(&params(None)), new_sac(&params(Some(test_mode))));
    let l_plain = plain.update(&batch, &mut ChaCha8Rng::seed_from_u64(1));
    let l_prob = prob.update(&batch, &mut ChaCha8Rng::seed_from_u64(1));
    assert_eq!(l_plain.policy, l_prob.policy, "test-mode policy passes are the plain critic");
    assert_ne!(l_plain.q1, l_prob.q1, "the Q loss pass carries masks");
}

/// `hard_target_every = 3`: the targets stay put for two updates, then equal their critics.
#[test]
fn hard_target_copy_every_n_updates() {
    let p = SacParams { hard_target_every: Some(3), ..params(None) };
    let mut sac = new_sac(&p);
    let initial = sac.q1.target.clone();
    let mut rng = ChaCha8Rng::seed_from_u64(6);
    for step in 1..=6 {
        sac.update(&random_batch(&mut rng), &mut rng);
        if step % 3 == 0 {
            assert_eq!(sac.q1.target, sac.q1.net, "update {step}: a copy");
            assert_eq!(sac.q2.target, sac.q2.net, "update {step}: a copy");
        } else {
            assert_ne!(sac.q1.target, sac.q1.net, "update {step}: no copy yet");
        }
        if step < 3 {
            assert_eq!(sac.q1.target, initial, "update {step}: the target did not move");
        }
    }
}

/// Every knob is checked with its field's name.
#[test]
fn dropout_settings_are_checked() {
    let bad = [
        (CriticDropout { p: 1.0, ..Default::default() }, "dropout.p"),
        (CriticDropout { loss_passes: 0, ..Default::default() }, "dropout.loss_passes"),
        (CriticDropout { targets: mc(0), ..Default::default() }, "dropout.targets.mc.passes"),
        (CriticDropout { policy: mc(0), ..Default::default() }, "dropout.policy.mc.passes"),
    ];
    for (d, field) in bad {
        let err = params(Some(d)).check().unwrap_err().to_string();
        assert!(err.contains(field), "{err}");
    }
    let err = SacParams { hard_target_every: Some(0), ..params(None) }.check().unwrap_err().to_string();
    assert!(err.contains("hard_target_every"), "{err}");
}

/// The ensemble's policy bootstraps from one critic: with Q2 an exact copy of Q1, SAC's
/// min(Q1, Q2) ties everywhere and splits its gradient in halves, so the one-critic loss on Q1
/// (one pass, the whole gradient) is the same update bit for bit; another critic gives another
/// policy.
#[test]
fn the_policy_can_bootstrap_from_another_critic() {
    let mut twin = new_sac(&params(None));
    twin.q2.net = twin.q1.net.clone();
    let (mut boot, mut other) = (twin.clone(), twin.clone());
    let (q1, stranger) = (twin.q1.net.clone(), new_sac(&SacParams { q_last_init: 0.5, ..params(None) }).q1.net);
    let batch = random_batch(&mut ChaCha8Rng::seed_from_u64(7));
    let l_twin = twin.update(&batch, &mut ChaCha8Rng::seed_from_u64(8));
    let l_boot = boot.update_bootstrapping(&batch, &mut ChaCha8Rng::seed_from_u64(8), Some(&q1));
    assert_eq!(l_twin, l_boot);
    assert_eq!(bits(&twin), bits(&boot));
    let l_other = other.update_bootstrapping(&batch, &mut ChaCha8Rng::seed_from_u64(8), Some(&stranger));
    assert_ne!(l_other.policy, l_twin.policy);
    assert_ne!(other.policy.net, twin.policy.net);
    assert_eq!(other.q1.net, twin.q1.net, "the critics' own updates do not depend on the policy's critic");
}

/// The Adam step count stored under `name` (`adam.q1.step`, …: `[hi, lo]`, hi · 2^24 + lo).
fn adam_steps(sac: &Sac, name: &str) -> f32 {
    sac.named_tensors().into_iter().find(|t| t.name == name).map(|t| t.data[0] * 16_777_216.0 + t.data[1]).unwrap()
}

/// `u_mode = "steps"` (the seed's "more gradient steps"): U critic steps per update, one pass
/// each, against the same targets; the policy's one step reads the critics before any of them,
/// so it is the policy of the averaging mode's update. `"average"` (Eq. 3.2) takes one step.
#[test]
fn u_steps_are_more_critic_steps_and_the_same_policy_step() {
    let average = CriticDropout { p: 0.2, loss_passes: 3, ..Default::default() };
    let steps = CriticDropout { u_mode: UMode::Steps, ..average.clone() };
    let (mut a, mut s) = (new_sac(&params(Some(average))), new_sac(&params(Some(steps))));
    let batch = random_batch(&mut ChaCha8Rng::seed_from_u64(10));
    a.update(&batch, &mut ChaCha8Rng::seed_from_u64(11));
    s.update(&batch, &mut ChaCha8Rng::seed_from_u64(11));
    assert_eq!((adam_steps(&a, "adam.q1.step"), adam_steps(&a, "adam.policy.step")), (1.0, 1.0));
    assert_eq!((adam_steps(&s, "adam.q1.step"), adam_steps(&s, "adam.q2.step"), adam_steps(&s, "adam.policy.step")), (3.0, 3.0, 1.0));
    assert_eq!(a.policy.net, s.policy.net, "one policy step, from the same critics");
    assert_ne!(a.q1.net, s.q1.net, "three steps move Q1 elsewhere than one");
}

/// The W policy passes: the seed's loss is α log π − min(mean_w Q1_w, mean_w Q2_w); the mean of
/// per-pass mins is never above the min of the means, so its loss is never below. With Q2 a
/// copy of Q1, only the masks decide which arm is the smaller, pass by pass, so the two differ.
#[test]
fn the_policy_loss_is_the_min_of_the_pass_means() {
    let of = |reduce| CriticDropout { p: 0.4, policy: mc(4), policy_reduce: reduce, ..Default::default() };
    let mut rng = ChaCha8Rng::seed_from_u64(12);
    for _ in 0..5 {
        let batch = random_batch(&mut rng);
        let seed = rng.random();
        let twin = |reduce| {
            let mut sac = new_sac(&params(Some(of(reduce))));
            sac.q2.net = sac.q1.net.clone();
            sac
        };
        let (mut thesis, mut ours) = (twin(PolicyReduce::MinOfMeans), twin(PolicyReduce::MeanOfMins));
        let l_thesis = thesis.update(&batch, &mut ChaCha8Rng::seed_from_u64(seed)).policy;
        let l_ours = ours.update(&batch, &mut ChaCha8Rng::seed_from_u64(seed)).policy;
        assert!(l_thesis < l_ours, "min of means {l_thesis} vs mean of mins {l_ours}");
        assert_ne!(thesis.policy.net, ours.policy.net);
        assert_eq!(thesis.q1.net, ours.q1.net, "the critics' own losses do not read the policy passes");
    }
}
