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
