//! Hostile input at the command line: a malformed config (from the corpus in
//! `crates/coadapt/tests/malformed/`) or a bad design vector exits with code 2 and one line
//! naming the field, and runs nothing.

#[path = "../../coadapt/tests/common/mod.rs"]
mod common;

use std::path::Path;
use std::process::{Command, Output};

const COADAPT: &str = env!("CARGO_BIN_EXE_coadapt");

fn coadapt(args: &[&str]) -> Output {
    Command::new(COADAPT).args(args).output().unwrap()
}

/// The usage error's message: exit code 2 and exactly one line on stderr.
fn usage_error(out: &Output) -> String {
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert_eq!(stderr.lines().count(), 1, "one line: {stderr}");
    assert!(stderr.starts_with("error: "), "{stderr}");
    stderr
}

/// Bug: only 8 of the corpus's files went through the binary; the others were checked with
/// `Config::load` alone, so an error that the library names but `coadapt run` garbles, spreads
/// over lines or answers with the wrong exit code went unseen. Every file now goes through
/// `coadapt run`.
#[test]
fn every_malformed_config_exits_2_with_one_line_naming_the_field() {
    let tmp = Path::new(env!("CARGO_TARGET_TMPDIR")).join("bad-input");
    let _ = std::fs::remove_dir_all(&tmp);
    let files = common::corpus();
    assert!(files.len() >= 100, "the corpus has {} files", files.len());
    for config in &files {
        let file = config.file_name().unwrap().to_string_lossy().into_owned();
        let out_dir = tmp.join(&file);
        let out = coadapt(&["run", "--config", config.to_str().unwrap(), "--out", out_dir.to_str().unwrap()]);
        let message = usage_error(&out);
        assert!(message.contains(&common::expectation(config)), "{file}: {message}");
        assert!(!out_dir.exists(), "{file}: nothing may run");
    }
}

#[test]
fn a_design_vector_of_the_wrong_length_or_out_of_bounds_exits_2() {
    let svg = Path::new(env!("CARGO_TARGET_TMPDIR")).join("never-written.svg");
    for (design, expected) in [("1,1,1", "6"), ("1,1,1,1,1,9", "9"), ("1,1,1,1,1,nan", "NaN is outside its bounds")] {
        let out = coadapt(&["env", "show", "--design", design, "--out", svg.to_str().unwrap()]);
        let message = usage_error(&out);
        assert!(message.contains("invalid --design") && message.contains(expected), "{design}: {message}");
    }
    assert!(!svg.exists());
}

/// Bug: `coadapt … | head -1` panicked ("failed printing to stdout: Broken pipe") once the
/// reader had gone, because Rust ignores SIGPIPE. Now the process ends by SIGPIPE, quietly.
#[test]
fn a_closed_stdout_is_not_a_panic() {
    use std::os::unix::process::ExitStatusExt;
    let sweep = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/sweeps/probcritic.toml");
    let out = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("closed-stdout-sweep");
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_coadapt"))
        .args(["sweep", "--list", "--config"])
        .arg(&sweep)
        .arg("--out")
        .arg(&out)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stdout.take());
    let result = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&result.stderr);
    assert!(!stderr.contains("panicked"), "{stderr}");
    const SIGPIPE: i32 = 13;
    assert!(result.status.success() || result.status.signal() == Some(SIGPIPE), "{:?}", result.status);
}

/// Bug: an I/O error printed the OS's words twice ("…/x: Not a directory (os error 20): Not a
/// directory (os error 20)"): the message quotes its source and the CLI appended the source
/// chain again. A cause the message already holds is now not repeated.
#[test]
fn an_io_error_names_the_path_and_the_os_error_once() {
    let file = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("out-is-a-file");
    std::fs::write(&file, b"not a folder").unwrap();
    let out = coadapt(&["run", "--config", "smoke", "--no-report", "--out", file.join("run").to_str().unwrap()]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert_eq!(stderr.lines().count(), 1, "one line: {stderr}");
    assert!(stderr.contains("out-is-a-file/run"), "{stderr}");
    assert_eq!(stderr.matches("os error 20").count(), 1, "{stderr}");
}

/// A folder holding only a smoke run's config.toml: enough for `run --resume` to compare.
fn smoke_run_dir(name: &str) -> std::path::PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join(name);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("config.toml"), coadapt::Config::load("smoke").unwrap().to_toml()).unwrap();
    dir
}

/// Bug: a seed above 2^63 − 1 (TOML's largest integer) was accepted, and `run --resume DIR
/// --seed …` panicked writing it as TOML for the config diff. It is now a usage error naming
/// `seed`, on a fresh run and on a resume.
#[test]
fn a_seed_beyond_tomls_integers_exits_2() {
    let out = Path::new(env!("CARGO_TARGET_TMPDIR")).join("huge-seed");
    let _ = std::fs::remove_dir_all(&out);
    let huge = (i64::MAX as u64 + 1).to_string();
    let message = usage_error(&coadapt(&["run", "--config", "smoke", "--seed", &huge, "--out", out.to_str().unwrap()]));
    assert!(message.contains(&format!("seed = {huge}")), "{message}");
    assert!(!out.exists(), "nothing may run");
    let dir = smoke_run_dir("huge-seed-resume");
    let message = usage_error(&coadapt(&["run", "--resume", dir.to_str().unwrap(), "--seed", &huge]));
    assert!(message.contains(&format!("seed = {huge}")), "{message}");
}

/// Bug: `run --resume DIR --config cpu` was taken for a resume without --config, so a run of
/// another config resumed silently instead of refusing with the difference.
#[test]
fn resuming_with_an_explicit_other_config_is_refused() {
    let dir = smoke_run_dir("resume-other-config");
    let out = coadapt(&["run", "--resume", dir.to_str().unwrap(), "--config", "cpu"]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("designs.total"), "names what differs: {stderr}");
}

/// Bug: `sweep --jobs 0`, `--cpus-per-task 0`, `--array-limit 0` and a malformed
/// `$SLURM_ARRAY_TASK_ID` exited 1, as a failure while running; they are usage errors (2).
#[test]
fn bad_sweep_arguments_exit_2() {
    let sweep = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/sweeps/smoke.toml");
    let out = Path::new(env!("CARGO_TARGET_TMPDIR")).join("bad-sweep-args");
    let _ = std::fs::remove_dir_all(&out);
    let base = ["sweep", "--config", sweep.to_str().unwrap(), "--out", out.to_str().unwrap()];
    for extra in [&["--jobs", "0"][..], &["--emit", "slurm", "--cpus-per-task", "0"], &["--emit", "slurm", "--array-limit", "0"]] {
        let result = coadapt(&[&base[..], extra].concat());
        assert_eq!(result.status.code(), Some(2), "{extra:?}: {}", String::from_utf8_lossy(&result.stderr));
    }
    let result = Command::new(COADAPT).args(base).env("SLURM_ARRAY_TASK_ID", "seven").output().unwrap();
    assert!(usage_error(&result).contains("SLURM_ARRAY_TASK_ID = \"seven\""));
    assert!(!out.exists(), "nothing may run");
}

/// Bug: `report --baseline NAME` with no method of that name silently left out the paired
/// table, and a `--markdown` file outside `--out`'s folder was refused (exit 1) only after the
/// whole report was written. Both are now usage errors, before anything is written.
#[test]
fn report_options_that_cannot_be_met_exit_2_and_write_nothing() {
    let tmp = Path::new(env!("CARGO_TARGET_TMPDIR")).join("bad-report-options");
    let _ = std::fs::remove_dir_all(&tmp);
    let runs = tmp.join("runs");
    std::fs::create_dir_all(&runs).unwrap();
    let out = tmp.join("docs/report");
    let (runs_arg, out_arg) = (runs.to_str().unwrap(), out.to_str().unwrap());
    let message = usage_error(&coadapt(&["report", runs_arg, "--out", out_arg, "--baseline", "nope"]));
    assert!(message.contains("--baseline nope"), "{message}");
    let elsewhere = tmp.join("other/summary.md");
    let message = usage_error(&coadapt(&["report", runs_arg, "--out", out_arg, "--markdown", elsewhere.to_str().unwrap()]));
    assert!(message.contains("is not inside the folder of the markdown file"), "{message}");
    assert!(!out.exists() && !elsewhere.exists(), "nothing may be written");
}
