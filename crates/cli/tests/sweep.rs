//! `coadapt sweep` end to end with the real binary and `smoke` runs: a task run alone (as a
//! Slurm array task would run it), a half-finished sweep finished by a restart that skips the
//! finished run and resumes the unfinished one, a failing run that does not stop the rest, and
//! `--estimate`.

#[path = "../../coadapt/tests/common/mod.rs"]
mod common;

use coadapt::sweep::Sweep;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::SystemTime;

const COADAPT: &str = env!("CARGO_BIN_EXE_coadapt");

/// A fresh folder for one test, under the target directory.
fn scratch(name: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("sweep-tests").join(name);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// A sweep of `seeds` smoke runs.
fn smoke_sweep(dir: &Path, seeds: u64) -> PathBuf {
    let path = dir.join("sweep.toml");
    std::fs::write(&path, format!("seeds = {seeds}\n[[methods]]\nname = \"smoke\"\nconfig = \"smoke\"\n")).unwrap();
    path
}

/// `coadapt sweep --config sweep --out out ARGS`, outside any Slurm job.
fn coadapt_sweep(sweep: &Path, out: &Path, args: &[&str]) -> Output {
    let mut cmd = Command::new(COADAPT);
    cmd.arg("sweep").arg("--config").arg(sweep).arg("--out").arg(out).args(args).env_remove("SLURM_ARRAY_TASK_ID");
    cmd.output().unwrap()
}

fn text(out: &Output) -> String {
    format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr))
}

fn run_dir(out: &Path, seed: u64) -> PathBuf {
    out.join(format!("smoke/half-cheetah/seed-{seed}"))
}

fn mtime(path: &Path) -> SystemTime {
    std::fs::metadata(path).unwrap().modified().unwrap()
}

/// Rows of designs.csv after its header.
fn designs(dir: &Path) -> usize {
    std::fs::read_to_string(dir.join("designs.csv")).unwrap().lines().skip(1).filter(|l| !l.is_empty()).count()
}

#[test]
fn half_finished_sweep_resumes_and_skips_finished_runs() {
    let dir = scratch("resume");
    let (sweep, out) = (smoke_sweep(&dir, 3), dir.join("out"));
    let total = Sweep::load(&sweep).unwrap().task(0).unwrap().config.designs.total;

    // Task 0 alone, through the emitted job script, as a Slurm array task runs it.
    let emitted = coadapt_sweep(&sweep, &out, &["--emit", "slurm", "--time", "5"]);
    assert!(emitted.status.success(), "{}", text(&emitted));
    let script = out.join("sweep.sbatch");
    assert!(std::fs::read_to_string(&script).unwrap().contains("#SBATCH --array=0-2\n"));
    let task0 = Command::new("bash").arg(&script).env("SLURM_ARRAY_TASK_ID", "0").output().unwrap();
    assert!(task0.status.success(), "{}", text(&task0));
    assert!(run_dir(&out, 0).join("DONE").is_file());
    assert!(!run_dir(&out, 1).exists() && !run_dir(&out, 2).exists(), "task 0 ran only run 0");

    // Task 1 via --task-index, then cut back to a killed state: no DONE, last checkpoint lost.
    let task1 = coadapt_sweep(&sweep, &out, &["--task-index", "1"]);
    assert!(task1.status.success(), "{}", text(&task1));
    std::fs::remove_file(run_dir(&out, 1).join("DONE")).unwrap();
    std::fs::remove_dir_all(common::newest_checkpoint(&run_dir(&out, 1))).unwrap();

    let finished = [run_dir(&out, 0).join("DONE"), run_dir(&out, 0).join("designs.csv"), run_dir(&out, 0).join("run.log")];
    let before: Vec<SystemTime> = finished.iter().map(|p| mtime(p)).collect();
    let full = coadapt_sweep(&sweep, &out, &["--jobs", "2"]);
    let log = text(&full);
    assert!(full.status.success(), "{log}");
    assert!(log.contains("sweep: 2 finished now, 1 already finished, 0 failed"), "{log}");
    assert_eq!(finished.iter().map(|p| mtime(p)).collect::<Vec<_>>(), before, "the finished run was not touched");
    let resumed_log = std::fs::read_to_string(run_dir(&out, 1).join("run.log")).unwrap();
    assert!(resumed_log.lines().any(|l| l.starts_with("== coadapt sweep, task 1") && l.contains("--resume")), "{resumed_log}");
    for seed in 0..3 {
        assert!(run_dir(&out, seed).join("DONE").is_file(), "seed {seed} finished");
        assert_eq!(designs(&run_dir(&out, seed)), total, "seed {seed}: one row per design");
    }

    let again = coadapt_sweep(&sweep, &out, &[]);
    assert!(again.status.success() && text(&again).contains("0 finished now, 3 already finished"), "{}", text(&again));
}

#[test]
fn a_failed_run_does_not_stop_the_others_and_fails_the_sweep() {
    let dir = scratch("failure");
    let (sweep_path, out) = (smoke_sweep(&dir, 2), dir.join("out"));
    // Run 1 is an unfinished run whose metrics log cannot be opened: its resume fails.
    let sweep = Sweep::load(&sweep_path).unwrap();
    let broken = run_dir(&out, 1);
    std::fs::create_dir_all(broken.join("metrics.jsonl")).unwrap();
    std::fs::write(broken.join("config.toml"), sweep.task(1).unwrap().config.to_toml()).unwrap();

    let result = coadapt_sweep(&sweep_path, &out, &["--jobs", "1"]);
    let log = text(&result);
    assert_eq!(result.status.code(), Some(1), "{log}");
    assert!(run_dir(&out, 0).join("DONE").is_file(), "run 0 finished regardless: {log}");
    assert!(log.contains("1 finished now, 0 already finished, 1 failed"), "{log}");
    assert!(log.contains("FAILED task 1 smoke/half-cheetah/seed-1"), "{log}");
    assert!(log.contains(&format!("log: {}", broken.join("run.log").display())), "{log}");
    assert!(log.contains("metrics.jsonl"), "the child's error is in the summary: {log}");
}

#[test]
fn list_shows_task_indices_and_a_bad_task_index_is_an_error() {
    let dir = scratch("list");
    let (sweep, out) = (smoke_sweep(&dir, 2), dir.join("out"));
    let listed = coadapt_sweep(&sweep, &out, &["--list"]);
    let listing = text(&listed);
    assert!(listed.status.success(), "{listing}");
    assert!(listing.contains("    1  smoke/half-cheetah/seed-1  not started"), "{listing}");
    let bad = coadapt_sweep(&sweep, &out, &["--task-index", "2"]);
    assert!(!bad.status.success());
    assert!(text(&bad).contains("task index 2 is out of range: the sweep has 2 runs"), "{}", text(&bad));
    assert!(!out.join("smoke").exists(), "nothing ran");
}

/// `--estimate` calibrates the method once (its two seeds cost alike), prints every run's
/// hours and the total, runs nothing and leaves no scratch run behind.
#[test]
fn estimate_prints_the_hours_of_every_run_and_runs_nothing() {
    let dir = scratch("estimate");
    let (sweep, out) = (smoke_sweep(&dir, 2), dir.join("out"));
    let estimated = coadapt_sweep(&sweep, &out, &["--estimate"]);
    let report = text(&estimated);
    assert!(estimated.status.success(), "{report}");
    assert_eq!(report.matches("calibrating smoke on half-cheetah").count(), 1, "{report}");
    // The last column, Slurm's HH:MM:SS, rounded up: a smoke run is seconds, not zero.
    let times: Vec<&str> =
        report.lines().filter(|l| l.contains("smoke/half-cheetah/seed-")).map(|l| l.split_whitespace().last().unwrap()).collect();
    assert_eq!(times.len(), 2, "{report}");
    assert!(times[0] == times[1] && times[0] != "00:00:00" && times[0].len() == 8, "{report}");
    assert!(report.contains("core-hours over 2 runs"), "{report}");
    assert!(!out.join("smoke").exists(), "nothing ran");
    assert!(!out.join(".sweep/calibration").exists(), "the scratch runs are removed");
    assert!(!report.contains("presets once"), "one method has no presets to share: {report}");
}

/// With methods that share their presets, `--estimate` also says what a local sweep costs when
/// each seed trains them once.
#[test]
fn estimate_counts_the_shared_presets_of_a_local_sweep() {
    let dir = scratch("estimate-shared");
    let sweep = dir.join("sweep.toml");
    std::fs::write(&sweep, include_str!("../../coadapt/tests/fixtures/shared-presets.toml")).unwrap();
    let estimated = coadapt_sweep(&sweep, &dir.join("out"), &["--estimate"]);
    let report = text(&estimated);
    assert!(estimated.status.success(), "{report}");
    let line = report.lines().find(|l| l.contains("shared presets once")).unwrap_or_else(|| panic!("{report}"));
    let less: f64 = line.split(", ").nth(1).and_then(|t| t.split_whitespace().next()).unwrap().parse().unwrap();
    // Two methods per seed: the second run's presets, a part of its run but not all of it.
    assert!(less > 0.0 && less < 50.0, "{report}");
}

/// A sweep whose methods share their presets (baseline and Q′ at smoke size, two seeds) ends,
/// run by run, bit for bit as the same sweep with `--no-share-presets`: designs, metrics and
/// best policies.
#[test]
fn a_sweep_with_shared_presets_ends_as_one_without() {
    let dir = scratch("shared-presets");
    let sweep = dir.join("sweep.toml");
    std::fs::write(&sweep, include_str!("../../coadapt/tests/fixtures/shared-presets.toml")).unwrap();
    let (shared, alone) = (dir.join("shared"), dir.join("alone"));
    let out = coadapt_sweep(&sweep, &shared, &["--jobs", "2"]);
    assert!(out.status.success(), "{}", text(&out));
    for (seed, tasks) in [(3, "0,2"), (7, "1,3")] {
        let said = format!("seed {seed} of half-cheetah, tasks {tasks}: presets trained once for baseline, qprime; each continues alone");
        assert!(text(&out).contains(&said), "{}", text(&out));
        let log = std::fs::read_to_string(shared.join(format!(".sweep/presets/half-cheetah/seed-{seed}.log"))).unwrap();
        assert!(log.contains("presets trained once for baseline, qprime"), "{log}");
    }
    let out = coadapt_sweep(&sweep, &alone, &["--jobs", "2", "--no-share-presets"]);
    assert!(out.status.success(), "{}", text(&out));
    assert!(!alone.join(".sweep/presets").exists());
    for run in ["baseline/half-cheetah/seed-3", "qprime/half-cheetah/seed-3", "baseline/half-cheetah/seed-7", "qprime/half-cheetah/seed-7"]
    {
        let (a, b) = (shared.join(run), alone.join(run));
        assert!(std::fs::read_to_string(a.join("run.log")).unwrap().contains("presets trained once"));
        for file in ["designs.csv", "best/policy.safetensors", "DONE"] {
            assert!(common::read(&a, file) == common::read(&b, file), "{run}: {file} differs");
        }
        assert_eq!(common::metrics_without_timing(&a), common::metrics_without_timing(&b), "{run}: metrics");
    }
    presets_past_their_phase_are_not_said_to_be_shared(&sweep, &shared);
}

/// Runs resumed past their presets are not said to train them once: the sweep printed "trained
/// once" whenever `coadapt presets` exited 0, also when it had found nothing to share. Nor are
/// they said to be unshared ("presets not shared … each run trains its own" read as if nothing
/// had been shared): they are past them.
fn presets_past_their_phase_are_not_said_to_be_shared(sweep: &Path, out: &Path) {
    for run in ["baseline/half-cheetah/seed-3", "qprime/half-cheetah/seed-3"] {
        std::fs::remove_file(out.join(run).join("DONE")).unwrap();
    }
    let again = coadapt_sweep(sweep, out, &["--jobs", "2"]);
    let said = text(&again);
    assert!(again.status.success(), "{said}");
    let past = "presets already trained (baseline is past them): each run goes on from its checkpoint";
    assert!(said.contains(&format!("seed 3 of half-cheetah, tasks 0,2: {past}")), "{said}");
    assert!(!said.contains("trained once") && !said.contains("not shared"), "{said}");
    let log = std::fs::read_to_string(out.join("qprime/half-cheetah/seed-3/run.log")).unwrap();
    assert!(log.contains(&format!("== coadapt sweep: {past}")), "{log}");
}

/// Regression: a SIGTERM to `coadapt sweep` (a `kill`, or a scheduler ending the job) reached
/// none of its runs, which went on unsupervised. The sweep now passes it on: each running run
/// checkpoints and stops, the sweep exits 143 and starts nothing more, and the same command
/// then finishes the sweep.
#[test]
fn sigterm_to_the_sweep_stops_and_checkpoints_its_runs() {
    let dir = scratch("sigterm");
    let sweep = dir.join("sweep.toml");
    std::fs::write(&sweep, "seeds = 3\n[[methods]]\nname = \"smoke\"\nconfig = \"smoke\"\nset.designs.total = 12\n").unwrap();
    let out = dir.join("out");
    let mut cmd = Command::new(COADAPT);
    cmd.args(["sweep", "--jobs", "2", "--config"]).arg(&sweep).arg("--out").arg(&out).env_remove("SLURM_ARRAY_TASK_ID");
    let mut child = cmd.stdout(std::process::Stdio::null()).stderr(std::process::Stdio::null()).spawn().unwrap();
    let training = |seed| std::fs::read_to_string(run_dir(&out, seed).join("metrics.jsonl")).is_ok_and(|m| m.lines().count() >= 2);
    let start = std::time::Instant::now();
    while !(training(0) && training(1)) {
        assert!(start.elapsed().as_secs() < 300, "the runs never started training");
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    // SAFETY: kill(2) on the pid of a child this test spawned and has not reaped.
    assert_eq!(unsafe { libc::kill(child.id() as i32, libc::SIGTERM) }, 0);
    let status = child.wait().unwrap();
    assert_eq!(status.code(), Some(143), "the sweep exits as a SIGTERM'd process does");
    for seed in [0, 1] {
        let log = std::fs::read_to_string(run_dir(&out, seed).join("run.log")).unwrap();
        assert!(log.contains("stopped after a checkpoint"), "seed {seed}: the run got the signal and checkpointed:\n{log}");
        assert!(!run_dir(&out, seed).join("DONE").exists());
    }
    assert!(!run_dir(&out, 2).exists(), "no run starts after the signal");
    let finish = coadapt_sweep(&sweep, &out, &["--jobs", "2"]);
    assert!(finish.status.success(), "{}", text(&finish));
    assert!((0..3).all(|seed| run_dir(&out, seed).join("DONE").exists()));
}
