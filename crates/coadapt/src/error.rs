//! The crate's error types: a config that is not valid (a usage error) and why a run stopped.

use crate::rundir;
use coadapt_params::Invalid;
use std::path::{Path, PathBuf};

/// A config field that is out of its allowed range, or a file that is not a config.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The TOML does not parse or does not match the schema (unknown key, wrong type).
    #[error("{0}")]
    Parse(String),
    /// A field's value is not allowed (its dotted path as in the file).
    #[error(transparent)]
    Invalid(#[from] Invalid),
    /// `--config NAME` names neither a file nor a shipped preset.
    #[error("no config file or preset named '{name}' (presets: {known})")]
    UnknownPreset {
        /// The name asked for.
        name: String,
        /// The shipped presets, comma-separated.
        known: String,
    },
}

/// Why a run stopped with an error.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// The config is invalid (a usage error: exit code 2).
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// Resuming with a config that differs from the run's own.
    #[error("the config differs from the one the run in {dir} was started with:\n{diff}\n(pass --force to resume anyway)")]
    ConfigChanged {
        /// The run directory.
        dir: PathBuf,
        /// The lines that differ.
        diff: String,
    },
    /// Resuming a run whose body spec (or its model) changed since the run started.
    #[error(
        "the body {body} is not the one the run in {dir} was started with ({file} there differs; it holds the run's own): \
         restore the spec, or start a new run (--force resumes anyway)"
    )]
    BodyChanged {
        /// The run directory.
        dir: PathBuf,
        /// The record that differs, `body/spec.toml` or `body/model.xml`.
        file: String,
        /// The body as the config names it.
        body: String,
    },
    /// The run directory cannot be used.
    #[error(transparent)]
    RunDir(#[from] rundir::RunDirError),
    /// The body or design was rejected by the env.
    #[error(transparent)]
    Env(#[from] coadapt_env::EnvError),
    /// A buffer or SAC operation failed.
    #[error(transparent)]
    Sac(#[from] coadapt_sac::SacError),
    /// Network I/O failed.
    #[error(transparent)]
    Nn(#[from] coadapt_nn::NnError),
    /// The design search could not run.
    #[error(transparent)]
    Select(#[from] coadapt_design::SelectError),
    /// The networks do not fit the design search.
    #[error(transparent)]
    PolicyQ(#[from] coadapt_design::PolicyQError),
    /// A file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// What the OS said.
        source: std::io::Error,
    },
    /// A file exists but does not hold what it should.
    #[error("{path}: corrupt: {reason}")]
    Corrupt {
        /// The file or folder.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// The run was asked to stop; it checkpointed first.
    #[error("stopped after a checkpoint; continue with `coadapt run --resume {}`", dir.display())]
    Interrupted {
        /// The run directory.
        dir: PathBuf,
    },
    /// A critic diverged again after `max_rollbacks` rollbacks (or before any checkpoint).
    #[error(
        "{what} = {value} at episode {episode}: the critics diverged {why}; lower sac.q_lr / sac.policy_lr \
         or loosen [guard], then `coadapt run --resume {}`",
        dir.display()
    )]
    Diverged {
        /// The run directory.
        dir: PathBuf,
        /// The metric that diverged.
        what: &'static str,
        /// Its value.
        value: f32,
        /// Global training episode it happened in.
        episode: u64,
        /// Why the guard gave up.
        why: String,
    },
    /// Every checkpoint of the run is damaged.
    #[error("no usable checkpoint: {0}")]
    NoUsableCheckpoint(String),
    /// A network or optimiser tensor holds NaN or ±∞: neither a checkpoint nor the best policy
    /// is written, so the last good ones stay.
    #[error("refusing to write {file}: tensor `{tensor}` holds {value} at index {index}; the last good checkpoint is kept")]
    NonFinite {
        /// The file the tensor belongs to (`pop.safetensors`, `ind.safetensors`,
        /// `best/policy.safetensors`).
        file: &'static str,
        /// The tensor's checkpoint name, e.g. `policy.fc0.weight`.
        tensor: String,
        /// Position of the first non-finite value.
        index: usize,
        /// That value.
        value: f32,
    },
    /// The file system holding the run has too little free space for the next checkpoint.
    #[error(
        "{path}: not enough free disk space for a checkpoint: {needed} bytes needed (with a margin), {available} available; the last good checkpoint is kept"
    )]
    DiskFull {
        /// The checkpoint folder.
        path: PathBuf,
        /// Bytes the checkpoint needs, margin included.
        needed: u64,
        /// Bytes available to the run's user.
        available: u64,
    },
}

impl RunError {
    pub(crate) fn io(path: &Path, source: std::io::Error) -> Self {
        Self::Io { path: path.to_path_buf(), source }
    }

    pub(crate) fn corrupt(path: &Path, reason: impl ToString) -> Self {
        Self::Corrupt { path: path.to_path_buf(), reason: reason.to_string() }
    }

    /// True for errors in what the user asked (exit code 2), false for failures while running.
    pub fn is_usage(&self) -> bool {
        matches!(
            self,
            Self::Config(_)
                | Self::ConfigChanged { .. }
                | Self::BodyChanged { .. }
                | Self::RunDir(rundir::RunDirError::Finished(_) | rundir::RunDirError::Unfinished(_))
        )
    }
}
