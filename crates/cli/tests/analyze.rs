//! `coadapt analyze surrogate` on a finished `smoke` run: what it prints and writes, `--every`,
//! its usage errors (exit code 2, one line naming the field), and a run without snapshots.

#[path = "../../coadapt/tests/common/mod.rs"]
mod common;

use std::path::Path;
use std::process::{Command, Output};

const COADAPT: &str = env!("CARGO_BIN_EXE_coadapt");

fn analyze(run: &Path, flags: &[&str]) -> Output {
    Command::new(COADAPT).args(["analyze", "surrogate", run.to_str().unwrap()]).args(flags).output().unwrap()
}

#[test]
fn analyze_surrogate_prints_and_writes_every_kth_snapshot_and_rejects_bad_flags() {
    let run = Path::new(env!("CARGO_TARGET_TMPDIR")).join("analyze-surrogate");
    let _ = std::fs::remove_dir_all(&run);
    common::run_to_end(coadapt::Config::load("smoke").unwrap(), &run);

    let out = analyze(&run, &["--rollouts", "2", "--every", "2"]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{stdout}{}", String::from_utf8_lossy(&out.stderr));
    assert!(stdout.contains("after design   2: deterministic-q") && stdout.contains("after design   3:"), "{stdout}");
    assert!(!stdout.contains("after design   1:"), "every 2nd snapshot and the last: {stdout}");
    assert!(stdout.contains("chosen – (n = 2)"), "two chosen designs, too few for ρ: {stdout}");
    let panel = std::fs::read_to_string(run.join("surrogate_panel.csv")).unwrap();
    assert_eq!(panel.lines().count(), 1 + 2 * 40, "2 snapshots × 40 panel designs × 1 surrogate");
    let summary = std::fs::read_to_string(run.join("surrogate_summary.csv")).unwrap();
    assert_eq!(summary.lines().count(), 1 + 2 * 3, "2 snapshots × 3 groups");

    for (flags, field) in [(["--rollouts", "0"], "rollouts = 0"), (["--every", "0"], "every = 0"), (["--train", "41"], "train = 41")] {
        let out = analyze(&run, &flags);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{flags:?}: {stderr}");
        assert!(stderr.lines().count() == 1 && stderr.contains(field), "{flags:?}: {stderr}");
    }

    // A run from before snapshots existed has nothing to analyse, and says so.
    std::fs::remove_dir_all(run.join("snapshots")).unwrap();
    let out = analyze(&run, &[]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("no design-boundary snapshot"), "{stderr}");
}
