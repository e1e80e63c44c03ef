//! Helpers shared by the coadapt and CLI test files (the CLI's include this file by path):
//! running a config to its end, reading a run directory back, and the malformed-config corpus.
#![allow(dead_code)]

use coadapt::{Config, RunState, session};
use std::path::{Path, PathBuf};

/// Starts a run of `cfg` in `out` and runs it to its end.
pub fn run_to_end(cfg: Config, out: &Path) -> RunState {
    let s = session::start(cfg, out).unwrap();
    let (cfg, mut dir, state) = (s.cfg, s.dir, s.state);
    coadapt::run(&cfg, &mut dir, state, &mut ()).unwrap()
}

/// The bytes of file `name` of a run directory.
pub fn read(dir: &Path, name: &str) -> Vec<u8> {
    std::fs::read(dir.join(name)).unwrap_or_else(|e| panic!("{}: {e}", dir.join(name).display()))
}

/// metrics.jsonl without what describes the machine rather than the run: `charts/sps` (the
/// wall clock) and the `arithmetic/*` line each start and resume writes (a resumed run has one
/// more start than the same run uninterrupted).
pub fn metrics_without_timing(dir: &Path) -> Vec<serde_json::Value> {
    String::from_utf8(read(dir, "metrics.jsonl"))
        .unwrap()
        .lines()
        .map(|line| {
            let mut v: serde_json::Value = serde_json::from_str(line).unwrap();
            v.as_object_mut().unwrap().remove("charts/sps");
            v
        })
        .filter(|v| !v.as_object().unwrap().keys().any(|k| k.starts_with("arithmetic/")))
        .collect()
}

/// The newest checkpoint folder of a run.
pub fn newest_checkpoint(dir: &Path) -> PathBuf {
    let mut ckpts: Vec<PathBuf> = std::fs::read_dir(dir.join("checkpoints"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.file_name().unwrap().to_string_lossy().starts_with("ckpt-"))
        .collect();
    ckpts.sort();
    ckpts.pop().expect("a checkpoint")
}

/// Every config of the malformed corpus (`crates/coadapt/tests/malformed`), sorted.
pub fn corpus() -> Vec<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../coadapt/tests/malformed");
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir).unwrap().map(|e| e.unwrap().path()).collect();
    files.sort();
    files
}

/// The part of the error a corpus file expects, from its first line `# expect: …`.
pub fn expectation(path: &Path) -> String {
    let text = String::from_utf8_lossy(&std::fs::read(path).unwrap()).into_owned();
    let first = text.lines().next().unwrap_or_default();
    first.strip_prefix("# expect: ").unwrap_or_else(|| panic!("{}: no `# expect:` line", path.display())).to_string()
}
