//! A run records the arithmetic it ran on, at every start and resume (issue 29): one config
//! gives AMX, AVX512-BF16 or fp32 products depending on the CPU, and fp32 runs gemm's AVX-512F
//! or FMA kernel, so results are bit-exact only between runs on the same kernels.

mod common;

use coadapt::arithmetic::{self, Arithmetic};
use coadapt::{Config, session};
use coadapt_nn::{Precision, bf16_kernel, fp32_kernel};

fn smoke(precision: Precision) -> Config {
    let mut cfg = Config::load("smoke").unwrap();
    cfg.sac.precision = precision;
    cfg
}

/// The `arithmetic/*` lines of metrics.jsonl: (step, bf16, bf16 kernel, fp32 kernel).
fn metric_lines(dir: &std::path::Path) -> Vec<[f64; 4]> {
    let text = String::from_utf8(common::read(dir, "metrics.jsonl")).unwrap();
    let lines = text.lines().map(|l| serde_json::from_str::<serde_json::Value>(l).unwrap());
    let code = |v: &serde_json::Value, key: &str| v.get(key).and_then(serde_json::Value::as_f64);
    lines
        .filter_map(|v| {
            Some([
                code(&v, "step")?,
                code(&v, "arithmetic/bf16")?,
                code(&v, "arithmetic/bf16_kernel")?,
                code(&v, "arithmetic/fp32_kernel")?,
            ])
        })
        .collect()
}

/// An fp32 run records fp32 and this CPU's gemm kernel at its start, and a resume adds a
/// record at the episode it resumed from, in `arithmetic.jsonl` and in `metrics.jsonl`.
#[test]
fn every_start_and_resume_records_what_ran() {
    let tmp = tempfile::tempdir().unwrap();
    let mut cfg = smoke(Precision::F32);
    cfg.designs.total = 2;
    common::run_to_end(cfg, tmp.path());
    std::fs::remove_file(tmp.path().join("DONE")).unwrap();
    let s = session::resume(tmp.path(), Some(smoke(Precision::F32)), true).unwrap();
    let resumed_at = s.state.global_episode;
    assert!(resumed_at > 0);
    let (cfg, mut dir, state) = (s.cfg, s.dir, s.state);
    coadapt::run(&cfg, &mut dir, state, &mut ()).unwrap();

    let records = arithmetic::read(tmp.path()).unwrap();
    let want = |global_episode| Arithmetic {
        global_episode,
        requested: Precision::F32,
        products: "fp32".into(),
        fp32_because: None,
        fp32_kernel: fp32_kernel().into(),
        bf16_offered: records[0].bf16_offered.clone(),
        bf16_rejected: Vec::new(),
    };
    assert_eq!(records, vec![want(0), want(resumed_at)]);
    let fp32_code = match fp32_kernel() {
        "avx512f" => 2.0,
        "fma" => 1.0,
        _ => 0.0,
    };
    assert_eq!(metric_lines(tmp.path()), vec![[0.0, 0.0, 0.0, fp32_code], [resumed_at as f64, 0.0, 0.0, fp32_code]]);
}

/// A bf16 run records the kernel it ran on where this CPU has one (and says it did not run
/// here where it has none: the CLI's test checks that case under `COADAPT_NN_BF16_KERNEL=none`).
#[test]
fn a_bf16_run_records_its_kernel() {
    let tmp = tempfile::tempdir().unwrap();
    common::run_to_end(smoke(Precision::Bf16), tmp.path());
    let record = &arithmetic::read(tmp.path()).unwrap()[0];
    assert_eq!(record.requested, Precision::Bf16);
    match bf16_kernel() {
        Some(kernel) => {
            assert_eq!(record.products, format!("bf16 ({})", kernel.name()));
            assert_eq!(record.fp32_because, None);
        }
        None => {
            use std::io::Write;
            let _ = std::io::stderr().write_all(b"NOT RUN: a bf16 run's kernel record: this CPU has no bf16 kernel\n");
            assert_eq!(record.products, "fp32");
            assert!(record.fp32_because.is_some());
        }
    }
}
