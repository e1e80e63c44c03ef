//! SAC updates per second at the reference's size: batch 256, 3×200 nets, observation 23
//! (17 robot + 6 ξ), action 6. Reference (rlkit, PyTorch CPU, 2 threads, this machine):
//! 92.6 updates/s; goal ≥ 300.
//!
//! `update/main-thread` calls from outside rayon's pool (each `join` goes through the global
//! injector), `update/in-pool` from inside a 2-thread pool (how the loop should call it),
//! `update/one-thread` inside a 1-thread pool (no parallelism: the cost of the work alone).
//!
//! `update-flops/*` are the same two pool sizes with criterion's elements counted as the
//! floating-point work of one update ([`flops_per_update`], from the layer shapes, printed at
//! the start): their throughput is the achieved FLOP/s, to set against the CPU's fp32 FMA peak
//! (`docs/results/perf.md`).

use coadapt_nn::{Matrix, Mlp, Precision};
use coadapt_params::Check;
use coadapt_sac::{Batch, Dims, ReplayBuffers, ReplayParams, Sac, SacParams, Transition};
use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const DIMS: Dims = Dims { robot_obs: 17, design: 6, action: 6 };

fn random_batch(rng: &mut ChaCha8Rng) -> Batch {
    let mut m = |cols: usize| Matrix::from_vec(256, cols, (0..256 * cols).map(|_| rng.random_range(-1.0..1.0)).collect());
    let (obs, actions, next_obs) = (m(DIMS.obs()), m(DIMS.action), m(DIMS.obs()));
    Batch { obs, actions, rewards: vec![0.5; 256], next_obs, terminals: vec![0.0; 256] }
}

/// Multiply-adds of one pass of `net` over `rows` rows, as FLOPs (2 per multiply-add), of its
/// layers from `first` on: Σ 2·rows·in·out.
fn pass_flops(net: &Mlp, rows: usize, first: usize) -> u64 {
    net.layers()[first..].iter().map(|l| 2 * (rows * l.input_dim() * l.output_dim()) as u64).sum()
}

/// The matrix-product work of one SAC update at `rows` rows, the least an implementation must
/// do (biases, activations, the loss and Adam are left out: O(width), not O(width²)):
/// - π: forward on s and on s′; backward on s for its weights and its hidden inputs;
/// - each Q: forward on (s, ã) for the policy loss, its target on (s′, a′), and on (s, a) for
///   its own loss; backward to ã (every layer's input gradient: the action's is the first
///   layer's) for the policy loss, and for its weights and hidden inputs for its own loss.
fn flops_per_update(sac: &Sac, rows: usize) -> u64 {
    let (pi, q) = (&sac.policy.net, &sac.q1.net);
    let policy = 2 * pass_flops(pi, rows, 0) + pass_flops(pi, rows, 0) + pass_flops(pi, rows, 1);
    let critic = 3 * pass_flops(q, rows, 0) + pass_flops(q, rows, 0) + pass_flops(q, rows, 0) + pass_flops(q, rows, 1);
    policy + 2 * critic
}

/// The same updates with their FLOPs as criterion's elements: the throughput is FLOP/s. Each
/// pool size starts from fresh networks: an update's time drifts as one net trains for
/// thousands of steps on one batch, so a net shared between measurements would bias the later.
fn flops(c: &mut Criterion) {
    let fresh = || {
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        let sac = Sac::new(&SacParams::default().check().unwrap(), DIMS.obs(), DIMS.action, &mut rng);
        let batch = random_batch(&mut rng);
        (sac, batch, rng)
    };
    let (sac, batch, _) = fresh();
    let work = flops_per_update(&sac, batch.len());
    println!("one SAC update at batch {}: {:.1} MFLOP of matrix products (from the layer shapes)", batch.len(), work as f64 / 1e6);
    let mut group = c.benchmark_group("update-flops");
    group.throughput(Throughput::Elements(work));
    for (name, threads) in [("in-pool", 2), ("one-thread", 1)] {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        let (mut sac, batch, mut rng) = fresh();
        group.bench_function(name, |b| pool.install(|| b.iter(|| sac.update(&batch, &mut rng))));
    }
    group.finish();
}

fn updates(c: &mut Criterion) {
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let mut sac = Sac::new(&SacParams::default().check().unwrap(), DIMS.obs(), DIMS.action, &mut rng);
    let batch = random_batch(&mut rng);
    let mut group = c.benchmark_group("update");
    group.throughput(Throughput::Elements(1));
    group.bench_function("main-thread", |b| b.iter(|| sac.update(&batch, &mut rng)));
    for (name, threads) in [("in-pool", 2), ("one-thread", 1)] {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        group.bench_function(name, |b| pool.install(|| b.iter(|| sac.update(&batch, &mut rng))));
    }
    group.finish();
}

/// fp32 and bf16 side by side in one process, each in a 2-thread pool (how the loop calls it).
fn precision(c: &mut Criterion) {
    let mut group = c.benchmark_group("update-precision");
    group.throughput(Throughput::Elements(1));
    let pool = rayon::ThreadPoolBuilder::new().num_threads(2).build().unwrap();
    for precision in [Precision::F32, Precision::Bf16] {
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        let params = SacParams { precision, ..SacParams::default() };
        let mut sac = Sac::new(&params.check().unwrap(), DIMS.obs(), DIMS.action, &mut rng);
        let batch = random_batch(&mut rng);
        let name = format!("{precision:?}").to_lowercase();
        group.bench_function(name, |b| pool.install(|| b.iter(|| sac.update(&batch, &mut rng))));
    }
    group.finish();
}

/// Drawing a 256-row population batch from 10⁶ transitions of 100 designs (the rebuild of
/// observations from robot part + ξ included).
fn sampling(c: &mut Criterion) {
    let params = ReplayParams::default().check().unwrap();
    let mut buffers = ReplayBuffers::new(DIMS, &params);
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let mut obs = [0.0f32; 23];
    for design in 0..100 {
        let xi: [f32; 6] = std::array::from_fn(|j| 0.8 + 0.01 * (design + j) as f32);
        buffers.start_design(&xi).unwrap();
        obs[17..].copy_from_slice(&xi);
        for _ in 0..10_000 {
            obs[..17].iter_mut().for_each(|v| *v = rng.random());
            let t = Transition { obs: &obs, action: &[0.1; 6], reward: 1.0, next_obs: &obs, terminal: false };
            buffers.push(&t).unwrap();
        }
    }
    let mut batch = Batch::default();
    let mut group = c.benchmark_group("sample");
    group.throughput(Throughput::Elements(256));
    group.bench_function("population-batch-256-of-1e6", |b| b.iter(|| buffers.population_batch(&mut rng, &mut batch).unwrap()));
    group.bench_function("individual-batch-256", |b| b.iter(|| buffers.individual_batch(&mut rng, &mut batch).unwrap()));
    group.finish();
}

criterion_group!(benches, updates, flops, sampling, precision);
criterion_main!(benches);
