//! Checkpoints: the whole [`RunState`] at a design boundary (or every K episodes), written so
//! that a kill at any moment leaves the previous checkpoint usable.
//!
//! ```text
//! checkpoints/ckpt-000123/state.json        streams, history, counters, best, log lengths
//! checkpoints/ckpt-000123/pop.safetensors   population networks (+ Q′ / ensemble) with Adam moments
//! checkpoints/ckpt-000123/ind.safetensors   individual networks with their Adam moments
//! checkpoints/ckpt-000123/buffers.bin       individual, population and start-state buffers
//! checkpoints/ckpt-000123/start_states.bin  the start states again, on their own
//! checkpoints/ckpt-000123/best_policy.safetensors  best/policy.safetensors as it stood then
//! checkpoints/ckpt-000123/manifest.json     size and CRC-32C of each file above
//! snapshots/design-0003/snapshot.json       after the 3rd design: the designs trained on, episode
//! snapshots/design-0003/pop.safetensors     population networks (+ Q′ / ensemble), no Adam moments
//! snapshots/design-0003/start_states.bin    the start states of those designs
//! snapshots/design-0003/manifest.json       size and CRC-32C of each file above
//! ```
//! A checkpoint is built in a temp folder and renamed into place, so a folder named
//! `ckpt-*` is always complete; one whose files do not match their manifest (a torn disk write)
//! is skipped for the previous one.
//!
//! Only the newest `checkpoint.keep` checkpoints are kept; the snapshot of every design boundary
//! stays (its networks without optimiser moments), so that an analysis can ask what the population networks were after
//! any design ([`read_snapshot`]). Analyses and the report read [`Networks`] only: never the
//! buffers (GBs at paper scale) nor the individual networks.

use crate::RunError;
use crate::config::ValidConfig;
use crate::critics::PopCritics;
use crate::fsio::{crc32c, replace_dir, sync_dir, write_atomic};
use crate::guard::GuardState;
use crate::rundir::{BestDesign, DesignRecord, LogLengths, RunDir};
use crate::state::{RunState, Streams};
use coadapt_env::EnvKind;
use coadapt_nn::{Matrix, NamedTensor, TensorMap, from_safetensors_bytes, to_safetensors_bytes};
use coadapt_sac::{ReplayBuffers, Sac, StartStates};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::fs;
use std::path::Path;

/// The small part of a checkpoint, as JSON.
#[derive(Serialize, Deserialize)]
struct Progress {
    streams: Streams,
    history: Vec<DesignRecord>,
    episode: usize,
    /// Absent in checkpoints written before `designs.min_steps` existed (only read where a
    /// config sets it or counts updates per step, which such a run's cannot).
    #[serde(default)]
    design_steps: usize,
    global_episode: u64,
    best: Option<BestDesign>,
    design_states: Matrix,
    logs: LogLengths,
    /// Absent in checkpoints written before the guard existed.
    #[serde(default)]
    guard: GuardState,
}

/// Name → (bytes, CRC-32C) of each file of a checkpoint.
type Manifest = BTreeMap<String, (u64, u32)>;

/// The files a resume reads, in the order [`decode`] takes them.
const FILES: [&str; 4] = ["state.json", "pop.safetensors", "ind.safetensors", "buffers.bin"];

/// The start states on their own (they are in `buffers.bin` too, which the resume reads), so
/// that readers of [`Networks`] need not decode the buffers. Checkpoints written before it
/// existed lack it: their readers fall back to `buffers.bin`.
const START_STATES: &str = "start_states.bin";

/// `best/policy.safetensors` as it stood at the checkpoint, so that a resume or a rollback puts
/// `best/` back with the state (a rollback's discarded stretch may have written a better one).
/// Checkpoints written before it existed, or before the first evaluation, lack it.
const BEST_POLICY: &str = "best_policy.safetensors";

/// The files of a design-boundary snapshot, in the order [`decode_snapshot`] takes them.
const SNAPSHOT_FILES: [&str; 3] = ["snapshot.json", "pop.safetensors", START_STATES];

/// Folder of the design-boundary snapshots in a run directory: beside `checkpoints/`, whose
/// every folder is a checkpoint.
pub const SNAPSHOTS: &str = "snapshots";

/// Writes the state as the newest checkpoint and drops the oldest beyond `checkpoint.keep`; at
/// a design boundary it first writes that design's snapshot. Refuses, leaving the last good
/// checkpoint the newest, when a network or optimiser tensor is not finite or the disk has too
/// little free space; a write that fails half-way leaves it too.
pub fn save(dir: &mut RunDir, cfg: &ValidConfig, s: &mut RunState) -> Result<(), RunError> {
    log::debug!("writing the checkpoint of episode {}", s.global_episode);
    let logs = dir.sync_logs()?;
    let root = dir.path("checkpoints");
    let name = format!("ckpt-{:06}", s.global_episode);
    let mut files = encode(s, logs)?;
    if s.best.is_some() {
        // Absent only where a run was forked from another's checkpoint or best/ was removed.
        let best = dir.path("best/policy.safetensors");
        match fs::read(&best) {
            Ok(bytes) => files.push((BEST_POLICY, bytes)),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
            Err(e) => return Err(RunError::io(&best, e)),
        }
    }
    let snapshot = if at_design_boundary(cfg, s) { encode_snapshot(s)? } else { Vec::new() };
    fs::create_dir_all(&root).map_err(|e| RunError::io(&root, e))?;
    check_free_space(&root, files.iter().chain(&snapshot).map(|(_, bytes)| bytes.len() as u64).sum())?;
    // The snapshot first: a kill between the two leaves the older checkpoint the newest, so
    // the resumed run trains the design again and writes the same snapshot again.
    if !snapshot.is_empty() {
        write_checkpoint_dir(&dir.path(SNAPSHOTS), &snapshot_name(s.history.len()), &snapshot)?;
    }
    write_checkpoint_dir(&root, &name, &files)?;
    rotate(&root, cfg.checkpoint().keep)
}

/// Every episode and step of the newest design is done (the loop's own boundary test; a save
/// after an interrupt or a rollback can land there too, and then rewrites the same snapshot).
fn at_design_boundary(cfg: &ValidConfig, s: &RunState) -> bool {
    !s.history.is_empty() && s.design_finished(cfg)
}

/// Folder name of the snapshot after `designs` designs.
fn snapshot_name(designs: usize) -> String {
    format!("design-{designs:04}")
}

/// Free space a checkpoint of `bytes` needs: its files, plus a tenth and 1 MiB for the file
/// system's own blocks and the results files written next to it.
fn space_needed(bytes: u64) -> u64 {
    bytes + bytes / 10 + (1 << 20)
}

/// Fails with [`RunError::DiskFull`] unless the file system of `root` has room for a
/// checkpoint of `bytes`.
fn check_free_space(root: &Path, bytes: u64) -> Result<(), RunError> {
    let stats = rustix::fs::statvfs(root).map_err(|e| RunError::io(root, e.into()))?;
    let available = stats.f_bavail.saturating_mul(stats.f_frsize);
    let needed = space_needed(bytes);
    if available < needed {
        return Err(RunError::DiskFull { path: root.to_path_buf(), needed, available });
    }
    Ok(())
}

/// The first non-finite value among `tensors`, as the error that refuses to save it.
fn refuse_non_finite(file: &'static str, tensors: &[NamedTensor<'_>]) -> Result<(), RunError> {
    for t in tensors {
        if let Some((index, &value)) = t.data.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            return Err(RunError::NonFinite { file, tensor: t.name.clone(), index, value });
        }
    }
    Ok(())
}

/// The bytes of each checkpoint file.
fn encode(s: &RunState, logs: LogLengths) -> Result<Vec<(&'static str, Vec<u8>)>, RunError> {
    let progress = Progress {
        streams: s.streams.clone(),
        history: s.history.clone(),
        episode: s.episode,
        design_steps: s.design_steps,
        global_episode: s.global_episode,
        best: s.best.clone(),
        design_states: s.design_states.clone(),
        logs,
        guard: s.guard,
    };
    let state = serde_json::to_vec_pretty(&progress).expect("progress always serializes");
    let mut pop_tensors = s.pop.named_tensors();
    pop_tensors.extend(s.critics.named_tensors());
    let ind_tensors = s.ind.named_tensors();
    refuse_non_finite(FILES[1], &pop_tensors)?;
    refuse_non_finite(FILES[2], &ind_tensors)?;
    let pop = to_safetensors_bytes(&pop_tensors)?;
    let ind = to_safetensors_bytes(&ind_tensors)?;
    let mut buffers = Vec::new();
    s.buffers.write_to(&mut buffers)?;
    let start_states = encode_start_states(s.buffers.start_states())?;
    Ok(vec![(FILES[0], state), (FILES[1], pop), (FILES[2], ind), (FILES[3], buffers), (START_STATES, start_states)])
}

fn encode_start_states(states: &StartStates) -> Result<Vec<u8>, RunError> {
    let mut bytes = Vec::new();
    states.write_to(&mut bytes)?;
    Ok(bytes)
}

/// snapshot.json: what the networks of a snapshot had been trained on.
#[derive(Serialize, Deserialize)]
struct SnapshotInfo {
    /// ξ of every design trained on, in order.
    designs: Vec<Vec<f32>>,
    /// Training episodes done by then.
    global_episode: u64,
}

/// The bytes of each snapshot file: the population networks without their Adam moments (an
/// analysis never trains), so its networks take less than half of `pop.safetensors`.
fn encode_snapshot(s: &RunState) -> Result<Vec<(&'static str, Vec<u8>)>, RunError> {
    let info = SnapshotInfo { designs: s.history.iter().map(|r| r.xi.clone()).collect(), global_episode: s.global_episode };
    let info = serde_json::to_vec_pretty(&info).expect("snapshot info always serializes");
    let mut tensors = s.pop.named_tensors();
    tensors.extend(s.critics.named_tensors());
    tensors.retain(|t| !t.name.starts_with(ADAM_PREFIX));
    refuse_non_finite(SNAPSHOT_FILES[1], &tensors)?;
    let pop = to_safetensors_bytes(&tensors)?;
    let start_states = encode_start_states(s.buffers.start_states())?;
    Ok(vec![(SNAPSHOT_FILES[0], info), (SNAPSHOT_FILES[1], pop), (SNAPSHOT_FILES[2], start_states)])
}

/// Prefix of every optimiser tensor's name (`adam.q1.exp_avg…`, `adam.ensemble.0…`).
const ADAM_PREFIX: &str = "adam.";

/// Builds the checkpoint in a temp folder and renames it into place; on failure the temp
/// folder is removed and the checkpoints already there are untouched.
fn write_checkpoint_dir(root: &Path, name: &str, files: &[(&str, Vec<u8>)]) -> Result<(), RunError> {
    let tmp = root.join(format!(".{name}.tmp"));
    clear_leftovers(root);
    let written = (|| {
        injected_fault()?;
        fs::create_dir_all(&tmp)?;
        let mut manifest = Manifest::new();
        for (file, bytes) in files {
            injected_fault()?;
            write_atomic(&tmp.join(file), bytes)?;
            manifest.insert((*file).to_string(), (bytes.len() as u64, crc32c(bytes)));
        }
        let manifest = serde_json::to_vec_pretty(&manifest).expect("manifest always serializes");
        injected_fault()?;
        write_atomic(&tmp.join("manifest.json"), &manifest)?;
        injected_fault()?;
        replace_dir(&tmp, &root.join(name))
    })();
    if let Err(e) = written {
        let _ = fs::remove_dir_all(&tmp);
        return Err(RunError::io(&tmp, e));
    }
    injected_fault().and_then(|()| sync_dir(root)).map_err(|e| RunError::io(root, e))
}

/// Removes the temp folders (`.NAME.tmp`) that a killed write or replacement left in `root`.
fn clear_leftovers(root: &Path) {
    let Ok(entries) = fs::read_dir(root) else { return };
    for entry in entries.flatten() {
        let name = entry.file_name().to_string_lossy().into_owned();
        if name.starts_with('.') && name.ends_with(".tmp") {
            let _ = fs::remove_dir_all(entry.path());
        }
    }
}

/// Keeps the `keep` newest checkpoints.
fn rotate(root: &Path, keep: usize) -> Result<(), RunError> {
    let names = checkpoint_names(root)?;
    for old in names.iter().take(names.len().saturating_sub(keep)) {
        injected_fault().and_then(|()| fs::remove_dir_all(root.join(old))).map_err(|e| RunError::io(&root.join(old), e))?;
    }
    Ok(())
}

/// A step of the writer where a test makes the disk fail ([`tests::fail_at_step`]); a no-op
/// outside this crate's unit tests.
#[cfg(not(test))]
fn injected_fault() -> std::io::Result<()> {
    Ok(())
}

#[cfg(test)]
use tests::injected_fault;

/// Complete checkpoint folders, oldest first: ordered by their episode number, not by name,
/// as `ckpt-1000000` comes after `ckpt-999999`.
fn checkpoint_names(root: &Path) -> Result<Vec<String>, RunError> {
    let mut names: Vec<(u64, String)> = match fs::read_dir(root) {
        Ok(entries) => entries
            .filter_map(|e| e.ok()?.file_name().into_string().ok())
            .filter_map(|n| Some((n.strip_prefix("ckpt-")?.parse().ok()?, n)))
            .collect(),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Vec::new(),
        Err(e) => return Err(RunError::io(root, e)),
    };
    names.sort();
    Ok(names.into_iter().map(|(_, name)| name).collect())
}

/// Restores the newest checkpoint whose files match their manifest, cutting the logs back to
/// where they stood then; damaged newer ones are set aside (kept as `damaged-ckpt-N`). `None`
/// when the run has no checkpoint yet.
pub fn load_latest(dir: &mut RunDir, cfg: &ValidConfig) -> Result<Option<RunState>, RunError> {
    let root = dir.path("checkpoints");
    let Some(((state, logs, best_policy), damaged)) = newest(&root, |path| load(path, cfg))? else { return Ok(None) };
    dir.verify_results(&state.history, &logs)?;
    if let (Some(best), Some(policy)) = (&state.best, best_policy) {
        restore_best(dir, best, &policy, cfg.env())?;
    }
    for (bad, why) in &damaged {
        set_aside(&root, bad)?;
        eprintln!("warning: checkpoint {bad} skipped and kept as damaged-{bad}: {why}");
    }
    dir.truncate_logs(&logs)?;
    Ok(Some(state))
}

/// The whole state of the newest usable checkpoint of the run in `run_dir`, read only (to
/// fork from a finished run, as the fidelity protocol forks from its preset phase). `None`
/// when the run has no checkpoint yet.
pub fn read_state(run_dir: &Path, cfg: &ValidConfig) -> Result<Option<RunState>, RunError> {
    Ok(newest(&run_dir.join("checkpoints"), |path| load(path, cfg))?.map(|((state, ..), _)| state))
}

/// The designs of the newest usable checkpoint of the run in `run_dir`, as `designs.csv` lists
/// them (kind, ξ, μ at selection, returns, robust return), read only from its state.json (the
/// surrogate analysis reads them without decoding any network). `None` when the run has no
/// checkpoint yet.
pub fn read_history(run_dir: &Path) -> Result<Option<Vec<DesignRecord>>, RunError> {
    let history = newest(&run_dir.join("checkpoints"), |path| {
        let files = read_listed(path, &read_manifest(path)?, &FILES[..1])?;
        let progress: Progress = serde_json::from_slice(&files[0]).map_err(|e| RunError::corrupt(&path.join(FILES[0]), e))?;
        Ok(progress.history)
    })?;
    Ok(history.map(|(history, _)| history))
}

/// The population networks of a checkpoint or snapshot, with the start states and the designs
/// they had seen: all that the analyses and the report's maps read.
pub struct Networks {
    /// Population networks (Q_pop, π_pop); a snapshot's optimiser state is a fresh one.
    pub pop: Sac,
    /// The population's extra critics (Q′, ensemble).
    pub critics: PopCritics,
    /// The first state of every training episode so far.
    pub start_states: StartStates,
    /// ξ of every design so far, in order (in a checkpoint taken mid-design, the current one
    /// last).
    pub designs: Vec<Vec<f32>>,
    /// Training episodes done.
    pub global_episode: u64,
}

/// The networks of the newest usable checkpoint of the run in `run_dir`, read only: nothing in
/// the run directory changes (for analyses of a finished or running run). Reads state.json,
/// pop.safetensors and start_states.bin, or buffers.bin in a checkpoint older than that file.
/// `None` when the run has no checkpoint yet.
pub fn read_latest(run_dir: &Path, cfg: &ValidConfig) -> Result<Option<Networks>, RunError> {
    Ok(newest(&run_dir.join("checkpoints"), |path| read_checkpoint_networks(path, cfg))?.map(|(networks, _)| networks))
}

/// The networks after the first `designs` designs (1: after the first), from the run's
/// snapshot of that design boundary; a usage error naming `at_design` when there is none.
pub fn read_snapshot(run_dir: &Path, cfg: &ValidConfig, designs: usize) -> Result<Networks, RunError> {
    let available = snapshot_designs(run_dir)?;
    if !available.contains(&designs) {
        let allowed = match (available.first(), available.last()) {
            (Some(first), Some(last)) => format!("the run has snapshots after designs {first} to {last}"),
            _ => format!("the run has no snapshot in {SNAPSHOTS}/ (written at design boundaries since this version)"),
        };
        return Err(crate::ConfigError::from(coadapt_params::Invalid::because("at_design", designs, allowed)).into());
    }
    let path = run_dir.join(SNAPSHOTS).join(snapshot_name(designs));
    let files = read_listed(&path, &read_manifest(&path)?, &SNAPSHOT_FILES)?;
    let networks = decode_snapshot(&path, &files, cfg)?;
    if networks.designs.len() != designs {
        let why = format!("{} designs in a snapshot named after {designs}", networks.designs.len());
        return Err(RunError::corrupt(&path.join(SNAPSHOT_FILES[0]), why));
    }
    Ok(networks)
}

/// The design counts that have a snapshot, ascending (a temp folder of a write in progress is
/// not one).
pub fn snapshot_designs(run_dir: &Path) -> Result<Vec<usize>, RunError> {
    let root = run_dir.join(SNAPSHOTS);
    let mut designs: Vec<usize> = match fs::read_dir(&root) {
        Ok(entries) => entries.filter_map(|e| e.ok()?.file_name().into_string().ok()?.strip_prefix("design-")?.parse().ok()).collect(),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Vec::new(),
        Err(e) => return Err(RunError::io(&root, e)),
    };
    designs.sort_unstable();
    Ok(designs)
}

/// A checkpoint's networks, start states and designs, without decoding its buffers (unless it
/// predates `start_states.bin`) or its individual networks.
fn read_checkpoint_networks(path: &Path, cfg: &ValidConfig) -> Result<Networks, RunError> {
    let manifest = read_manifest(path)?;
    let states_file = if manifest.contains_key(START_STATES) { START_STATES } else { FILES[3] };
    let files = read_listed(path, &manifest, &[FILES[0], FILES[1], states_file])?;
    let corrupt = |name: &str| {
        let file = path.join(name);
        move |e: String| RunError::corrupt(&file, e)
    };
    let progress: Progress = serde_json::from_slice(&files[0]).map_err(|e| corrupt(FILES[0])(e.to_string()))?;
    let (pop, critics) = load_pop(cfg, &files[1]).map_err(corrupt(FILES[1]))?;
    check_progress(&progress, cfg, pop.obs_dim()).map_err(corrupt(FILES[0]))?;
    let start_states = if states_file == START_STATES {
        StartStates::read_from(&mut files[2].as_slice())
    } else {
        ReplayBuffers::read_from(&mut files[2].as_slice(), cfg.replay()).map(|b| b.start_states().clone())
    };
    let start_states = start_states.map_err(|e| corrupt(states_file)(e.to_string()))?;
    check_start_states(&start_states, pop.obs_dim()).map_err(corrupt(states_file))?;
    let designs = progress.history.into_iter().map(|r| r.xi).collect();
    Ok(Networks { pop, critics, start_states, designs, global_episode: progress.global_episode })
}

/// A snapshot's networks from its files, in [`SNAPSHOT_FILES`] order; an error names the file
/// at fault.
fn decode_snapshot(path: &Path, files: &[Vec<u8>], cfg: &ValidConfig) -> Result<Networks, RunError> {
    let corrupt = |i: usize| move |e: String| RunError::corrupt(&path.join(SNAPSHOT_FILES[i]), e);
    let info: SnapshotInfo = serde_json::from_slice(&files[0]).map_err(|e| corrupt(0)(e.to_string()))?;
    let space = cfg.env().design_space();
    for (i, xi) in info.designs.iter().enumerate() {
        space.check(xi).map_err(|e| corrupt(0)(format!("design {}: {e}", i + 1)))?;
    }
    let (pop, critics) = load_pop(cfg, &files[1]).map_err(corrupt(1))?;
    let start_states = StartStates::read_from(&mut files[2].as_slice()).map_err(|e| corrupt(2)(e.to_string()))?;
    check_start_states(&start_states, pop.obs_dim()).map_err(corrupt(2))?;
    Ok(Networks { pop, critics, start_states, designs: info.designs, global_episode: info.global_episode })
}

fn check_start_states(states: &StartStates, obs_dim: usize) -> Result<(), String> {
    if states.obs_dim() != obs_dim {
        return Err(format!("start states of {} columns, the env observes {obs_dim}", states.obs_dim()));
    }
    Ok(())
}

/// The population networks and extra critics of the run's config, loaded from the tensors of
/// a `pop.safetensors`; tensors it lacks (a snapshot leaves out the Adam moments) keep their
/// fresh values, as an analysis never trains.
fn load_pop(cfg: &ValidConfig, bytes: &[u8]) -> Result<(Sac, PopCritics), String> {
    let RunState { mut pop, mut critics, .. } = RunState::new(cfg);
    let mut tensors = finite_tensors(bytes)?;
    for t in pop.named_tensors().into_iter().chain(critics.named_tensors()) {
        tensors.entry(t.name).or_insert_with(|| (t.shape, t.data.to_vec()));
    }
    pop.load_named(&tensors).and_then(|()| critics.load_named(&tensors)).map_err(|e| e.to_string())?;
    Ok((pop, critics))
}

/// Checkpoint folders a reader refused: (name, why).
type Refused = Vec<(String, String)>;

/// The newest folder under `root` that `read` accepts, and the newer ones it refused with
/// why; an error when it refuses every one.
fn newest<T>(root: &Path, read: impl Fn(&Path) -> Result<T, RunError>) -> Result<Option<(T, Refused)>, RunError> {
    let mut names = checkpoint_names(root)?;
    let mut damaged = Refused::new();
    while let Some(name) = names.pop() {
        match read(&root.join(&name)) {
            Ok(found) => return Ok(Some((found, damaged))),
            Err(e) => damaged.push((name, e.to_string())),
        }
    }
    match damaged.first() {
        None => Ok(None),
        Some(_) => {
            Err(RunError::NoUsableCheckpoint(damaged.into_iter().map(|(n, why)| format!("{n}: {why}")).collect::<Vec<_>>().join("; ")))
        }
    }
}

/// Renames a damaged checkpoint out of the `ckpt-*` names, so that the resumed run, which
/// writes a checkpoint of that name again, does not overwrite the evidence.
fn set_aside(root: &Path, name: &str) -> Result<(), RunError> {
    let from = root.join(name);
    let to = (0..)
        .map(|n| root.join(if n == 0 { format!("damaged-{name}") } else { format!("damaged-{name}.{n}") }))
        .find(|p| !p.exists())
        .expect("some name is free");
    fs::rename(&from, to).map_err(|e| RunError::io(&from, e))
}

/// The checkpoint's state, log lengths and best policy (when it holds one).
fn load(path: &Path, cfg: &ValidConfig) -> Result<(RunState, LogLengths, Option<Vec<u8>>), RunError> {
    let manifest = read_manifest(path)?;
    let (state, logs) = decode(path, &read_listed(path, &manifest, &FILES)?, cfg)?;
    let best = match manifest.contains_key(BEST_POLICY) {
        true => Some(read_listed(path, &manifest, &[BEST_POLICY])?.remove(0)),
        false => None,
    };
    Ok((state, logs, best))
}

/// The state held by the checkpoint files at `path`, read in [`FILES`] order; an error names
/// the file at fault.
fn decode(path: &Path, files: &[Vec<u8>], cfg: &ValidConfig) -> Result<(RunState, LogLengths), RunError> {
    let corrupt = |i: usize| move |e: String| RunError::corrupt(&path.join(FILES[i]), e);
    let progress: Progress = serde_json::from_slice(&files[0]).map_err(|e| corrupt(0)(e.to_string()))?;
    let mut state = RunState::new(cfg);
    check_progress(&progress, cfg, state.pop.obs_dim()).map_err(corrupt(0))?;
    let pop = finite_tensors(&files[1]).map_err(corrupt(1))?;
    state.pop.load_named(&pop).and_then(|()| state.critics.load_named(&pop)).map_err(|e| corrupt(1)(e.to_string()))?;
    let ind = finite_tensors(&files[2]).map_err(corrupt(2))?;
    state.ind.load_named(&ind).map_err(|e| corrupt(2)(e.to_string()))?;
    state.buffers = ReplayBuffers::read_from(&mut files[3].as_slice(), cfg.replay()).map_err(|e| corrupt(3)(e.to_string()))?;
    state.streams = progress.streams;
    state.history = progress.history;
    state.episode = progress.episode;
    state.design_steps = progress.design_steps;
    state.global_episode = progress.global_episode;
    state.best = progress.best;
    state.design_states = progress.design_states;
    state.guard = progress.guard;
    state.apply_lr_scale();
    Ok((state, progress.logs))
}

/// What a state.json must satisfy for the loop to continue from it (its checksum only says it
/// is the file that was written; this says it fits the run's config).
fn check_progress(p: &Progress, cfg: &ValidConfig, obs_dim: usize) -> Result<(), String> {
    let Some(current) = p.history.last() else { return Err("no design in the history".into()) };
    if p.history.len() > cfg.designs().total {
        return Err(format!("{} designs, more than designs.total = {}", p.history.len(), cfg.designs().total));
    }
    let space = cfg.env().design_space();
    for (i, record) in p.history.iter().enumerate() {
        if record.index != i {
            return Err(format!("design {i} has index {}", record.index));
        }
        space.check(&record.xi).map_err(|e| format!("design {i}: {e}"))?;
    }
    let budget = cfg.designs().for_design(p.history.len() - 1);
    if p.episode != current.returns.len() || p.episode > budget.most_episodes() {
        return Err(format!("episode {} of design {} does not fit its {} returns", p.episode, current.index, current.returns.len()));
    }
    // Every episode takes one step at least, checked where the run reads the steps (an older
    // checkpoint of a run that reads none kept 0 of them).
    let least = if cfg.designs().counts_steps() { p.episode } else { 0 };
    if !(least..=p.episode * cfg.designs().steps_per_episode).contains(&p.design_steps) {
        return Err(format!("{} steps in {} episodes of 1 to {} steps", p.design_steps, p.episode, cfg.designs().steps_per_episode));
    }
    let episodes: usize = p.history.iter().map(|r| r.returns.len()).sum();
    if p.global_episode != episodes as u64 {
        return Err(format!("global episode {} but {episodes} returns in the history", p.global_episode));
    }
    if let Some(best) = &p.best
        && p.history.get(best.index).is_none_or(|r| r.xi != best.xi)
    {
        return Err(format!("the best design {} is not in the history", best.index));
    }
    let states = &p.design_states;
    if states.rows.checked_mul(states.cols) != Some(states.data.len()) || (states.rows > 0 && states.cols != obs_dim) {
        return Err(format!("start states of {} columns, the env observes {obs_dim}", states.cols));
    }
    if !(p.guard.lr_scale.is_finite() && p.guard.lr_scale > 0.0) {
        return Err(format!("guard.lr_scale = {}: must be finite and > 0", p.guard.lr_scale));
    }
    Ok(())
}

/// The tensors of safetensors `bytes`, unless one holds NaN or ±∞ (a checkpoint written
/// before the writer refused them, or damaged in a way its checksum missed).
fn finite_tensors(bytes: &[u8]) -> Result<TensorMap, String> {
    let tensors = from_safetensors_bytes(bytes).map_err(|e| e.to_string())?;
    match tensors.iter().find(|(_, (_, values))| values.iter().any(|v| !v.is_finite())) {
        Some((name, _)) => Err(format!("tensor `{name}` holds a non-finite value")),
        None => Ok(tensors),
    }
}

/// The manifest of the checkpoint or snapshot at `path`.
fn read_manifest(path: &Path) -> Result<Manifest, RunError> {
    let file = path.join("manifest.json");
    let bytes = fs::read(&file).map_err(|e| RunError::io(&file, e))?;
    serde_json::from_slice(&bytes).map_err(|e| RunError::corrupt(path, e))
}

/// Reads the files `names` at `path`, in that order, each checked against `manifest`.
fn read_listed(path: &Path, manifest: &Manifest, names: &[&str]) -> Result<Vec<Vec<u8>>, RunError> {
    names
        .iter()
        .map(|&name| {
            let bytes = fs::read(path.join(name)).map_err(|e| RunError::io(&path.join(name), e))?;
            let expected = manifest.get(name).ok_or_else(|| RunError::corrupt(path, format!("{name} not in manifest")))?;
            if (bytes.len() as u64, crc32c(&bytes)) != *expected {
                return Err(RunError::corrupt(path, format!("{name} does not match its checksum (torn write?)")));
            }
            Ok(bytes)
        })
        .collect()
}

/// Saves the best design so far under `best/`: the policy that reached it, the design, and
/// the body's MJCF model at that design.
pub fn save_best(dir: &RunDir, best: &BestDesign, ind: &Sac, env: &EnvKind) -> Result<(), RunError> {
    refuse_non_finite("best/policy.safetensors", &ind.policy.named_tensors("policy"))?;
    ind.save_policy(&dir.path("best/policy.safetensors"), &best.xi)?;
    write_best_design(dir, best, env)
}

/// Puts `best/` back as a checkpoint held it: its best design and that policy's file bytes.
fn restore_best(dir: &RunDir, best: &BestDesign, policy: &[u8], env: &EnvKind) -> Result<(), RunError> {
    dir.write("best/policy.safetensors", policy)?;
    write_best_design(dir, best, env)
}

/// `best/design.json` and `best/body.xml`, the model a user can simulate elsewhere or build.
fn write_best_design(dir: &RunDir, best: &BestDesign, env: &EnvKind) -> Result<(), RunError> {
    let json = serde_json::to_vec_pretty(best).expect("best design always serializes");
    dir.write("best/body.xml", env.mjcf(&best.xi)?.as_bytes())?;
    dir.write("best/design.json", &json)?;
    Ok(())
}

#[cfg(test)]
mod fuzz;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Config;
    use std::cell::Cell;

    thread_local! {
        /// Writer steps that still succeed before the injected failure (`None`: none).
        static STEPS_BEFORE_FAULT: Cell<Option<usize>> = const { Cell::new(None) };
    }

    /// Makes the writer's step number `n` (0-based, counted by [`injected_fault`]) fail as a
    /// full disk does.
    fn fail_at_step(n: usize) {
        STEPS_BEFORE_FAULT.set(Some(n));
    }

    pub(super) fn injected_fault() -> std::io::Result<()> {
        match STEPS_BEFORE_FAULT.get() {
            None => Ok(()),
            Some(0) => {
                STEPS_BEFORE_FAULT.set(None);
                Err(std::io::Error::new(std::io::ErrorKind::StorageFull, "injected: no space left on device"))
            }
            Some(n) => {
                STEPS_BEFORE_FAULT.set(Some(n - 1));
                Ok(())
            }
        }
    }

    fn smoke() -> ValidConfig {
        Config::load("smoke").unwrap().check().unwrap()
    }

    /// The state after `episodes` episodes on the first preset.
    fn set_episodes(s: &mut RunState, cfg: &ValidConfig, episodes: usize) {
        s.history = vec![DesignRecord {
            index: 0,
            kind: crate::DesignKind::Preset,
            objective: "preset".into(),
            xi: cfg.env().presets()[0].clone(),
            mu: None,
            sigma: None,
            mu_after: None,
            sigma_after: None,
            returns: vec![0.5; episodes],
            robust_return: None,
        }];
        (s.episode, s.global_episode) = (episodes, episodes as u64);
    }

    /// Reads the checkpoint's files, in [`FILES`] order, after checking them against the manifest.
    pub(super) fn read_verified(path: &Path) -> Result<Vec<Vec<u8>>, RunError> {
        read_listed(path, &read_manifest(path)?, &FILES)
    }

    /// Bug: a rollback's checkpoint, which has the episode number of the one it restored,
    /// replaced it by deleting it first, so a write failing or killed in between left no
    /// checkpoint at all with `checkpoint.keep = 1`. Now it is swapped in whole: whatever step
    /// fails, the name holds a complete checkpoint, the old one until the new one is in place.
    #[test]
    fn a_checkpoint_rewritten_under_its_name_stays_whole_whatever_step_fails() {
        let cfg = smoke();
        for step in 0.. {
            let (tmp, mut dir, mut s) = run_with_checkpoints(&cfg, &[2]);
            s.guard.rollbacks = 1;
            fail_at_step(step);
            let written = save(&mut dir, &cfg, &mut s).is_ok();
            STEPS_BEFORE_FAULT.set(None);
            let restored = load_latest(&mut dir, &cfg).unwrap().unwrap_or_else(|| panic!("failure at step {step}: no checkpoint"));
            assert_eq!(restored.global_episode, 2);
            if written {
                assert_eq!(restored.guard.rollbacks, 1, "the new one in place");
                let names: Vec<String> =
                    fs::read_dir(tmp.path().join("checkpoints")).unwrap().map(|e| e.unwrap().file_name().into_string().unwrap()).collect();
                assert_eq!(names, ["ckpt-000002"], "no temp folder left");
                break;
            }
        }
    }

    /// A fresh run directory and state of `cfg`, with checkpoints after the episodes `at`.
    fn run_with_checkpoints(cfg: &ValidConfig, at: &[usize]) -> (tempfile::TempDir, RunDir, RunState) {
        let tmp = tempfile::tempdir().unwrap();
        let mut dir = RunDir::create(tmp.path()).unwrap();
        let mut s = RunState::new(cfg);
        for &episodes in at {
            set_episodes(&mut s, cfg, episodes);
            dir.write_designs(&s.history).unwrap();
            save(&mut dir, cfg, &mut s).unwrap();
        }
        (tmp, dir, s)
    }

    fn newest_episode(dir: &mut RunDir, cfg: &ValidConfig) -> u64 {
        load_latest(dir, cfg).unwrap().expect("a checkpoint").global_episode
    }

    fn owned(tensors: Vec<NamedTensor<'_>>) -> TensorMap {
        tensors.into_iter().map(|t| (t.name, (t.shape, t.data.to_vec()))).collect()
    }

    #[test]
    fn non_finite_network_or_optimiser_tensors_are_never_written() {
        let cfg = smoke();
        let (_tmp, mut dir, mut s) = run_with_checkpoints(&cfg, &[1]);
        set_episodes(&mut s, &cfg, 2);
        let good_policy = s.ind.policy.net.clone();
        s.ind.policy.net.layers_mut()[0].weight.data[3] = f32::NAN;
        let err = save(&mut dir, &cfg, &mut s).unwrap_err();
        assert!(
            matches!(&err, RunError::NonFinite { file: "ind.safetensors", tensor, index: 3, .. } if tensor == "policy.fc0.weight"),
            "{err}"
        );
        assert!(err.to_string().contains("tensor `policy.fc0.weight` holds NaN"), "{err}");
        let best = BestDesign { index: 0, episode: 0, eval_return: 1.0, xi: vec![1.0; 6], median_return: None };
        let err = save_best(&dir, &best, &s.ind, cfg.env()).unwrap_err();
        assert!(matches!(&err, RunError::NonFinite { file: "best/policy.safetensors", .. }), "{err}");
        assert!(!dir.path("best/policy.safetensors").exists(), "no NaN policy on disk");

        s.ind.policy.net = good_policy;
        let mut tensors = owned(s.pop.named_tensors());
        tensors.get_mut("adam.q2.exp_avg_sq.last_fc.bias").unwrap().1[0] = f32::INFINITY;
        s.pop.load_named(&tensors).unwrap();
        let err = save(&mut dir, &cfg, &mut s).unwrap_err();
        assert!(
            matches!(&err, RunError::NonFinite { file: "pop.safetensors", tensor, .. } if tensor == "adam.q2.exp_avg_sq.last_fc.bias"),
            "{err}"
        );
        assert_eq!(checkpoint_names(&dir.path("checkpoints")).unwrap(), ["ckpt-000001"]);
        assert_eq!(newest_episode(&mut dir, &cfg), 1, "the last good checkpoint is the newest");
    }

    #[test]
    fn a_checkpoint_holding_non_finite_weights_is_skipped_on_load() {
        let cfg = smoke();
        let (_tmp, mut dir, s) = run_with_checkpoints(&cfg, &[1]);
        // A checkpoint 2 whose files match their manifest but whose Q1 holds NaN.
        let mut files = encode(&s, LogLengths::default()).unwrap();
        let mut pop = owned(s.pop.named_tensors());
        pop.get_mut("q1.fc0.bias").unwrap().1[0] = f32::NAN;
        let views: Vec<NamedTensor<'_>> =
            pop.iter().map(|(name, (shape, data))| NamedTensor { name: name.clone(), shape: shape.clone(), data }).collect();
        files[1].1 = to_safetensors_bytes(&views).unwrap();
        write_checkpoint_dir(&dir.path("checkpoints"), "ckpt-000002", &files).unwrap();
        assert_eq!(newest_episode(&mut dir, &cfg), 1);
    }

    /// A state.json whose checksum matches but whose content cannot belong to this run (a
    /// hand edit, another run's file): a design vector of the wrong length or out of the
    /// body's bounds, counters that disagree with the history.
    #[test]
    fn a_state_json_that_does_not_fit_the_config_is_refused() {
        let cfg = smoke();
        type Damage = fn(&mut RunState);
        let damages: [(Damage, &str); 5] = [
            (|s| s.history[0].xi.truncate(3), "design 0: "),
            (|s| s.history[0].xi[2] = 9.0, "design 0: "),
            (|s| s.global_episode += 1, "global episode"),
            (|s| s.history[0].index = 4, "design 0 has index 4"),
            (|s| s.design_steps = 101, "101 steps in 2 episodes of 1 to 50 steps"),
        ];
        for (damage, expected) in damages {
            let (_tmp, mut dir, mut s) = run_with_checkpoints(&cfg, &[]);
            set_episodes(&mut s, &cfg, 2);
            damage(&mut s);
            let files = encode(&s, LogLengths::default()).unwrap();
            write_checkpoint_dir(&dir.path("checkpoints"), "ckpt-000002", &files).unwrap();
            let err = load_latest(&mut dir, &cfg).err().expect("refused").to_string();
            assert!(err.contains("state.json: corrupt") && err.contains(expected), "{expected}: {err}");
        }
    }

    /// A run that reads its designs' steps (here: updates per step) refuses a checkpoint whose
    /// episodes took fewer steps than there are episodes; a run that reads none takes the 0
    /// steps of a checkpoint written before they were kept.
    #[test]
    fn too_few_steps_are_refused_only_where_the_run_reads_them() {
        let per_episode = smoke();
        let mut per_step = per_episode.get().clone();
        per_step.designs.updates = crate::config::UpdateSchedule::PerStep;
        let per_step = per_step.check().unwrap();
        for (cfg, steps, refused) in [(&per_episode, 0, false), (&per_step, 0, true), (&per_step, 1, true), (&per_step, 2, false)] {
            let (_tmp, mut dir, mut s) = run_with_checkpoints(cfg, &[]);
            set_episodes(&mut s, cfg, 2);
            s.design_steps = steps;
            let files = encode(&s, LogLengths::default()).unwrap();
            write_checkpoint_dir(&dir.path("checkpoints"), "ckpt-000002", &files).unwrap();
            match load_latest(&mut dir, cfg) {
                Err(err) => {
                    assert!(refused && err.to_string().contains(&format!("{steps} steps in 2 episodes of 1 to 50")), "{steps}: {err}")
                }
                Ok(state) => assert!(!refused && state.is_some_and(|s| s.design_steps == steps), "{steps} steps taken"),
            }
        }
    }

    /// Bug: state.json went through serde_json, which writes NaN and ±∞ as `null` and then
    /// cannot read them back as f32: a run whose evaluation or design estimate was NaN (a
    /// diverging critic) wrote checkpoints it could never resume from.
    #[test]
    fn non_finite_returns_and_estimates_survive_a_checkpoint() {
        let cfg = smoke();
        let (_tmp, mut dir, mut s) = run_with_checkpoints(&cfg, &[]);
        set_episodes(&mut s, &cfg, 3);
        let record = &mut s.history[0];
        record.returns = vec![f32::NAN, f32::INFINITY, -1.5];
        (record.mu, record.sigma, record.mu_after, record.sigma_after) = (Some(f32::NEG_INFINITY), Some(f32::NAN), Some(0.25), None);
        s.best = Some(BestDesign { index: 0, episode: 0, eval_return: f32::NAN, xi: record.xi.clone(), median_return: None });
        dir.write_designs(&s.history).unwrap();
        save(&mut dir, &cfg, &mut s).unwrap();
        let loaded = load_latest(&mut dir, &cfg).unwrap().unwrap();
        let bits = |r: &DesignRecord| {
            (r.returns.iter().map(|v| v.to_bits()).collect::<Vec<_>>(), r.mu.map(f32::to_bits), r.sigma.map(f32::to_bits), r.mu_after)
        };
        assert_eq!(bits(&loaded.history[0]), bits(&s.history[0]));
        assert!(loaded.best.unwrap().eval_return.is_nan());
    }

    /// A full disk (or a read-only folder) at any step of the writer: the checkpoints already
    /// there stay readable, the newest one is the last that completed, no temp folder is left;
    /// the design's snapshot, written first, is whole or absent.
    #[test]
    fn a_write_failing_at_any_step_keeps_the_last_good_checkpoint() {
        let cfg = smoke();
        let mut failed_steps = 0;
        for step in 0.. {
            let (_tmp, mut dir, mut s) = run_with_checkpoints(&cfg, &[1, 2]);
            set_episodes(&mut s, &cfg, 3); // the end of the first design: a snapshot too
            fail_at_step(step);
            let result = save(&mut dir, &cfg, &mut s);
            STEPS_BEFORE_FAULT.set(None);
            let Err(err) = result else { break };
            failed_steps += 1;
            assert!(err.to_string().contains("injected: no space left on device"), "step {step}: {err}");
            for folder in ["checkpoints", SNAPSHOTS] {
                let leftovers: Vec<String> = fs::read_dir(dir.path(folder))
                    .map(|d| d.map(|e| e.unwrap().file_name().into_string().unwrap()).filter(|n| n.starts_with('.')).collect())
                    .unwrap_or_default();
                assert!(leftovers.is_empty(), "step {step}: {folder}/{leftovers:?}");
            }
            let root = dir.path("checkpoints");
            for name in checkpoint_names(&root).unwrap() {
                read_verified(&root.join(&name)).unwrap_or_else(|e| panic!("step {step}: {name}: {e}"));
            }
            // Steps 0–6 write the snapshot (create, three files, manifest, rename, folder
            // sync), 7–15 the checkpoint, whose rename is step 14; 16 is the rotation.
            let snapshot = read_snapshot(dir.root(), &cfg, 1);
            assert_eq!(snapshot.is_ok(), step >= 6, "failure at step {step}: {:?}", snapshot.err());
            let expected = if step <= 14 { 2 } else { 3 };
            assert_eq!(newest_episode(&mut dir, &cfg), expected, "failure at step {step}");
        }
        assert_eq!(
            failed_steps, 17,
            "snapshot: create, three files, manifest, rename, sync; checkpoint: create, five files, manifest, rename, sync; rotation"
        );
    }

    /// A save inside a design writes no snapshot; the one at its end writes the snapshot of
    /// that design, with the population networks as they are then, less the Adam moments.
    #[test]
    fn a_snapshot_is_written_at_design_boundaries_only_and_holds_the_networks() {
        let cfg = smoke();
        let (_tmp, mut dir, mut s) = run_with_checkpoints(&cfg, &[1, 2]);
        assert_eq!(snapshot_designs(dir.root()).unwrap(), Vec::<usize>::new(), "episodes 1 and 2 of 3: inside the design");
        set_episodes(&mut s, &cfg, 3);
        s.buffers.start_design(&s.history[0].xi).unwrap();
        s.buffers.push_start_state(&vec![0.25; s.pop.obs_dim()]).unwrap();
        save(&mut dir, &cfg, &mut s).unwrap();
        assert_eq!(snapshot_designs(dir.root()).unwrap(), [1]);
        let snapshot = read_snapshot(dir.root(), &cfg, 1).unwrap();
        assert_eq!(snapshot.designs, [s.history[0].xi.clone()]);
        assert_eq!((snapshot.global_episode, &snapshot.start_states), (3, s.buffers.start_states()));
        let weights = |sac: &Sac| owned(sac.named_tensors().into_iter().filter(|t| !t.name.starts_with(ADAM_PREFIX)).collect());
        assert_eq!(weights(&snapshot.pop), weights(&s.pop));
        let size = |path: std::path::PathBuf| fs::metadata(path).unwrap().len();
        let (snap, full) =
            (size(dir.path("snapshots/design-0001/pop.safetensors")), size(dir.path("checkpoints/ckpt-000003/pop.safetensors")));
        assert!(2 * snap < full, "no optimiser moments in a snapshot: {snap} bytes against {full}");
        let err = read_snapshot(dir.root(), &cfg, 2).err().expect("no snapshot after design 2").to_string();
        assert!(err.contains("at_design = 2") && err.contains("after designs 1 to 1"), "{err}");
    }

    /// What the report and the analyses read of a checkpoint: the start states from their own
    /// file (buffers.bin is not opened), and from buffers.bin in a checkpoint older than that
    /// file, whose manifest does not list it.
    #[test]
    fn the_networks_are_read_without_the_buffers_and_from_checkpoints_older_than_start_states_bin() {
        let cfg = smoke();
        let (tmp, mut dir, mut s) = run_with_checkpoints(&cfg, &[]);
        set_episodes(&mut s, &cfg, 2);
        s.buffers.start_design(&s.history[0].xi).unwrap();
        for v in [0.5, -1.5] {
            s.buffers.push_start_state(&vec![v; s.pop.obs_dim()]).unwrap();
        }
        dir.write_designs(&s.history).unwrap();
        save(&mut dir, &cfg, &mut s).unwrap();
        let ckpt = dir.path("checkpoints/ckpt-000002");
        let whole = fs::read(ckpt.join(FILES[3])).unwrap();
        fs::remove_file(ckpt.join(FILES[3])).unwrap();
        let read = read_latest(tmp.path(), &cfg).unwrap().expect("a checkpoint");
        assert_eq!(&read.start_states, s.buffers.start_states());
        assert_eq!((read.designs, read.global_episode), (vec![s.history[0].xi.clone()], 2));
        assert_eq!(owned(read.pop.named_tensors()), owned(s.pop.named_tensors()), "a checkpoint's networks load with their optimisers");

        // As written before start_states.bin existed.
        fs::write(ckpt.join(FILES[3]), &whole).unwrap();
        fs::remove_file(ckpt.join(START_STATES)).unwrap();
        let mut manifest = read_manifest(&ckpt).unwrap();
        manifest.remove(START_STATES);
        fs::write(ckpt.join("manifest.json"), serde_json::to_vec(&manifest).unwrap()).unwrap();
        assert_eq!(&read_latest(tmp.path(), &cfg).unwrap().unwrap().start_states, s.buffers.start_states());
        assert_eq!(load_latest(&mut dir, &cfg).unwrap().unwrap().buffers, s.buffers, "and it still resumes");
    }

    /// Bug: checkpoints were ordered by name, so past episode 999 999 `ckpt-1000000` sorted
    /// before `ckpt-999999`: the resume took the older one and the rotation deleted the newest.
    #[test]
    fn checkpoints_are_ordered_by_episode_past_six_digits() {
        let tmp = tempfile::tempdir().unwrap();
        for name in ["ckpt-1000000", "ckpt-999998", "ckpt-999999", ".ckpt-1000001.tmp", "damaged-ckpt-999997"] {
            fs::create_dir(tmp.path().join(name)).unwrap();
        }
        assert_eq!(checkpoint_names(tmp.path()).unwrap(), ["ckpt-999998", "ckpt-999999", "ckpt-1000000"]);
        rotate(tmp.path(), 2).unwrap();
        assert_eq!(checkpoint_names(tmp.path()).unwrap(), ["ckpt-999999", "ckpt-1000000"], "the oldest was rotated out");
    }

    #[test]
    fn too_little_free_space_is_refused_before_writing() {
        let tmp = tempfile::tempdir().unwrap();
        check_free_space(tmp.path(), 4096).unwrap();
        let err = check_free_space(tmp.path(), u64::MAX / 4).unwrap_err();
        assert!(matches!(err, RunError::DiskFull { needed, .. } if needed > u64::MAX / 4), "{err}");
        assert!(err.to_string().contains("not enough free disk space for a checkpoint"), "{err}");
    }
}
