//! A resume over damaged results files: a truncated or corrupt `metrics.jsonl`, TensorBoard
//! log, `designs.csv` or `state.json` gives a clear error naming the file and leaves it as it
//! was; a damaged newest checkpoint is set aside (never overwritten) and the previous one
//! continues the run exactly.

mod common;

use coadapt::{Config, RunError, session};
use std::path::Path;

fn smoke() -> Config {
    let mut cfg = Config::load("smoke").unwrap();
    cfg.seed = 11;
    cfg.checkpoint.every_episodes = 1;
    cfg
}

/// Stops after `after` episodes, as SIGINT does in the CLI.
struct StopAfter(usize);

impl coadapt::Observer for StopAfter {
    fn episode_finished(&mut self, _design: usize, _episode: usize, _steps: usize, _eval_return: f32) {
        self.0 = self.0.saturating_sub(1);
    }
    fn stop_requested(&mut self) -> bool {
        self.0 == 0
    }
}

/// A smoke run stopped in its second design, with two checkpoints on disk.
fn stopped_run(out: &Path) {
    let s = session::start(smoke(), out).unwrap();
    let (cfg, mut dir, state) = (s.cfg, s.dir, s.state);
    let err = coadapt::run(&cfg, &mut dir, state, &mut StopAfter(4)).err().expect("stops");
    assert!(matches!(err, RunError::Interrupted { .. }), "{err}");
}

fn run_to_end(out: &Path) {
    let s = session::start(smoke(), out).unwrap();
    let (cfg, mut dir, state) = (s.cfg, s.dir, s.state);
    coadapt::run(&cfg, &mut dir, state, &mut ()).unwrap();
}

fn resume_error(dir: &Path) -> String {
    match session::resume(dir, None, false) {
        Ok(_) => panic!("{}: the resume must fail", dir.display()),
        Err(e) => e.to_string(),
    }
}

/// Damages `file` of a fresh stopped run with `damage`, then checks that the resume fails
/// with an error containing `expected` and that the file is untouched.
fn assert_refused(file: &str, damage: impl Fn(&[u8]) -> Vec<u8>, expected: &str) {
    let tmp = tempfile::tempdir().unwrap();
    stopped_run(tmp.path());
    let path = tmp.path().join(file);
    let damaged = damage(&std::fs::read(&path).unwrap());
    std::fs::write(&path, &damaged).unwrap();
    let err = resume_error(tmp.path());
    assert!(err.contains(file) && err.contains(expected), "{file}: {err}");
    assert_eq!(std::fs::read(&path).unwrap(), damaged, "{file} was changed by the failed resume");
}

fn cut(bytes: &[u8], keep: usize) -> Vec<u8> {
    bytes[..keep].to_vec()
}

/// `text` with its line `n` (0-based) replaced.
fn replace_line(bytes: &[u8], n: usize, with: &str) -> Vec<u8> {
    let text = String::from_utf8(bytes.to_vec()).unwrap();
    let mut lines: Vec<&str> = text.lines().collect();
    lines[n] = with;
    format!("{}\n", lines.join("\n")).into_bytes()
}

#[test]
fn a_truncated_or_corrupt_metrics_log_stops_the_resume() {
    assert_refused("metrics.jsonl", |b| cut(b, b.len() / 2), "fewer than the");
    // Same-length damage inside the part the checkpoint covers.
    let edit_line = |n: usize, from: &'static str, to: &'static str| {
        move |b: &[u8]| {
            let text = String::from_utf8(b.to_vec()).unwrap();
            let line = text.lines().nth(n).unwrap();
            replace_line(b, n, &line.replacen(from, to, 1))
        }
    };
    assert_refused("metrics.jsonl", edit_line(1, "{", "["), "line 2: not a JSON object");
    assert_refused("metrics.jsonl", edit_line(0, "\"step\"", "\"stap\""), "line 1: no `step`");
    assert_refused("tb/events.out.tfevents.coadapt", |b| cut(b, 40), "fewer than the");
}

#[test]
fn a_truncated_or_corrupt_designs_csv_stops_the_resume() {
    assert_refused("designs.csv", |b| cut(b, b.len() - 3), "the last line is cut off");
    assert_refused("designs.csv", |b| replace_line(b, 1, "0,preset,preset,1,1,1"), "line 2 does not have the");
    assert_refused(
        "designs.csv",
        |b| String::from_utf8_lossy(b).lines().take(2).map(|l| format!("{l}\n")).collect::<String>().into_bytes(),
        "1 designs, the checkpoint has 2",
    );
    // A finished design's return changed: the file is not the run's any more.
    assert_refused("designs.csv", |b| String::from_utf8(b.to_vec()).unwrap().replacen(",3,", ",9,", 1).into_bytes(), "design 1) differs");
    assert_refused("designs.csv", |b| [b"index,kind\n".as_slice(), b].concat(), "the header is not the run's");
}

#[test]
fn a_run_whose_every_state_json_is_damaged_is_not_resumed() {
    let tmp = tempfile::tempdir().unwrap();
    stopped_run(tmp.path());
    for ckpt in std::fs::read_dir(tmp.path().join("checkpoints")).unwrap() {
        let path = ckpt.unwrap().path().join("state.json");
        let bytes = std::fs::read(&path).unwrap();
        std::fs::write(&path, &bytes[..bytes.len() / 3]).unwrap();
    }
    let err = resume_error(tmp.path());
    assert!(err.starts_with("no usable checkpoint") && err.contains("state.json does not match its checksum"), "{err}");
}

/// The newest checkpoint's state.json is damaged: the resume continues from the one before,
/// keeps the damaged one as `damaged-ckpt-*`, and the run still ends as an unbroken one does.
#[test]
fn a_damaged_newest_checkpoint_is_kept_aside_and_the_previous_one_resumes_exactly() {
    let (full, cut) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    run_to_end(full.path());
    stopped_run(cut.path());
    let newest = common::newest_checkpoint(cut.path());
    let state = newest.join("state.json");
    let damaged = String::from_utf8(std::fs::read(&state).unwrap()).unwrap().replacen("\"episode\"", "\"epizode\"", 1);
    std::fs::write(&state, &damaged).unwrap();

    let s = session::resume(cut.path(), None, false).unwrap();
    let kept = newest.with_file_name(format!("damaged-{}", newest.file_name().unwrap().to_string_lossy()));
    assert_eq!(std::fs::read_to_string(kept.join("state.json")).unwrap(), damaged, "set aside as it was");
    let (cfg, mut dir, state) = (s.cfg, s.dir, s.state);
    coadapt::run(&cfg, &mut dir, state, &mut ()).unwrap();
    assert!(kept.is_dir(), "the run wrote its own checkpoint of that name, next to the damaged one");
    for name in ["designs.csv", "best/policy.safetensors"] {
        assert_eq!(std::fs::read(full.path().join(name)).unwrap(), std::fs::read(cut.path().join(name)).unwrap(), "{name}");
    }
}
