//! SAC updates per second at the reference's size: batch 256, 3×200 nets, observation 23
//! (17 robot + 6 ξ), action 6. Reference (rlkit, PyTorch CPU, 2 threads, this machine):
//! 92.6 updates/s; goal ≥ 300.
//!
//! `update/main-thread` calls from outside rayon's pool (each `join` goes through the global
//! injector), `update/in-pool` from inside a 2-thread pool (how the loop should call it),
//! `update/one-thread` inside a 1-thread pool (no parallelism: the cost of the work alone).

use coadapt_nn::{Matrix, Precision};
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

criterion_group!(benches, updates, sampling, precision);
criterion_main!(benches);
