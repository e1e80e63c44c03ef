//! SAC behaviour: pop → ind copy, determinism, checkpoint round trip, settings, and learning.

mod common;

use coadapt_nn::{Matrix, Precision, bf16_kernel, from_safetensors_bytes, to_safetensors_bytes};
use coadapt_params::Check;
use coadapt_sac::{Batch, Dims, Policy, PolicySample, ReplayBuffers, ReplayParams, Sac, SacError, SacParams, Transition};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const OBS: usize = 8;
const ACT: usize = 3;

fn small_params() -> SacParams {
    SacParams { q_hidden: vec![32, 32], policy_hidden: vec![32, 32], ..SacParams::default() }
}

fn new_sac(seed: u64) -> Sac {
    new_sac_at(seed, Precision::F32)
}

fn new_sac_at(seed: u64, precision: Precision) -> Sac {
    Sac::new(&SacParams { precision, ..small_params() }.check().unwrap(), OBS, ACT, &mut ChaCha8Rng::seed_from_u64(seed))
}

fn random_batch(rng: &mut ChaCha8Rng, rows: usize) -> Batch {
    common::uniform_batch(rng, rows, (OBS, ACT), |_, _, rng| {
        let rewards = (0..rows).map(|_| rng.random_range(-1.0..1.0)).collect();
        (rewards, (0..rows).map(|_| f32::from(rng.random_bool(0.2))).collect())
    })
}

/// `n` updates on batches and noise drawn from `rng`.
fn train(sac: &mut Sac, rng: &mut ChaCha8Rng, n: usize) {
    for _ in 0..n {
        let batch = random_batch(rng, 64);
        sac.update(&batch, rng);
    }
}

/// All tensors (nets and optimisers) by name, as owned values.
fn state(sac: &Sac) -> Vec<(String, Vec<f32>)> {
    sac.named_tensors().into_iter().map(|t| (t.name, t.data.to_vec())).collect()
}

fn bits(values: &[f32]) -> Vec<u32> {
    values.iter().map(|v| v.to_bits()).collect()
}

fn assert_bitwise_equal(a: &[(String, Vec<f32>)], b: &[(String, Vec<f32>)]) {
    assert_eq!(a.len(), b.len());
    for ((na, va), (nb, vb)) in a.iter().zip(b) {
        assert_eq!(na, nb);
        assert!(bits(va) == bits(vb), "{na} differs");
    }
}

#[test]
fn copy_from_population_is_exact_and_resets_the_optimisers() {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let mut pop = new_sac(1);
    let mut ind = new_sac(2);
    train(&mut pop, &mut rng, 5);
    train(&mut ind, &mut rng, 3);
    ind.copy_from(&pop);
    for (p, i) in pop.named_tensors().iter().zip(ind.named_tensors()) {
        assert_eq!(p.name, i.name);
        if p.name.starts_with("adam.") {
            assert!(i.data.iter().all(|&v| v == 0.0), "{} is not reset", i.name);
        } else {
            assert!(bits(p.data) == bits(i.data), "{} is not an exact copy", p.name);
        }
    }
    assert_eq!((ind.updates(), pop.updates()), (0, 5));
    // A reset optimiser takes Adam's first step again: the same as a copy that never trained.
    let mut fresh = new_sac(3);
    fresh.copy_from(&pop);
    let batch = random_batch(&mut rng, 64);
    let mut noise_rng = rng.clone();
    ind.update(&batch, &mut rng);
    fresh.update(&batch, &mut noise_rng);
    assert_bitwise_equal(&state(&ind), &state(&fresh));
    // And the copy owns its weights.
    let before = state(&pop);
    ind.update(&batch, &mut rng);
    assert_bitwise_equal(&state(&pop), &before);
}

#[test]
fn same_seed_same_weights_whatever_the_thread_count() {
    same_weights_whatever_the_thread_count(Precision::F32);
}

#[test]
fn same_seed_same_weights_whatever_the_thread_count_in_bf16() {
    if bf16_kernel().is_none() {
        return not_run("same_seed_same_weights_whatever_the_thread_count_in_bf16");
    }
    let bf16 = same_weights_whatever_the_thread_count(Precision::Bf16);
    let f32 = same_weights_whatever_the_thread_count(Precision::F32);
    assert_ne!(bf16, f32, "bf16 trained exactly as fp32: it did not run");
}

/// Says where CI's log shows it (the stderr handle, uncaptured by the test harness) that a
/// bf16 case did not run: on a CPU without a bf16 kernel it would only repeat the fp32 case.
fn not_run(what: &str) {
    use std::io::Write;
    let _ = std::io::stderr().write_all(format!("NOT RUN: {what}: this CPU has no bf16 kernel\n").as_bytes());
}

/// At `precision`, 1 and 2 threads give the same bits, and another seed other weights;
/// returns the state after training.
fn same_weights_whatever_the_thread_count(precision: Precision) -> Vec<(String, Vec<f32>)> {
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        pool.install(|| {
            let mut sac = new_sac_at(7, precision);
            train(&mut sac, &mut ChaCha8Rng::seed_from_u64(7), 20);
            state(&sac)
        })
    };
    let one = run(1);
    assert_bitwise_equal(&one, &run(2));
    assert_bitwise_equal(&one, &run(2));
    let mut other = new_sac_at(8, precision);
    train(&mut other, &mut ChaCha8Rng::seed_from_u64(8), 20);
    assert_ne!(one, state(&other), "another seed gives other weights");
    one
}

#[test]
fn checkpoint_round_trip_continues_exactly() {
    round_trip_continues_exactly(Precision::F32);
}

/// A bf16 run resumes exactly from its checkpoint, and an fp32 checkpoint loads under bf16
/// (checkpoints hold no precision).
#[test]
fn checkpoint_round_trip_continues_exactly_in_bf16() {
    if bf16_kernel().is_none() {
        return not_run("checkpoint_round_trip_continues_exactly_in_bf16");
    }
    round_trip_continues_exactly(Precision::Bf16);
    let mut sac = new_sac_at(4, Precision::F32);
    train(&mut sac, &mut ChaCha8Rng::seed_from_u64(4), 2);
    let bytes = to_safetensors_bytes(&sac.named_tensors()).unwrap();
    let mut bf16 = new_sac_at(5, Precision::Bf16);
    bf16.load_named(&from_safetensors_bytes(&bytes).unwrap()).unwrap();
    assert_bitwise_equal(&state(&bf16), &state(&sac));
}

/// Trains at `precision`, checkpoints, loads into a fresh Sac; both go on alike.
fn round_trip_continues_exactly(precision: Precision) {
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    let mut sac = new_sac_at(4, precision);
    train(&mut sac, &mut rng, 10);
    let bytes = to_safetensors_bytes(&sac.named_tensors()).unwrap();
    let mut restored = new_sac_at(99, precision);
    restored.load_named(&from_safetensors_bytes(&bytes).unwrap()).unwrap();
    assert_eq!(restored.updates(), 10);
    let mut rng2 = rng.clone();
    train(&mut sac, &mut rng, 3);
    train(&mut restored, &mut rng2, 3);
    assert_bitwise_equal(&state(&sac), &state(&restored));
}

#[test]
fn loading_a_wrong_checkpoint_is_an_error_and_changes_nothing() {
    let sac = new_sac(5);
    let mut tensors = from_safetensors_bytes(&to_safetensors_bytes(&sac.named_tensors()).unwrap()).unwrap();
    tensors.remove("adam.policy.exp_avg_sq.last_fc.bias");
    let mut other = new_sac(6);
    let before = state(&other);
    assert!(matches!(other.load_named(&tensors), Err(SacError::Nn(_))));
    assert_bitwise_equal(&state(&other), &before);
    let wider =
        Sac::new(&SacParams { q_hidden: vec![33, 32], ..small_params() }.check().unwrap(), OBS, ACT, &mut ChaCha8Rng::seed_from_u64(0));
    let tensors = from_safetensors_bytes(&to_safetensors_bytes(&wider.named_tensors()).unwrap()).unwrap();
    assert!(other.load_named(&tensors).is_err(), "shapes are checked");
}

#[test]
fn saved_policy_and_design_load_back() {
    let sac = new_sac(9);
    let xi = [1.41, 0.96, 1.97];
    let path = std::env::temp_dir().join(format!("coadapt-sac-policy-{}.safetensors", std::process::id()));
    sac.save_policy(&path, &xi).unwrap();
    let (policy, loaded_xi) = Policy::load(&path).unwrap();
    std::fs::remove_file(&path).unwrap();
    assert_eq!(loaded_xi, xi);
    assert_eq!(policy, sac.policy);
    let obs = random_batch(&mut ChaCha8Rng::seed_from_u64(0), 5).obs;
    let (mut a, mut b, mut scratch) = (Matrix::default(), Matrix::default(), PolicySample::default());
    policy.deterministic(&obs, &mut a, &mut scratch);
    sac.policy.deterministic(&obs, &mut b, &mut scratch);
    assert_eq!(a, b);
    assert!(matches!(Policy::load(&path), Err(SacError::Nn(_))), "a missing file is an error");
}

#[test]
fn settings_are_checked_field_by_field() {
    assert!(SacParams::default().check().is_ok());
    let cases: [(SacParams, &str); 5] = [
        (SacParams { tau: 0.0, ..Default::default() }, "tau"),
        (SacParams { discount: 1.5, ..Default::default() }, "discount"),
        (SacParams { alpha: -0.1, ..Default::default() }, "alpha"),
        (SacParams { q_lr: f32::NAN, ..Default::default() }, "q_lr"),
        (SacParams { policy_hidden: vec![200, 0], ..Default::default() }, "policy_hidden"),
    ];
    for (params, expected) in cases {
        assert_eq!(params.check().expect_err(expected).field, expected);
    }
    let parsed: SacParams = serde_json::from_str(r#"{"alpha": 0.2}"#).unwrap();
    assert_eq!(parsed, SacParams { alpha: 0.2, ..Default::default() });
    assert!(serde_json::from_str::<SacParams>(r#"{"alfa": 0.2}"#).is_err(), "unknown keys are rejected");
}

/// A one-step, design-conditioned bandit: observation (s, ξ) with ξ ∈ {−0.5, 0.5}, reward
/// −(a − ξ)², every step terminal. The true Q is −(a − ξ)², the optimal deterministic action
/// is tanh(mean) = ξ. Data: uniform random actions, filed per design in the replay buffers.
#[test]
fn learns_a_design_conditioned_bandit() {
    let dims = Dims { robot_obs: 1, design: 1, action: 1 };
    let replay = ReplayParams { pop_batch: 128, ..Default::default() }.check().unwrap();
    let mut buffers = ReplayBuffers::new(dims, &replay);
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    for xi in [-0.5f32, 0.5] {
        buffers.start_design(&[xi]).unwrap();
        for _ in 0..1000 {
            let obs = [rng.random_range(-1.0..1.0), xi];
            let action = [rng.random_range(-1.0f32..1.0)];
            let t = Transition { obs: &obs, action: &action, reward: -(action[0] - xi).powi(2), next_obs: &obs, terminal: true };
            buffers.push(&t).unwrap();
        }
    }
    let params = SacParams { q_hidden: vec![64, 64], policy_hidden: vec![64, 64], q_lr: 1e-3, policy_lr: 1e-3, ..Default::default() };
    let mut sac = Sac::new(&params.check().unwrap(), 2, 1, &mut rng);
    let mut batch = Batch::default();
    for _ in 0..3000 {
        buffers.population_batch(&mut rng, &mut batch).unwrap();
        sac.update(&batch, &mut rng);
    }
    let obs = Matrix::from_vec(4, 2, vec![-0.3, -0.5, 0.6, -0.5, -0.3, 0.5, 0.6, 0.5]);
    let (mut actions, mut scratch) = (Matrix::default(), PolicySample::default());
    sac.policy.deterministic(&obs, &mut actions, &mut scratch);
    for (row, &a) in actions.data.iter().enumerate() {
        let xi = obs.row(row)[1];
        assert!((a - xi).abs() < 0.03, "row {row}: action {a}, optimum {xi}");
    }
    // Q against the true value at the optimum and half a unit away from it.
    let mut q_in = Matrix::default();
    let probe = Matrix::from_vec(4, 1, vec![-0.5, 0.0, 0.5, 0.0]);
    coadapt_sac::loss::q_input(&obs, &probe, &mut q_in);
    let (mut q, mut tape) = (Matrix::default(), coadapt_nn::Tape::new());
    sac.q1.net.predict(&q_in, None, &mut q, &mut tape);
    for (row, &value) in q.data.iter().enumerate() {
        let truth = -(probe.data[row] - obs.row(row)[1]).powi(2);
        assert!((value - truth).abs() < 0.01, "row {row}: Q {value}, true {truth}");
    }
}
