//! Checkpoints: the whole [`RunState`] at a design boundary (or every K episodes), written so
//! that a kill at any moment leaves the previous checkpoint usable.
//!
//! ```text
//! checkpoints/ckpt-000123/state.json        streams, history, counters, best, log lengths
//! checkpoints/ckpt-000123/pop.safetensors   population networks (+ Q′ / ensemble) with Adam moments
//! checkpoints/ckpt-000123/ind.safetensors   individual networks with their Adam moments
//! checkpoints/ckpt-000123/buffers.bin       individual, population and start-state buffers
//! checkpoints/ckpt-000123/manifest.json     size and CRC-32C of each file above
//! ```
//! A checkpoint is built in a temp folder and renamed into place, so a folder named
//! `ckpt-*` is always complete; one whose files do not match their manifest (a torn disk write)
//! is skipped for the previous one.

use crate::guard::GuardState;
use crate::config::ValidConfig;
use crate::fsio::{crc32c, sync_dir, write_atomic};
use crate::rundir::{BestDesign, DesignRecord, LogLengths, RunDir};
use crate::state::{RunState, Streams};
use crate::RunError;
use coadapt_nn::{from_safetensors_bytes, to_safetensors_bytes, Matrix};
use coadapt_sac::{ReplayBuffers, Sac};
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

const FILES: [&str; 4] = ["state.json", "pop.safetensors", "ind.safetensors", "buffers.bin"];

/// Writes the state as the newest checkpoint and drops the oldest beyond `checkpoint.keep`.
pub fn save(dir: &mut RunDir, cfg: &ValidConfig, s: &mut RunState) -> Result<(), RunError> {
    let logs = dir.sync_logs()?;
    let root = dir.path("checkpoints");
    let name = format!("ckpt-{:06}", s.global_episode);
    let files = encode(s, logs)?;
    write_checkpoint_dir(&root, &name, &files)?;
    rotate(&root, cfg.checkpoint.keep)
}

/// The bytes of each checkpoint file.
fn encode(s: &RunState, logs: LogLengths) -> Result<Vec<(&'static str, Vec<u8>)>, RunError> {
    let progress = Progress {
        streams: s.streams.clone(),
        history: s.history.clone(),
        episode: s.episode,
        global_episode: s.global_episode,
        best: s.best.clone(),
        design_states: s.design_states.clone(),
        logs,
        guard: s.guard,
    };
    let state = serde_json::to_vec_pretty(&progress).expect("progress always serializes");
    let mut pop_tensors = s.pop.named_tensors();
    pop_tensors.extend(s.critics.named_tensors());
    let pop = to_safetensors_bytes(&pop_tensors)?;
    let ind = to_safetensors_bytes(&s.ind.named_tensors())?;
    let mut buffers = Vec::new();
    s.buffers.write_to(&mut buffers)?;
    Ok(vec![(FILES[0], state), (FILES[1], pop), (FILES[2], ind), (FILES[3], buffers)])
}

fn write_checkpoint_dir(root: &Path, name: &str, files: &[(&str, Vec<u8>)]) -> Result<(), RunError> {
    let tmp = root.join(format!(".{name}.tmp"));
    let io = |e| RunError::io(&tmp, e);
    let _ = fs::remove_dir_all(&tmp);
    fs::create_dir_all(&tmp).map_err(io)?;
    let mut manifest = Manifest::new();
    for (file, bytes) in files {
        write_atomic(&tmp.join(file), bytes).map_err(io)?;
        manifest.insert((*file).to_string(), (bytes.len() as u64, crc32c(bytes)));
    }
    let manifest = serde_json::to_vec_pretty(&manifest).expect("manifest always serializes");
    write_atomic(&tmp.join("manifest.json"), &manifest).map_err(io)?;
    let target = root.join(name);
    let _ = fs::remove_dir_all(&target);
    fs::rename(&tmp, &target).map_err(io)?;
    sync_dir(root).map_err(|e| RunError::io(root, e))
}

/// Keeps the `keep` newest checkpoints.
fn rotate(root: &Path, keep: usize) -> Result<(), RunError> {
    let names = checkpoint_names(root)?;
    for old in names.iter().take(names.len().saturating_sub(keep)) {
        fs::remove_dir_all(root.join(old)).map_err(|e| RunError::io(&root.join(old), e))?;
    }
    Ok(())
}

/// Complete checkpoint folders, oldest first.
fn checkpoint_names(root: &Path) -> Result<Vec<String>, RunError> {
    let mut names: Vec<String> = match fs::read_dir(root) {
        Ok(entries) => entries
            .filter_map(|e| e.ok()?.file_name().into_string().ok())
            .filter(|n| n.starts_with("ckpt-"))
            .collect(),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Vec::new(),
        Err(e) => return Err(RunError::io(root, e)),
    };
    names.sort();
    Ok(names)
}

/// Restores the newest checkpoint whose files match their manifest, cutting the logs back to
/// where they stood then. `None` when the run has no checkpoint yet.
pub fn load_latest(dir: &mut RunDir, cfg: &ValidConfig) -> Result<Option<RunState>, RunError> {
    let Some((state, logs)) = newest_usable(&dir.path("checkpoints"), cfg)? else { return Ok(None) };
    dir.truncate_logs(&logs)?;
    Ok(Some(state))
}

/// The newest usable checkpoint of the run in `run_dir`, read only: the logs are left as they
/// are (for analyses of a finished or running run).
pub fn read_latest(run_dir: &Path, cfg: &ValidConfig) -> Result<Option<RunState>, RunError> {
    Ok(newest_usable(&run_dir.join("checkpoints"), cfg)?.map(|(state, _)| state))
}

/// The newest checkpoint under `root` whose files match their manifest, skipping (with a
/// warning) newer damaged ones; an error when every one is damaged.
fn newest_usable(root: &Path, cfg: &ValidConfig) -> Result<Option<(RunState, LogLengths)>, RunError> {
    let mut names = checkpoint_names(root)?;
    let mut failures = Vec::new();
    while let Some(name) = names.pop() {
        match load(&root.join(&name), cfg) {
            Ok(found) => {
                for (bad, why) in &failures {
                    eprintln!("warning: checkpoint {bad} skipped: {why}");
                }
                return Ok(Some(found));
            }
            Err(e) => failures.push((name, e.to_string())),
        }
    }
    match failures.first() {
        None => Ok(None),
        Some(_) => Err(RunError::NoUsableCheckpoint(
            failures.into_iter().map(|(n, why)| format!("{n}: {why}")).collect::<Vec<_>>().join("; "),
        )),
    }
}

fn load(path: &Path, cfg: &ValidConfig) -> Result<(RunState, LogLengths), RunError> {
    let files = read_verified(path)?;
    let progress: Progress = serde_json::from_slice(&files[0]).map_err(|e| RunError::corrupt(path, e))?;
    let mut state = RunState::new(cfg);
    let pop = from_safetensors_bytes(&files[1])?;
    state.pop.load_named(&pop)?;
    state.critics.load_named(&pop)?;
    state.ind.load_named(&from_safetensors_bytes(&files[2])?)?;
    state.buffers = ReplayBuffers::read_from(&mut files[3].as_slice(), cfg.replay())?;
    state.streams = progress.streams;
    state.history = progress.history;
    state.episode = progress.episode;
    state.global_episode = progress.global_episode;
    state.best = progress.best;
    state.design_states = progress.design_states;
    state.guard = progress.guard;
    state.apply_lr_scale();
    Ok((state, progress.logs))
}

/// Reads the checkpoint's files, in [`FILES`] order, after checking them against the manifest.
fn read_verified(path: &Path) -> Result<Vec<Vec<u8>>, RunError> {
    let read = |name: &str| fs::read(path.join(name)).map_err(|e| RunError::io(&path.join(name), e));
    let manifest: Manifest = serde_json::from_slice(&read("manifest.json")?).map_err(|e| RunError::corrupt(path, e))?;
    FILES
        .iter()
        .map(|&name| {
            let bytes = read(name)?;
            let expected = manifest.get(name).ok_or_else(|| RunError::corrupt(path, format!("{name} not in manifest")))?;
            if (bytes.len() as u64, crc32c(&bytes)) != *expected {
                return Err(RunError::corrupt(path, format!("{name} does not match its checksum (torn write?)")));
            }
            Ok(bytes)
        })
        .collect()
}

/// Saves the best design so far and the policy that reached it under `best/`.
pub fn save_best(dir: &RunDir, best: &BestDesign, ind: &Sac) -> Result<(), RunError> {
    ind.save_policy(&dir.path("best/policy.safetensors"), &best.xi)?;
    let json = serde_json::to_vec_pretty(best).expect("best design always serializes");
    dir.write("best/design.json", &json)?;
    Ok(())
}
