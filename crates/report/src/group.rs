//! Runs grouped into methods: same body (`env`) and same method name (`config.name`), one run
//! per seed.

use crate::chart::PALETTE;
use crate::load::{RewardPick, RunData};
use crate::stats::best_so_far;
use coadapt::DesignKind;
use coadapt_env::EnvKind;

/// The runs of one method on one body.
#[derive(Clone, Debug)]
pub struct Method<'a> {
    /// The body.
    pub env: EnvKind,
    /// `config.name`.
    pub name: String,
    /// Name in legends: the method name, with the body when the report has several.
    pub label: String,
    /// Colour in every figure.
    pub color: &'static str,
    /// Its runs (seeds), in the order found.
    pub runs: Vec<&'a RunData>,
}

impl Method<'_> {
    /// Labels of its runs.
    pub fn run_labels(&self) -> String {
        crate::page::run_list(self.runs.iter().map(|r| r.label.as_str()))
    }

    /// Each run's reward per design.
    pub fn rewards(&self, pick: RewardPick) -> Vec<Vec<f64>> {
        self.runs.iter().map(|r| r.rewards(pick)).collect()
    }

    /// Each run's best-so-far curve of its rewards.
    pub fn best_so_far(&self, pick: RewardPick) -> Vec<Vec<f64>> {
        self.runs.iter().map(|r| best_so_far(&r.rewards(pick))).collect()
    }

    /// Each run's seed with its best-so-far curve (runs without a config have no seed).
    pub fn best_so_far_by_seed(&self, pick: RewardPick) -> Vec<(u64, Vec<f64>)> {
        self.runs.iter().filter_map(|r| Some((r.config.as_ref()?.seed, best_so_far(&r.rewards(pick))))).collect()
    }

    /// The kind of design at each position, as most of its runs have it.
    pub fn kinds(&self) -> Vec<DesignKind> {
        let len = self.runs.iter().map(|r| r.designs.len()).max().unwrap_or(0);
        (0..len)
            .map(|i| {
                let count = |k: DesignKind| self.runs.iter().filter(|r| r.designs.get(i).is_some_and(|d| d.kind == k)).count();
                [DesignKind::Preset, DesignKind::Exploit, DesignKind::Explore].into_iter().max_by_key(|&k| count(k)).expect("three kinds")
            })
            .collect()
    }

    /// Designs in the budget of its runs (the largest, if they differ).
    pub fn total_designs(&self) -> usize {
        self.runs.iter().filter_map(|r| r.config.as_ref()).map(|c| c.designs.total).max().unwrap_or(0)
    }

    /// `n complete / n runs`.
    pub fn completeness(&self) -> String {
        let complete = self.runs.iter().filter(|r| r.is_complete()).count();
        format!("{complete}/{}", self.runs.len())
    }
}

/// Methods of the runs that have a config, in the order first seen; runs without a config
/// belong to none (the report lists them with their problems).
pub fn methods(runs: &[RunData]) -> Vec<Method<'_>> {
    let mut out: Vec<Method<'_>> = Vec::new();
    for run in runs {
        let Some(cfg) = &run.config else { continue };
        match out.iter_mut().find(|m| m.env == cfg.env && m.name == cfg.name) {
            Some(m) => m.runs.push(run),
            None => out.push(Method {
                env: cfg.env.clone(),
                name: cfg.name.clone(),
                label: cfg.name.clone(),
                color: PALETTE[out.len() % PALETTE.len()],
                runs: vec![run],
            }),
        }
    }
    let several_envs = out.iter().any(|m| m.env != out[0].env);
    if several_envs {
        out.iter_mut().for_each(|m| m.label = format!("{} ({})", m.name, m.env));
    }
    out
}

/// The bodies of the methods, in order of first appearance.
pub fn envs(methods: &[Method<'_>]) -> Vec<EnvKind> {
    let mut envs: Vec<EnvKind> = Vec::new();
    for m in methods {
        if !envs.contains(&m.env) {
            envs.push(m.env.clone());
        }
    }
    envs
}
