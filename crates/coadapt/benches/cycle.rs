//! One episode cycle of the reference budget (`paper` preset): 1000 steps of the stochastic
//! policy, 1000 individual + 250 population SAC updates (batch 256, 3×200 nets), and a 1000-step
//! deterministic evaluation. The reference (rlkit, PyTorch CPU, 2 threads) takes 17.2 s.
//!
//! Each sample runs one design of two episodes: the first only collects (`initial_episodes` =
//! 1), the second is the full cycle; the collect-only episode adds ~2 % to the figure. The
//! cycle runs at `sac.precision` f32 and bf16 side by side (bf16 is the f32 path on a CPU
//! without a bf16 kernel).

use coadapt::{Config, session};
use coadapt_nn::Precision;
use criterion::{Criterion, criterion_group, criterion_main};
use std::time::Duration;

fn cycle_config(precision: Precision) -> Config {
    let mut cfg = Config::load("paper").expect("shipped preset");
    cfg.sac.precision = precision;
    cfg.designs.total = 1;
    cfg.designs.presets = 1;
    cfg.designs.episodes_init = 2;
    cfg.designs.initial_episodes = 1;
    cfg
}

fn episode_cycle(c: &mut Criterion) {
    let mut group = c.benchmark_group("loop");
    group.sample_size(10).measurement_time(Duration::from_secs(60));
    for precision in [Precision::F32, Precision::Bf16] {
        let name = format!("paper_episode_cycle/{precision:?}").to_lowercase();
        group.bench_function(name, |b| {
            b.iter_with_large_drop(|| {
                let dir = tempfile::tempdir().expect("temp dir");
                let s = session::start(cycle_config(precision), dir.path()).expect("valid config");
                let (cfg, mut run_dir, state) = (s.cfg, s.dir, s.state);
                coadapt::run(&cfg, &mut run_dir, state, &mut ()).expect("run");
                dir
            })
        });
    }
    group.finish();
}

criterion_group!(benches, episode_cycle);
criterion_main!(benches);
