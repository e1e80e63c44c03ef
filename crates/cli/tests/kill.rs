//! `kill -9` at random moments, then `coadapt run --resume`, again and again: the finished run
//! must be bit-identical to one that was never interrupted (designs.csv, the best policy, the
//! final checkpoint's networks, optimiser moments and buffers).
//!
//! The run is a small Q′ config (Alg. 4) with a checkpoint after every episode: two presets,
//! then four PSO searches (exploit by μ, explore by μ + σ) and a hard target update of Q′, so a
//! kill can land in an episode, the SAC updates, a design search or a checkpoint write. The
//! delays come from a seeded RNG, in steps of a millisecond, after the time a resumed process
//! takes to load its checkpoint (measured first), so that few kills are spent on start-up.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::collections::{BTreeMap, BTreeSet};
use std::os::unix::process::ExitStatusExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant, SystemTime};

const COADAPT: &str = env!("CARGO_BIN_EXE_coadapt");

/// The signal `Child::kill` sends on Unix.
const SIGKILL: i32 = 9;

/// Kills that must hit a running process.
const KILLS: usize = 25;

/// Stops trying to kill after this many attempts (a slow machine may finish runs early).
const MAX_ATTEMPTS: usize = 80;

const CONFIG: &str = r#"
name = "kill-test"
seed = 7
env = "half-cheetah"

[designs]
total = 8
presets = 2
episodes_init = 3
episodes = 3
initial_episodes = 1
steps_per_episode = 150
ind_updates = 100
pop_updates = 50

[buffers]
individual_capacity = 10000
ind_batch_from_individual = 58
ind_batch_from_population = 6
pop_batch = 64

[method]
source = "q-prime"
explore = { ucb = { lambda = 1.0 } }
exploit = "mean"
start_states = 8
passes = 4

[method.pso]
particles = 128
iterations = 50

[checkpoint]
every_episodes = 1
keep = 2

[sac]
q_hidden = [32, 32]
policy_hidden = [32, 32]

[q_prime]
p = 0.2
target_update = { hard = { every = 7 } }
"#;

/// A fresh folder for this test, under the target directory.
fn scratch() -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("kill-test");
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// `coadapt run` starting `out`, or resuming it once it holds a run.
fn spawn(config: &Path, out: &Path, log: &Path) -> Child {
    let mut cmd = Command::new(COADAPT);
    cmd.args(["run", "--quiet", "--no-report"]);
    if out.join("config.toml").is_file() {
        cmd.arg("--resume").arg(out);
    } else {
        cmd.arg("--config").arg(config).arg("--out").arg(out);
    }
    let log = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(log)
        .unwrap();
    cmd.stdout(Stdio::null()).stderr(log).spawn().unwrap()
}

fn run_to_end(config: &Path, out: &Path, log: &Path) {
    let status = spawn(config, out, log).wait().unwrap();
    assert!(
        status.success(),
        "{status}: {}",
        std::fs::read_to_string(log).unwrap_or_default()
    );
}

/// Seconds a resumed process needs before it does any work: the resume of a finished run
/// whose DONE was removed loads the newest checkpoint, finds nothing left to do and exits.
fn startup_time(config: &Path, finished: &Path, scratch: &Path) -> Duration {
    let copy = scratch.join("startup");
    copy_dir(finished, &copy);
    (0..3)
        .map(|_| {
            std::fs::remove_file(copy.join("DONE")).unwrap();
            let t0 = Instant::now();
            run_to_end(config, &copy, &scratch.join("startup.log"));
            t0.elapsed()
        })
        .max()
        .unwrap()
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for entry in std::fs::read_dir(from).unwrap() {
        let entry = entry.unwrap();
        let target = to.join(entry.file_name());
        if entry.file_type().unwrap().is_dir() {
            copy_dir(&entry.path(), &target);
        } else {
            std::fs::copy(entry.path(), target).unwrap();
        }
    }
}

/// Checkpoint folders of a run, oldest first (temp folders included).
fn checkpoint_folders(run: &Path) -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(run.join("checkpoints"))
        .map(|d| {
            d.map(|e| e.unwrap().file_name().into_string().unwrap())
                .collect()
        })
        .unwrap_or_default();
    names.sort();
    names
}

/// The newest checkpoint's state.json, if the run has a checkpoint.
fn newest_state(run: &Path) -> Option<serde_json::Value> {
    let newest = checkpoint_folders(run)
        .into_iter()
        .rfind(|n| n.starts_with("ckpt-"))?;
    let bytes = std::fs::read(run.join("checkpoints").join(newest).join("state.json")).unwrap();
    Some(serde_json::from_slice(&bytes).unwrap())
}

/// Whether the checkpoint is at the end of a design that is not the last: a resume from it
/// starts with a design search.
fn before_a_design_search(state: &serde_json::Value, cfg: &coadapt::Config) -> bool {
    let designs = state["history"].as_array().unwrap().len();
    let episode = state["episode"].as_u64().unwrap() as usize;
    episode >= cfg.designs.episodes_for(designs - 1) && designs < cfg.designs.total
}

/// Whether `dir` holds a temp file or folder (of an interrupted write) changed since `since`.
fn fresh_temp_in(dir: &Path, since: SystemTime) -> bool {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return false;
    };
    entries.flatten().any(|e| {
        e.file_name().to_string_lossy().ends_with(".tmp")
            && e.metadata()
                .and_then(|m| m.modified())
                .is_ok_and(|t| t >= since)
    })
}

/// Where the kill of a process started at `spawned` landed, read from what it left on disk.
fn classify(run: &Path, cfg: &coadapt::Config, spawned: SystemTime) -> &'static str {
    let ckpts = run.join("checkpoints");
    if fresh_temp_in(&ckpts, spawned)
        || checkpoint_folders(run)
            .iter()
            .filter(|n| n.starts_with("ckpt-"))
            .count()
            > cfg.checkpoint.keep
    {
        return "checkpoint write or rotation";
    }
    if fresh_temp_in(run, spawned) || fresh_temp_in(&run.join("best"), spawned) {
        return "results write";
    }
    let Some(state) = newest_state(run) else {
        return "first episode (no checkpoint yet)";
    };
    let logged = state["logs"]["metrics"].as_u64().unwrap() as usize;
    let metrics = std::fs::read(run.join("metrics.jsonl")).unwrap();
    let after = String::from_utf8_lossy(&metrics[logged.min(metrics.len())..]).into_owned();
    if after.contains("charts/eval_return") {
        return "results or checkpoint write (episode logged, not yet checkpointed)";
    }
    if before_a_design_search(&state, cfg) && !after.contains("design/mu") {
        return "design search";
    }
    "episode: rollout, SAC updates or evaluation"
}

fn read(dir: &Path, name: &str) -> Vec<u8> {
    std::fs::read(dir.join(name)).unwrap_or_else(|e| panic!("{}: {e}", dir.join(name).display()))
}

/// metrics.jsonl without `charts/sps`, the one wall-clock figure.
fn metrics_without_timing(dir: &Path) -> Vec<serde_json::Value> {
    String::from_utf8(read(dir, "metrics.jsonl"))
        .unwrap()
        .lines()
        .map(|line| {
            let mut v: serde_json::Value = serde_json::from_str(line).unwrap();
            v.as_object_mut().unwrap().remove("charts/sps");
            v
        })
        .collect()
}

#[test]
fn sigkill_at_random_moments_then_resume_is_bit_identical() {
    let dir = scratch();
    let config = dir.join("kill.toml");
    std::fs::write(&config, CONFIG).unwrap();
    let cfg = coadapt::Config::from_toml(CONFIG).unwrap();
    let (reference, killed) = (dir.join("reference"), dir.join("killed"));
    let t0 = Instant::now();
    run_to_end(&config, &reference, &dir.join("reference.log"));
    let full_run = t0.elapsed();
    let startup = startup_time(&config, &reference, &dir);

    let mut rng = ChaCha8Rng::seed_from_u64(2024);
    let span_ms = (full_run.as_millis() as u64 / 14).max(50);
    let log = dir.join("killed.log");
    let (mut kills, mut attempts) = (0, 0);
    let mut landed: BTreeMap<&str, usize> = BTreeMap::new();
    let mut searched = BTreeSet::new();
    while !killed.join("DONE").is_file() {
        let spawned = SystemTime::now();
        let mut child = spawn(&config, &killed, &log);
        if kills >= KILLS || attempts >= MAX_ATTEMPTS {
            let status = child.wait().unwrap();
            assert!(
                status.success(),
                "{status}: {}",
                std::fs::read_to_string(&log).unwrap()
            );
            continue;
        }
        attempts += 1;
        // A resume at a design boundary starts with the search: aim one short delay at it.
        let boundary = newest_state(&killed)
            .filter(|s| before_a_design_search(s, &cfg))
            .map(|s| s["global_episode"].as_u64().unwrap());
        let span = if boundary.is_some_and(|b| searched.insert(b)) {
            span_ms / 3
        } else {
            span_ms
        };
        std::thread::sleep(startup + Duration::from_millis(rng.random_range(0..span)));
        // SIGKILL; a process that already exited is not killed (and not counted).
        let _ = child.kill();
        let status = child.wait().unwrap();
        if status.signal() == Some(SIGKILL) {
            kills += 1;
            *landed.entry(classify(&killed, &cfg, spawned)).or_default() += 1;
        } else {
            assert!(
                status.success(),
                "{status}: {}",
                std::fs::read_to_string(&log).unwrap()
            );
        }
    }
    println!(
        "{kills} SIGKILLs interrupted a running process ({attempts} attempts; full run {full_run:?}, start-up {startup:?}, delays start-up + 0..{span_ms} ms)"
    );
    for (phase, n) in &landed {
        println!("  {n:3} during {phase}");
    }
    assert!(kills >= 10, "only {kills} kills hit a running process");

    let last = checkpoint_folders(&reference).pop().unwrap();
    assert_eq!(checkpoint_folders(&killed).pop().unwrap(), last);
    let ckpt = format!("checkpoints/{last}");
    for name in [
        "designs.csv".to_string(),
        "best/policy.safetensors".into(),
        "best/design.json".into(),
        format!("{ckpt}/pop.safetensors"),
        format!("{ckpt}/ind.safetensors"),
        format!("{ckpt}/buffers.bin"),
    ] {
        assert!(
            read(&reference, &name) == read(&killed, &name),
            "{name} differs after {kills} kills"
        );
    }
    assert_eq!(
        metrics_without_timing(&reference),
        metrics_without_timing(&killed)
    );
}
