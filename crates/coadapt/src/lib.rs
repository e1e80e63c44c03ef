//! coadapt: co-adaptation of robot morphology and controller (Luck, Ben Amor, Calandra 2019)
//! with uncertainty-aware design selection.
//!
//! - [`config`]: the typed, validated run configuration and its shipped presets;
//! - [`run()`]: the loop of Alg. 2/4 in one function;
//! - [`critics`]: the population's extra critics (Q′, ensemble) and [`uncertainty_source`];
//! - [`state`] and [`checkpoint`]: everything a run needs to continue exactly after a stop;
//! - [`rundir`]: the files a run writes;
//! - [`presets`]: the preset phase of several methods of a seed, trained once;
//! - [`fidelity`]: does a protocol's per-design budget rank designs as a longer training does?
//! - [`analysis`]: analyses of a run directory (start-state variance, the surrogate's quality);
//! - [`progress`]: the progress bar and design lines a run shows, in the CLI and from Python;
//! - [`arithmetic`]: which kernels a run's products ran on, recorded at every start and resume.
#![warn(missing_docs)]

pub mod analysis;
pub mod arithmetic;
pub mod checkpoint;
pub mod config;
pub mod critics;
mod error;
pub mod fidelity;
pub mod fsio;
pub mod guard;
pub mod losses;
pub mod presets;
pub mod progress;
mod run;
pub mod rundir;
pub mod session;
pub mod state;
pub mod sweep;
mod tensorboard;

pub use config::{Config, ValidConfig};
pub use critics::{PopCritics, uncertainty_source};
pub use error::{ConfigError, RunError};
pub use losses::{CriticLosses, EpisodeLosses};
pub use run::{Observer, run};
pub use rundir::{DesignKind, DesignRecord, RunDir};
pub use state::RunState;
