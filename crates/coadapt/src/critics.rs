//! The population's extra critics (Q′, the Q-ensemble) and the design-uncertainty source a
//! method reads from the population networks.
//!
//! The extra critics live with the population only, outside [`Sac`]: the pop→ind copy
//! ([`Sac::copy_from`]) never sees them, so Q′ keeps its dropout in every design search (the
//! reference implementation's copy switched it off).

use crate::config::{ConfigError, ValidConfig};
use crate::RunError;
use coadapt_design::{DeterministicQ, Ensemble, PolicyQ, QPrime, SourceKind, StartStateVariance, Uncertainty};
use coadapt_nn::{NamedTensor, TensorMap};
use coadapt_sac::{Batch, EnsembleCritics, Policy, QPrimeCritic, Sac, SacError};
use rand::Rng;

/// The extra critics a run's config asks for.
#[derive(Clone, Debug)]
pub struct PopCritics {
    /// Q′ with MC dropout (config `[q_prime]`).
    pub q_prime: Option<QPrimeCritic>,
    /// The Q-ensemble (config `[ensemble]`).
    pub ensemble: Option<EnsembleCritics>,
}

/// One update's losses of the extra critics (`None`: the run has no such critic).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct CriticLosses {
    /// Q′'s mean loss over its U passes (`losses/q_prime`).
    pub q_prime: Option<f32>,
    /// The ensemble members' mean loss (`losses/ensemble`).
    pub ensemble: Option<f32>,
}

/// Elementwise sum over the critics present (the right side says which are).
impl std::ops::Add for CriticLosses {
    type Output = Self;

    fn add(self, other: Self) -> Self {
        let sum = |a: Option<f32>, b: Option<f32>| b.map(|b| a.unwrap_or(0.0) + b);
        Self { q_prime: sum(self.q_prime, other.q_prime), ensemble: sum(self.ensemble, other.ensemble) }
    }
}

impl CriticLosses {
    /// Every loss divided by `k`.
    pub fn scaled(self, k: f32) -> Self {
        Self { q_prime: self.q_prime.map(|v| v / k), ensemble: self.ensemble.map(|v| v / k) }
    }
}

impl PopCritics {
    /// Fresh critics for the config, drawn from `rng` (Q′ first, then the ensemble members).
    pub fn new(cfg: &ValidConfig, obs_dim: usize, act_dim: usize, rng: &mut impl Rng) -> Self {
        let q_prime = cfg.q_prime().map(|p| QPrimeCritic::new(p, cfg.sac(), obs_dim, act_dim, rng));
        let ensemble = cfg.ensemble().map(|p| EnsembleCritics::new(p, cfg.sac(), obs_dim, act_dim, rng));
        Self { q_prime, ensemble }
    }

    /// Updates every critic on `batch`, the one the population SAC update just used, with a′
    /// from π_pop (`policy`).
    pub fn update(&mut self, batch: &Batch, policy: &Policy, rng: &mut impl Rng) -> CriticLosses {
        CriticLosses {
            q_prime: self.q_prime.as_mut().map(|q| q.update(batch, policy, rng)),
            ensemble: self.ensemble.as_mut().map(|e| e.update(batch, policy, rng)),
        }
    }

    /// The critic π_pop's policy loss bootstraps from instead of SAC's twin Q, if any (an
    /// ensemble member).
    pub fn policy_critic(&self) -> Option<&coadapt_nn::Mlp> {
        self.ensemble.as_ref().and_then(EnsembleCritics::policy_critic)
    }

    /// The critic each new design's Q_ind starts from instead of Q_pop (net, target), if any
    /// (an ensemble that replaces Q_pop).
    pub fn individual_critic(&self) -> Option<(&coadapt_nn::Mlp, &coadapt_nn::Mlp)> {
        self.ensemble.as_ref().and_then(EnsembleCritics::individual_critic)
    }

    /// Sets every critic's learning rate to `scale` × its configured one.
    pub fn set_lr_scale(&mut self, scale: f32) {
        self.q_prime.iter_mut().for_each(|q| q.set_lr_scale(scale));
        self.ensemble.iter_mut().for_each(|e| e.set_lr_scale(scale));
    }

    /// Every tensor of every critic (they go into the population checkpoint file).
    pub fn named_tensors(&self) -> Vec<NamedTensor<'_>> {
        let mut t = self.q_prime.as_ref().map(QPrimeCritic::named_tensors).unwrap_or_default();
        t.extend(self.ensemble.as_ref().map(EnsembleCritics::named_tensors).unwrap_or_default());
        t
    }

    /// `charts/q_prime_p/fc{l}`: the dropout rate concrete dropout has learned for Q′'s hidden
    /// layer `l` (none when Q′'s rate is fixed or there is no Q′).
    pub fn rate_metrics(&self) -> Vec<(String, f32)> {
        let rates = self.q_prime.as_ref().and_then(QPrimeCritic::rates).unwrap_or_default();
        rates.into_iter().map(|(l, p)| (format!("charts/q_prime_p/fc{l}"), p)).collect()
    }

    /// Loads what [`PopCritics::named_tensors`] wrote.
    pub fn load_named(&mut self, tensors: &TensorMap) -> Result<(), SacError> {
        if let Some(q) = &mut self.q_prime {
            q.load_named(tensors)?;
        }
        if let Some(e) = &mut self.ensemble {
            e.load_named(tensors)?;
        }
        Ok(())
    }
}

/// The method's design-uncertainty source (`method.source`) over the population networks:
/// π_pop with Q_pop1 (deterministic, with its own dropout, or over sampled actions), Q′
/// (T = `method.passes` dropout passes) or the ensemble members.
pub fn uncertainty_source<'a>(cfg: &ValidConfig, pop: &'a Sac, critics: &'a PopCritics) -> Result<Box<dyn Uncertainty + 'a>, RunError> {
    let (policy, act) = (&pop.policy.net, pop.act_dim());
    let missing = |value: &str, section: &str| {
        RunError::Config(ConfigError::Range {
            field: "method.source".into(),
            value: value.into(),
            allowed: format!("needs a {section} section, the critic it reads"),
        })
    };
    Ok(match cfg.method.source {
        SourceKind::DeterministicQ => Box::new(DeterministicQ::new(PolicyQ::new(policy, &pop.q1, act)?)),
        SourceKind::QPrime => {
            let q = critics.q_prime.as_ref().ok_or_else(|| missing("q-prime", "[q_prime]"))?;
            Box::new(QPrime::new(policy, q.net(), act, q.dropout(), cfg.method.passes)?)
        }
        SourceKind::Ensemble => {
            let e = critics.ensemble.as_ref().ok_or_else(|| missing("ensemble", "[ensemble]"))?;
            Box::new(Ensemble::new(policy, e.nets().collect(), act)?)
        }
        SourceKind::ProbCritic => {
            let d = pop.params().dropout.as_ref().ok_or_else(|| missing("prob-critic", "[sac.dropout]"))?;
            Box::new(QPrime::new(policy, &pop.q1, act, d.spec(), cfg.method.passes)?)
        }
        SourceKind::StartStateVariance => Box::new(StartStateVariance::new(&pop.policy, &pop.q1, cfg.method.actions)?),
    })
}
