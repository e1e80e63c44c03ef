//! One episode cycle of the reference budget (`paper` preset): 1000 steps of the stochastic
//! policy, 1000 individual + 250 population SAC updates (batch 256, 3×200 nets), and a 1000-step
//! deterministic evaluation. The reference (rlkit, PyTorch CPU, 2 threads) takes 17.2 s.
//!
//! Each sample runs one design of two episodes: the first only collects (`initial_episodes` =
//! 1), the second is the full cycle; the collect-only episode adds ~2 % to the figure.

use coadapt::{Config, session};
use criterion::{Criterion, criterion_group, criterion_main};
use std::time::Duration;

fn cycle_config() -> Config {
    let mut cfg = Config::load("paper").expect("shipped preset");
    cfg.designs.total = 1;
    cfg.designs.presets = 1;
    cfg.designs.episodes_init = 2;
    cfg.designs.initial_episodes = 1;
    cfg
}

fn episode_cycle(c: &mut Criterion) {
    let mut group = c.benchmark_group("loop");
    group.sample_size(10).measurement_time(Duration::from_secs(60));
    group.bench_function("paper_episode_cycle", |b| {
        b.iter_with_large_drop(|| {
            let dir = tempfile::tempdir().expect("temp dir");
            let s = session::start(cycle_config(), dir.path()).expect("valid config");
            let (cfg, mut run_dir, state) = (s.cfg, s.dir, s.state);
            coadapt::run(&cfg, &mut run_dir, state, &mut ()).expect("run");
            dir
        })
    });
    group.finish();
}

criterion_group!(benches, episode_cycle);
criterion_main!(benches);
