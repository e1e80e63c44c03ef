//! The report's figures, one module per part of issue 5's list. Each reads only the loaded run
//! directories and writes its files through the [`Writer`].

pub mod choices;
pub mod gallery;
pub mod landscape;
pub mod losses;
pub mod paired;
pub mod rewards;
pub mod sigma;
pub mod ssv;
pub mod surrogate;
pub mod sweeps;

use crate::ReportOptions;
use crate::group::{Method, envs};
use crate::load::{RewardPick, RunData};
use crate::page::Writer;
use coadapt_env::EnvKind;

/// What every figure reads: the runs, their methods, the options and where to write.
pub struct Ctx<'a> {
    /// Every run found.
    pub runs: &'a [RunData],
    /// The runs with a config, by method.
    pub methods: Vec<Method<'a>>,
    /// The user's options.
    pub opts: &'a ReportOptions,
    /// Which evaluation return stands for a design: the user's `reward`, or the runs' score.
    pub reward: RewardPick,
    /// The output folder.
    pub out: &'a Writer,
}

impl<'a> Ctx<'a> {
    /// The bodies, in order of appearance.
    pub fn envs(&self) -> Vec<EnvKind> {
        envs(&self.methods)
    }

    /// The methods on `env`.
    pub fn methods_of(&self, env: &EnvKind) -> Vec<&Method<'a>> {
        self.methods.iter().filter(|m| &m.env == env).collect()
    }

    /// Runs with a config (those the figures can use), in the order found.
    pub fn usable_runs(&self) -> impl Iterator<Item = &'a RunData> {
        self.runs.iter().filter(|r| r.config.is_some())
    }
}

/// A finished smoke run whose design i reached `rewards[i]` at its first episode and half that
/// at its last (one preset first), for the figures' tests.
#[cfg(test)]
pub(crate) fn with_rewards(label: &str, edit: impl FnOnce(&mut coadapt::Config), rewards: &[f32]) -> RunData {
    let mut cfg = coadapt::Config::load("smoke").unwrap();
    cfg.designs.presets = 1;
    edit(&mut cfg);
    let designs = rewards
        .iter()
        .enumerate()
        .map(|(index, &r)| coadapt::DesignRecord {
            index,
            kind: if index < cfg.designs.presets { coadapt::DesignKind::Preset } else { coadapt::DesignKind::Explore },
            objective: "preset".into(),
            xi: vec![1.0; 6],
            mu: None,
            sigma: None,
            mu_after: None,
            sigma_after: None,
            returns: vec![r, 0.5 * r],
            robust_return: None,
        })
        .collect();
    RunData {
        dir: label.into(),
        label: label.into(),
        config: Some(cfg),
        designs,
        metrics: Vec::new(),
        best: None,
        done: true,
        problems: Vec::new(),
        ssv: Vec::new(),
        surrogate: None,
        arithmetic: Vec::new(),
    }
}
