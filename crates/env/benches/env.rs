//! Env throughput: steps/s of one env and of a VecEnv, and the cost of a design change + reset.
//! Run: `cargo bench -p coadapt-env`.

use coadapt_env::{EnvKind, VecEnv, random_policy};
use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use std::hint::black_box;

/// A fixed table of random actions, so the benchmark measures the env, not the RNG.
fn actions(n: usize, dim: usize) -> Vec<f32> {
    let mut a = vec![0.0; n * dim];
    random_policy(0)(&[], &mut a);
    a
}

fn single_env(c: &mut Criterion) {
    let mut group = c.benchmark_group("env_step");
    group.throughput(Throughput::Elements(1));
    for kind in EnvKind::SHIPPED {
        let mut env = kind.build();
        let table = actions(1000, env.action_dim());
        let mut obs = env.reset(0);
        let mut k = 0;
        group.bench_function(kind.name(), |b| {
            b.iter(|| {
                let a = &table[(k % 1000) * 6..(k % 1000 + 1) * 6];
                k += 1;
                if env.step_into(a, &mut obs).unwrap().done() {
                    env.reset(k as u64);
                }
                black_box(&obs);
            })
        });
    }
    group.finish();
}

fn vec_env(c: &mut Criterion) {
    let mut group = c.benchmark_group("vec_env_step");
    // 1 steps in place; 2 and more are shared out between the threads, one per core.
    for n in [1usize, 2, 16, 64] {
        let presets = EnvKind::HalfCheetah.presets();
        let designs: Vec<Vec<f32>> = (0..n).map(|i| presets[i % presets.len()].clone()).collect();
        let mut envs = VecEnv::with_designs(&EnvKind::HalfCheetah, &designs).unwrap();
        let table = actions(1000, n * 6);
        let mut obs = vec![0.0; n * envs.obs_dim()];
        envs.reset(&vec![0; n], &mut obs).unwrap();
        let mut k = 0;
        group.throughput(Throughput::Elements(n as u64));
        group.bench_function(format!("half-cheetah/{n}"), |b| {
            b.iter(|| {
                let a = &table[(k % 1000) * n * 6..(k % 1000 + 1) * n * 6];
                k += 1;
                // Cheetah episodes only end at 1000 steps: reset them all together.
                if envs.step(a, &mut obs).unwrap()[0].done() {
                    envs.reset(&vec![k as u64; n], &mut obs).unwrap();
                }
                black_box(&obs);
            })
        });
    }
    group.finish();
}

fn design_change(c: &mut Criterion) {
    let mut group = c.benchmark_group("design_change_and_reset");
    for kind in EnvKind::SHIPPED {
        let presets = kind.presets();
        let mut env = kind.build();
        let mut k = 0;
        group.bench_function(kind.name(), |b| {
            b.iter(|| {
                k += 1;
                env.set_design(&presets[k % presets.len()]).unwrap();
                black_box(env.reset(k as u64));
            })
        });
    }
    group.finish();
}

criterion_group!(benches, single_env, vec_env, design_change);
criterion_main!(benches);
