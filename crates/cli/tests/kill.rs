//! `kill -9` at random moments, then `coadapt run --resume`, again and again: the finished run
//! must be bit-identical to one that was never interrupted (designs.csv, the best policy, the
//! final checkpoint's networks, optimiser moments and buffers).
//!
//! The run is a small Q′ config (Alg. 4) with a checkpoint after every episode: two presets,
//! then six PSO searches (exploit by μ and explore by μ + σ, in turn) and a hard target update
//! of Q′, so a kill can land in an episode, the SAC updates, a design search or a checkpoint
//! write. The child runs with `RUST_LOG=debug`, so its stderr has a line as each episode,
//! design choice and checkpoint write starts; the test reads them as they come. Where a kill
//! landed is the last such line the child wrote before it died, not a guess from the clock.
//! Kills land at a seeded random delay after the time a resumed process takes to load its
//! checkpoint (measured first), in steps of a millisecond, over a span that shrinks with the
//! work left, so that the run does not finish before the last kill. Every other kill, while
//! a phase (episode, design search, checkpoint write) has had fewer than two, waits for that
//! phase to start instead and lands 0–2 ms into it.

#[path = "../../coadapt/tests/common/mod.rs"]
mod common;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::collections::BTreeMap;
use std::io::{BufRead, BufReader, Write};
use std::os::unix::process::ExitStatusExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::mpsc::{Receiver, channel};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

const COADAPT: &str = env!("CARGO_BIN_EXE_coadapt");

/// The signal `Child::kill` sends on Unix.
const SIGKILL: i32 = 9;

/// Kills that must hit a running process.
const KILLS: usize = 25;

/// Stops trying to kill after this many attempts (a slow machine may finish runs early).
const MAX_ATTEMPTS: usize = 80;

/// The phases every run of this test must have been killed in at least once.
const PHASES: [Phase; 3] = [Phase::Episode, Phase::DesignSearch, Phase::Checkpoint];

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

/// Where a child was when it was killed: the phase its last progress line had started.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
enum Phase {
    /// Before its first progress line: loading the checkpoint.
    StartUp,
    /// A rollout, the SAC updates, the evaluation and the results written after it.
    Episode,
    /// Picking a preset design (and its μ, σ).
    PresetChoice,
    /// The PSO search for the next design.
    DesignSearch,
    /// Writing a checkpoint and rotating the old ones.
    Checkpoint,
}

/// The phase a progress line (`debug: …` on the child's stderr) starts, if it is one.
fn phase_of(line: &str, presets: usize) -> Option<Phase> {
    let mark = line.strip_prefix("debug: ")?;
    if mark.starts_with("writing the checkpoint") {
        Some(Phase::Checkpoint)
    } else if let Some(design) = mark.strip_prefix("choosing design ") {
        let design: usize = design.trim_end().parse().ok()?;
        Some(if design > presets { Phase::DesignSearch } else { Phase::PresetChoice })
    } else if mark.starts_with("design ") && mark.contains(", episode ") {
        Some(Phase::Episode)
    } else {
        None
    }
}

/// A fresh folder for this test, under the target directory.
fn scratch() -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("kill-test");
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// A running `coadapt run` whose progress lines arrive as they are written.
struct Running {
    child: Child,
    /// The child's progress phases, in order.
    phases: Receiver<Phase>,
    /// Copies the child's stderr to the log and sends its progress phases.
    reader: Option<JoinHandle<()>>,
    /// The phase of the last progress line received so far.
    last: Phase,
}

impl Running {
    /// `coadapt run` starting `out`, or resuming it once it holds a run; its stderr is
    /// appended to `log`.
    fn spawn(config: &Path, out: &Path, log: &Path, presets: usize) -> Self {
        let mut cmd = Command::new(COADAPT);
        cmd.args(["run", "--quiet", "--no-report"]).env("RUST_LOG", "debug");
        if out.join("config.toml").is_file() {
            cmd.arg("--resume").arg(out);
        } else {
            cmd.arg("--config").arg(config).arg("--out").arg(out);
        }
        let mut child = cmd.stdout(Stdio::null()).stderr(Stdio::piped()).spawn().unwrap();
        let mut stderr = BufReader::new(child.stderr.take().unwrap());
        let mut log = std::fs::OpenOptions::new().create(true).append(true).open(log).unwrap();
        let (tx, phases) = channel();
        let reader = std::thread::spawn(move || {
            let mut line = Vec::new();
            while stderr.read_until(b'\n', &mut line).unwrap_or(0) > 0 {
                log.write_all(&line).unwrap();
                // A line cut off by the kill is not a mark: the phase it names never started.
                let text = String::from_utf8_lossy(&line);
                if let Some(phase) = text.strip_suffix('\n').and_then(|l| phase_of(l, presets)) {
                    let _ = tx.send(phase);
                }
                line.clear();
            }
        });
        Self { child, phases, reader: Some(reader), last: Phase::StartUp }
    }

    /// Waits until the child starts `phase`; false if it exited first.
    fn wait_for(&mut self, phase: Phase) -> bool {
        while let Ok(next) = self.phases.recv() {
            self.last = next;
            if next == phase {
                return true;
            }
        }
        false
    }

    /// SIGKILL (a process that already exited is not killed); its exit status and the phase
    /// of the last progress line it wrote.
    fn kill(mut self) -> (ExitStatus, Phase) {
        let _ = self.child.kill();
        let status = self.wait();
        (status, self.phases.try_iter().last().unwrap_or(self.last))
    }

    /// Waits for the child and for the last of its stderr.
    fn wait(&mut self) -> ExitStatus {
        let status = self.child.wait().unwrap();
        self.reader.take().map(JoinHandle::join).transpose().unwrap();
        status
    }
}

fn run_to_end(config: &Path, out: &Path, log: &Path) {
    let status = Running::spawn(config, out, log, 0).wait();
    assert!(status.success(), "{status}: {}", std::fs::read_to_string(log).unwrap_or_default());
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
        .map(|d| d.map(|e| e.unwrap().file_name().into_string().unwrap()).collect())
        .unwrap_or_default();
    names.sort();
    names
}

/// The newest checkpoint's state.json, if the run has a checkpoint.
fn newest_state(run: &Path) -> Option<serde_json::Value> {
    let newest = checkpoint_folders(run).into_iter().rfind(|n| n.starts_with("ckpt-"))?;
    let bytes = std::fs::read(run.join("checkpoints").join(newest).join("state.json")).unwrap();
    Some(serde_json::from_slice(&bytes).unwrap())
}

/// Designs the run has chosen and episodes it has trained, as of its newest checkpoint.
fn progress(run: &Path) -> (usize, u64) {
    newest_state(run).map_or((0, 0), |s| (s["history"].as_array().unwrap().len(), s["global_episode"].as_u64().unwrap()))
}

/// The phase the next kill waits for: one with fewer than two kills so far, starting the
/// search at `turn`; a design search only while at least two designs are left to choose, so
/// that the wait does not run into the end of the run.
fn aim(turn: usize, landed: &BTreeMap<Phase, usize>, designs_chosen: usize, total: usize) -> Option<Phase> {
    (0..PHASES.len())
        .map(|i| PHASES[(turn + i) % PHASES.len()])
        .filter(|p| *p != Phase::DesignSearch || designs_chosen + 2 <= total)
        .find(|p| landed.get(p).copied().unwrap_or(0) < 2)
}

/// Bug: the header promised four design searches where the config has six; `KILLS = 25` was
/// the target but only `kills >= 10` was asserted; and where the kills landed was guessed from
/// files on disk and the clock, printed and never asserted, so a run whose kills all fell in
/// episodes passed. Now at least 25 kills must hit a running process, at least one in each
/// phase, as the child's own progress lines recorded it.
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
    let total_episodes: u64 = (0..cfg.designs.total).map(|i| cfg.designs.for_design(i).episodes as u64).sum();
    let log = dir.join("killed.log");
    let (mut kills, mut attempts) = (0, 0);
    let mut landed: BTreeMap<Phase, usize> = BTreeMap::new();
    let mut spans = Vec::new();
    while !killed.join("DONE").is_file() {
        let (designs_chosen, episodes_done) = progress(&killed);
        let mut child = Running::spawn(&config, &killed, &log, cfg.designs.presets);
        if kills >= KILLS || attempts >= MAX_ATTEMPTS {
            let status = child.wait();
            assert!(status.success(), "{status}: {}", std::fs::read_to_string(&log).unwrap());
            continue;
        }
        attempts += 1;
        let target = (attempts % 2 == 0).then(|| aim(attempts / 2, &landed, designs_chosen, cfg.designs.total)).flatten();
        match target {
            Some(phase) => {
                if child.wait_for(phase) {
                    std::thread::sleep(Duration::from_millis(rng.random_range(0..3)));
                }
            }
            None => {
                // At most the work left over the kills left (+ 1), half that on average: the
                // run outlives the kills.
                let left = full_run.as_millis() as u64 * (total_episodes - episodes_done) / total_episodes;
                let span_ms = (left / (KILLS - kills + 1) as u64).max(20);
                spans.push(span_ms);
                std::thread::sleep(startup + Duration::from_millis(rng.random_range(0..span_ms)));
            }
        }
        let (status, phase) = child.kill();
        if status.signal() == Some(SIGKILL) {
            kills += 1;
            *landed.entry(phase).or_default() += 1;
        } else {
            assert!(status.success(), "{status}: {}", std::fs::read_to_string(&log).unwrap());
        }
    }
    println!(
        "{kills} SIGKILLs interrupted a running process ({attempts} attempts; full run {full_run:?}, start-up {startup:?}, random delays start-up + 0..{spans:?} ms)"
    );
    for (phase, n) in &landed {
        println!("  {n:3} during {phase:?}");
    }
    assert!(kills >= KILLS, "only {kills} kills hit a running process");
    for phase in PHASES {
        assert!(landed.contains_key(&phase), "no kill landed in {phase:?}: {landed:?}");
    }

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
        assert!(common::read(&reference, &name) == common::read(&killed, &name), "{name} differs after {kills} kills");
    }
    assert_eq!(common::metrics_without_timing(&reference), common::metrics_without_timing(&killed));
}
