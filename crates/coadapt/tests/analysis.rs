//! The start-state-variance analysis on a finished `smoke` run: what it writes, that it is a
//! pure function of the run directory and its seed, that `at_design` reads the networks of
//! that design boundary, and that it never reads the checkpoints' buffers.

use coadapt::analysis::{SsvParams, SsvRow, start_state_variance};
use coadapt::{Config, session};
use std::path::Path;

/// Mean and population std (f64) of the values in `ssv_states.csv` of one design.
fn states_mean_std(csv: &str, set: &str, design: usize) -> (f64, f64, usize) {
    let q: Vec<f64> = csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').collect::<Vec<_>>())
        .filter(|f| f[0] == set && f[1].parse::<usize>().unwrap() == design)
        .map(|f| f[3].parse().unwrap())
        .collect();
    let mean = q.iter().sum::<f64>() / q.len() as f64;
    let var = q.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / q.len() as f64;
    (mean, var.sqrt(), q.len())
}

fn close(a: f64, b: f32) -> bool {
    (a - f64::from(b)).abs() <= 1e-4 * (1.0 + a.abs())
}

/// The rows without their per-state values (for comparing what two analyses found).
fn summaries(rows: &[SsvRow]) -> Vec<(Vec<f32>, f32, f32)> {
    rows.iter().map(|r| (r.xi.clone(), r.mean, r.std)).collect()
}

#[test]
fn the_analysis_writes_seen_and_unseen_designs_and_is_reproducible() {
    let tmp = tempfile::tempdir().unwrap();
    let s = session::start(Config::load("smoke").unwrap(), tmp.path()).unwrap();
    let (cfg, mut dir, state) = (s.cfg, s.dir, s.state);
    let done = coadapt::run(&cfg, &mut dir, state, &mut ()).unwrap();
    let metrics_before = std::fs::read(tmp.path().join("metrics.jsonl")).unwrap();

    let params = SsvParams { states: 40, actions: 6, unseen: Some(5), seed: 1, at_design: None };
    let report = start_state_variance(tmp.path(), &params).unwrap();
    assert_eq!(report.seen.len(), done.history.len());
    assert_eq!(report.unseen.len(), 5);
    for (row, record) in report.seen.iter().zip(&done.history) {
        assert_eq!(row.xi, record.xi, "seen = the designs the run trained on");
        assert!(row.mean.is_finite() && row.std.is_finite() && row.std > 0.0);
    }
    let space = cfg.env().design_space();
    for row in &report.unseen {
        assert!(row.xi.iter().zip(space.lower()).zip(space.upper()).all(|((x, l), u)| l <= x && x <= u));
    }
    let seen_csv = std::fs::read_to_string(tmp.path().join("ssv_seen.csv")).unwrap();
    assert_eq!(seen_csv.lines().count(), done.history.len() + 1);
    assert!(seen_csv.starts_with("design,xi_0,xi_1,xi_2,xi_3,xi_4,xi_5,mean,std\n"), "{seen_csv}");

    // ssv_states.csv holds each design's value on each of the 40 states, and those values
    // give back the mean and std of ssv_seen.csv / ssv_unseen.csv.
    let states_csv = std::fs::read_to_string(tmp.path().join("ssv_states.csv")).unwrap();
    assert!(states_csv.starts_with("set,design,state,q\n"));
    assert_eq!(states_csv.lines().count(), 1 + 40 * (done.history.len() + 5));
    for (set, rows) in [("seen", &report.seen), ("unseen", &report.unseen)] {
        for (i, row) in rows.iter().enumerate() {
            let (mean, std, n) = states_mean_std(&states_csv, set, i);
            assert_eq!(n, 40);
            assert!(close(mean, row.mean) && close(std, row.std), "{set} {i}: {mean} {std} vs {row:?}");
        }
    }

    let again = start_state_variance(tmp.path(), &params).unwrap();
    assert_eq!(again.seen, report.seen);
    assert_eq!(again.unseen, report.unseen);
    assert_eq!(std::fs::read(tmp.path().join("metrics.jsonl")).unwrap(), metrics_before, "the run's logs are untouched");
    // Bug: only lower bounds were checked, so a huge N × A or unseen count overflowed the
    // matrix size or aborted on allocation.
    for (field, bad) in [
        ("states", SsvParams { states: 0, ..params.clone() }),
        ("at_design", SsvParams { at_design: Some(0), ..params.clone() }),
        ("actions = 10000000", SsvParams { states: 2, actions: 10_000_000, ..params.clone() }),
        ("unseen = 1000000", SsvParams { unseen: Some(1_000_000), ..params.clone() }),
        ("states = 100000000", SsvParams { states: 100_000_000, ..params.clone() }),
    ] {
        assert!(start_state_variance(tmp.path(), &bad).unwrap_err().to_string().contains(field), "{field}");
    }
}

/// `at_design = K` analyses the networks after design K with designs 1..K as the seen ones:
/// after the last design they are the newest checkpoint's, so the analysis agrees with the
/// default one exactly; after the first design they are not.
#[test]
fn the_analysis_at_a_design_reads_that_design_boundary() {
    let tmp = tempfile::tempdir().unwrap();
    let s = session::start(Config::load("smoke").unwrap(), tmp.path()).unwrap();
    let (cfg, mut dir) = (s.cfg, s.dir);
    let done = coadapt::run(&cfg, &mut dir, s.state, &mut ()).unwrap();
    let total = done.history.len();
    let params = SsvParams { states: 30, actions: 4, unseen: Some(4), seed: 2, at_design: None };
    let newest = start_state_variance(tmp.path(), &params).unwrap();

    let last = start_state_variance(tmp.path(), &SsvParams { at_design: Some(total), ..params.clone() }).unwrap();
    assert_eq!((last.seen, last.unseen), (newest.seen.clone(), newest.unseen.clone()));
    assert!(last.files[0].ends_with(format!("ssv_seen-at-design-{total}.csv")), "{:?}", last.files);

    let first = start_state_variance(tmp.path(), &SsvParams { at_design: Some(1), unseen: None, ..params.clone() }).unwrap();
    assert_eq!(summaries(&first.seen).len(), 1, "seen at design 1: the first design only");
    assert_eq!(first.seen[0].xi, done.history[0].xi);
    assert_eq!(first.unseen.len(), 1, "as many unseen as seen by default");
    assert_eq!(first.global_episode as usize, done.history[0].returns.len());
    assert_ne!(first.seen[0].values, newest.seen[0].values, "the networks after design 1 are not the final ones");
    for stem in ["ssv_seen", "ssv_unseen", "ssv_states"] {
        assert!(tmp.path().join(format!("{stem}-at-design-1.csv")).is_file(), "{stem}");
    }
    let err = start_state_variance(tmp.path(), &SsvParams { at_design: Some(total + 1), ..params.clone() }).unwrap_err();
    assert!(err.to_string().contains(&format!("at_design = {}", total + 1)), "{err}");
    assert!(matches!(err, coadapt::RunError::Config(_)), "a usage error (exit code 2): {err}");

    // The analysis reads the networks and start_states.bin, never the buffers.
    remove_every(&tmp.path().join("checkpoints"), "buffers.bin");
    let without = start_state_variance(tmp.path(), &params).unwrap();
    assert_eq!((without.seen, without.unseen), (newest.seen, newest.unseen));
}

/// Removes the file `name` from every checkpoint folder under `root`.
fn remove_every(root: &Path, name: &str) {
    for ckpt in std::fs::read_dir(root).unwrap() {
        std::fs::remove_file(ckpt.unwrap().path().join(name)).unwrap();
    }
}
