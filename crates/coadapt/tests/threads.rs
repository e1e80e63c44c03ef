//! A whole run does not depend on the number of threads: the same config in a 1-thread and a
//! 2-thread rayon pool writes the same designs and the same networks, at fp32 and at bf16.

use coadapt::{Config, session};
use coadapt_design::{Objective, SourceKind};
use coadapt_nn::Precision;
use coadapt_sac::QPrimeParams;
use std::path::Path;

/// The smoke budget with design searches big enough to be split across threads: 128
/// particles × 36 start states = 4608 rows, two parts on two threads, neither a whole number
/// of 512-row blocks when split in halves.
fn config(source: SourceKind, precision: Precision) -> Config {
    let mut cfg = Config::load("smoke").unwrap();
    cfg.sac.precision = precision;
    cfg.method.pso.particles = 128;
    cfg.method.start_states = 36;
    if source == SourceKind::QPrime {
        cfg.method.source = source;
        cfg.method.explore = Objective::Ucb { lambda: 1.0 };
        cfg.q_prime = Some(QPrimeParams::default());
    }
    cfg
}

/// Runs `cfg` to its end in `out`, inside a rayon pool of `threads` threads.
fn run_with_threads(cfg: Config, out: &Path, threads: usize) {
    let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
    pool.install(|| {
        let s = session::start(cfg, out).unwrap();
        let (cfg, mut dir, state) = (s.cfg, s.dir, s.state);
        coadapt::run(&cfg, &mut dir, state, &mut ()).unwrap();
    });
}

/// The files that hold what a run chose and learnt: its designs, its best policy and the
/// networks, optimiser moments and buffers of its final checkpoint.
fn results(run: &Path) -> Vec<(String, Vec<u8>)> {
    let mut checkpoints: Vec<String> =
        std::fs::read_dir(run.join("checkpoints")).unwrap().map(|e| e.unwrap().file_name().into_string().unwrap()).collect();
    checkpoints.sort();
    let last = format!("checkpoints/{}", checkpoints.last().unwrap());
    ["designs.csv".to_string(), "best/policy.safetensors".into(), "best/design.json".into()]
        .into_iter()
        .chain(["pop.safetensors", "ind.safetensors", "buffers.bin"].map(|f| format!("{last}/{f}")))
        .map(|name| {
            let bytes = std::fs::read(run.join(&name)).unwrap_or_else(|e| panic!("{name}: {e}"));
            (name, bytes)
        })
        .collect()
}

/// Determinism across thread counts was tested per component only. The baseline's search
/// did depend on it (its rows were split in halves that cut the 512-row blocks; shown in
/// `coadapt-design`'s `tests/threads.rs`), though not visibly in this smoke run: with its
/// 32-wide nets the last bits happened to agree, and this test passed before that fix too.
/// It checks the whole run: every source's search (deterministic Q_pop and Q′ here), the
/// updates and the files, on 1 and on 2 threads.
#[test]
fn a_run_on_one_thread_equals_the_run_on_two() {
    for precision in [Precision::F32, Precision::Bf16] {
        for source in [SourceKind::DeterministicQ, SourceKind::QPrime] {
            let tmp = tempfile::tempdir().unwrap();
            let (one, two) = (tmp.path().join("one"), tmp.path().join("two"));
            run_with_threads(config(source, precision), &one, 1);
            run_with_threads(config(source, precision), &two, 2);
            for ((name, a), (_, b)) in results(&one).iter().zip(results(&two)) {
                assert!(*a == b, "{source:?} at {precision:?}: {name} differs between 1 and 2 threads");
            }
        }
    }
}
