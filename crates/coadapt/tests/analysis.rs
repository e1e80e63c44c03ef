//! The start-state-variance analysis on a finished `smoke` run: what it writes, and that it is
//! a pure function of the run directory and its seed.

use coadapt::analysis::{start_state_variance, SsvParams};
use coadapt::{session, Config};

#[test]
fn the_analysis_writes_seen_and_unseen_designs_and_is_reproducible() {
    let tmp = tempfile::tempdir().unwrap();
    let s = session::start(Config::load("smoke").unwrap(), tmp.path()).unwrap();
    let (cfg, mut dir, state) = (s.cfg, s.dir, s.state);
    let done = coadapt::run(&cfg, &mut dir, state, &mut ()).unwrap();
    let metrics_before = std::fs::read(tmp.path().join("metrics.jsonl")).unwrap();

    let params = SsvParams { states: 40, actions: 6, unseen: Some(5), seed: 1 };
    let report = start_state_variance(tmp.path(), &params).unwrap();
    assert_eq!(report.seen.len(), done.history.len());
    assert_eq!(report.unseen.len(), 5);
    for (row, record) in report.seen.iter().zip(&done.history) {
        assert_eq!(row.xi, record.xi, "seen = the designs the run trained on");
        assert!(row.mean.is_finite() && row.std.is_finite() && row.std > 0.0);
    }
    let space = cfg.env.design_space();
    for row in &report.unseen {
        assert!(row.xi.iter().zip(space.lower()).zip(space.upper()).all(|((x, l), u)| l <= x && x <= u));
    }
    let seen_csv = std::fs::read_to_string(tmp.path().join("ssv_seen.csv")).unwrap();
    assert_eq!(seen_csv.lines().count(), done.history.len() + 1);
    assert!(seen_csv.starts_with("design,xi_0,xi_1,xi_2,xi_3,xi_4,xi_5,mean,std\n"), "{seen_csv}");

    let again = start_state_variance(tmp.path(), &params).unwrap();
    assert_eq!(again.seen, report.seen);
    assert_eq!(again.unseen, report.unseen);
    assert_eq!(std::fs::read(tmp.path().join("metrics.jsonl")).unwrap(), metrics_before, "the run's logs are untouched");
    let zero = SsvParams { states: 0, ..params };
    assert!(start_state_variance(tmp.path(), &zero).unwrap_err().to_string().contains("states"));
}
