//! A whole run does not depend on the number of threads: the same config in a 1-thread and a
//! 2-thread rayon pool writes the same designs and the same networks, at fp32 and at bf16.

use coadapt::{Config, session};
use coadapt_design::{Objective, Schedule, SourceKind};
use coadapt_nn::Precision;
use coadapt_sac::QPrimeParams;
use std::path::Path;

/// The smoke budget with design searches big enough to be split across threads: 128
/// particles × 12 start states = 1536 rows, whose halves (768) are no whole number of 512-row
/// blocks, so that without whole-block parts a third of the rows (those of the two cut blocks)
/// would come from a GEMM of another row count, with other last bits.
fn config(source: SourceKind, precision: Precision) -> Config {
    let mut cfg = Config::load("smoke").unwrap();
    cfg.sac.precision = precision;
    cfg.method.pso.particles = 128;
    cfg.method.start_states = 12;
    // Every design after the preset searched: five searches, whose best scores are logged.
    (cfg.designs.total, cfg.method.schedule) = (6, Schedule::ExploitOnly);
    if source == SourceKind::QPrime {
        cfg.method.source = source;
        cfg.method.exploit = Objective::Ucb { lambda: 1.0 };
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

/// metrics.jsonl without `charts/sps` (the wall clock).
fn metrics(run: &Path) -> Vec<serde_json::Value> {
    let text = std::fs::read_to_string(run.join("metrics.jsonl")).unwrap();
    let mut lines: Vec<serde_json::Value> = text.lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    lines.iter_mut().for_each(|v| drop(v.as_object_mut().unwrap().remove("charts/sps")));
    assert!(lines.iter().any(|v| v.get("design/search_best").is_some()), "the search's best score is logged");
    lines
}

/// Bug: the baseline's search depended on the thread count: `Mlp::predict_par` split its rows
/// in halves that cut the 512-row blocks (shown per component in `coadapt-design`'s
/// `tests/threads.rs`). This whole-run test fails on that bug
/// (checked by reverting the fix, `PolicyQ`'s `next_multiple_of(BLOCK_ROWS)` of the part
/// size: the swarm's best score, `design/search_best` in metrics.jsonl, then differs between 1
/// and 2 threads); with nothing of the search logged and one search, it had passed before the
/// fix too. It checks every source's search (deterministic Q_pop and Q′ here), the
/// updates, the metrics and the files, on 1 and on 2 threads, and says where its bf16 case did
/// not run.
#[test]
fn a_run_on_one_thread_equals_the_run_on_two() {
    if coadapt_nn::bf16_kernel().is_none() {
        use std::io::Write;
        let _ = std::io::stderr().write_all(b"NOT RUN: a_run_on_one_thread_equals_the_run_on_two at bf16: this CPU has no bf16 kernel\n");
    }
    let precisions = if coadapt_nn::bf16_kernel().is_some() { vec![Precision::F32, Precision::Bf16] } else { vec![Precision::F32] };
    for precision in precisions {
        for source in [SourceKind::DeterministicQ, SourceKind::QPrime] {
            let tmp = tempfile::tempdir().unwrap();
            let (one, two) = (tmp.path().join("one"), tmp.path().join("two"));
            run_with_threads(config(source, precision), &one, 1);
            run_with_threads(config(source, precision), &two, 2);
            for ((name, a), (_, b)) in results(&one).iter().zip(results(&two)) {
                assert!(*a == b, "{source:?} at {precision:?}: {name} differs between 1 and 2 threads");
            }
            let (a, b) = (metrics(&one), metrics(&two));
            let first = a.iter().zip(&b).position(|(x, y)| x != y);
            assert!(
                first.is_none() && a.len() == b.len(),
                "{source:?} at {precision:?}: metrics.jsonl differs between 1 and 2 threads, first at line {first:?}: {:?} vs {:?}",
                first.map(|i| &a[i]),
                first.map(|i| &b[i])
            );
        }
    }
}
