//! The population's extra critics (Q′, the Q-ensemble) and the design-uncertainty source a
//! method reads from the population networks.
//!
//! The extra critics live with the population only, outside [`Sac`]: the pop→ind copy
//! ([`Sac::copy_from`]) never sees them, so Q′ keeps its dropout in every design search (the
//! reference implementation's copy switched it off).
//!
//! Each kind of critic is one [`ExtraCritic`] in its own file; [`PopCritics::new`] lists them.
//! Adding a critic is one file here plus its config section.

mod ensemble;
mod q_prime;

use crate::RunError;
use crate::config::{Source, ValidConfig};
use crate::losses::CriticLosses;
use coadapt_design::{DeterministicQ, PolicyQ, PolicyQError, QPrime, SourceKind, StartStateVariance, Uncertainty};
use coadapt_nn::{Mlp, NamedTensor, TensorMap};
use coadapt_sac::{Batch, Policy, Sac, SacError};
use rand_chacha::ChaCha8Rng;

/// One extra population critic: trained on the population's batches after each population
/// update, checkpointed with the population networks, and read by the design search through
/// the uncertainty source it offers.
pub trait ExtraCritic: std::fmt::Debug + Send + Sync {
    /// Its loss's metrics name, e.g. `losses/q_prime`.
    fn loss_metric(&self) -> &'static str;

    /// One update on `batch`, the one the population SAC update just used, with a′ from π_pop
    /// (`policy`); returns its loss.
    fn update(&mut self, batch: &Batch, policy: &Policy, rng: &mut ChaCha8Rng) -> f32;

    /// Sets its learning rates to `scale` × the configured ones (the guard's rollbacks).
    fn set_lr_scale(&mut self, scale: f32);

    /// Its tensors, under their checkpoint names.
    fn named_tensors(&self) -> Vec<NamedTensor<'_>>;

    /// Loads what [`ExtraCritic::named_tensors`] wrote.
    fn load_named(&mut self, tensors: &TensorMap) -> Result<(), SacError>;

    /// The design-uncertainty source it offers (`method.source`).
    fn source_kind(&self) -> SourceKind;

    /// The source of [`ExtraCritic::source_kind`] over π_pop (`policy`, `action_dim` actions),
    /// with `passes` stochastic passes where it draws any.
    fn source<'a>(&'a self, policy: &'a Mlp, action_dim: usize, passes: usize) -> Result<Box<dyn Uncertainty + 'a>, PolicyQError>;

    /// Learned values the run logs at each design decision (`charts/…`), if any.
    fn rate_metrics(&self) -> Vec<(String, f32)> {
        Vec::new()
    }

    /// The critic π_pop's policy loss bootstraps from instead of SAC's twin Q, if any.
    fn policy_critic(&self) -> Option<&Mlp> {
        None
    }

    /// The critic each new design's Q_ind starts from instead of Q_pop (net, target), if any.
    fn individual_critic(&self) -> Option<(&Mlp, &Mlp)> {
        None
    }

    /// A boxed copy (a checkpoint's state is cloned for snapshots and tests).
    fn clone_box(&self) -> Box<dyn ExtraCritic>;
}

impl Clone for Box<dyn ExtraCritic> {
    fn clone(&self) -> Self {
        self.clone_box()
    }
}

/// The extra critics a run's config asks for, in a fixed order (Q′, then the ensemble): the
/// order their initial weights are drawn in and their losses are logged in.
#[derive(Clone, Debug)]
pub struct PopCritics(Vec<Box<dyn ExtraCritic>>);

impl PopCritics {
    /// Fresh critics for the config, drawn from `rng` one after the other.
    pub fn new(cfg: &ValidConfig, obs_dim: usize, act_dim: usize, rng: &mut ChaCha8Rng) -> Self {
        let kinds = [q_prime::build, ensemble::build];
        Self(kinds.iter().filter_map(|build| build(cfg, obs_dim, act_dim, rng)).collect())
    }

    /// Updates every critic on `batch`, the one the population SAC update just used, with a′
    /// from π_pop (`policy`).
    pub fn update(&mut self, batch: &Batch, policy: &Policy, rng: &mut ChaCha8Rng) -> CriticLosses {
        CriticLosses(self.0.iter_mut().map(|c| (c.loss_metric(), c.update(batch, policy, rng))).collect())
    }

    /// The critic π_pop's policy loss bootstraps from instead of SAC's twin Q, if any (an
    /// ensemble member).
    pub fn policy_critic(&self) -> Option<&Mlp> {
        self.0.iter().find_map(|c| c.policy_critic())
    }

    /// The critic each new design's Q_ind starts from instead of Q_pop (net, target), if any
    /// (an ensemble that replaces Q_pop).
    pub fn individual_critic(&self) -> Option<(&Mlp, &Mlp)> {
        self.0.iter().find_map(|c| c.individual_critic())
    }

    /// Sets every critic's learning rate to `scale` × its configured one.
    pub fn set_lr_scale(&mut self, scale: f32) {
        self.0.iter_mut().for_each(|c| c.set_lr_scale(scale));
    }

    /// Every tensor of every critic (they go into the population checkpoint file).
    pub fn named_tensors(&self) -> Vec<NamedTensor<'_>> {
        self.0.iter().flat_map(|c| c.named_tensors()).collect()
    }

    /// Loads what [`PopCritics::named_tensors`] wrote.
    pub fn load_named(&mut self, tensors: &TensorMap) -> Result<(), SacError> {
        self.0.iter_mut().try_for_each(|c| c.load_named(tensors))
    }

    /// What the critics have learned that the run logs at each design decision, e.g.
    /// `charts/q_prime_p/fc{l}` (concrete dropout's rates).
    pub fn rate_metrics(&self) -> Vec<(String, f32)> {
        self.0.iter().flat_map(|c| c.rate_metrics()).collect()
    }

    /// The source `kind` over π_pop with `passes` stochastic passes, from the critic that
    /// offers it, if the run has one.
    pub fn source<'a>(&'a self, kind: SourceKind, pop: &'a Sac, passes: usize) -> Option<Result<Box<dyn Uncertainty + 'a>, PolicyQError>> {
        let critic = self.0.iter().find(|c| c.source_kind() == kind)?;
        Some(critic.source(&pop.policy.net, pop.act_dim(), passes))
    }
}

/// The method's design-uncertainty source (`method.source`) over the population networks:
/// π_pop with Q_pop1 (deterministic, with its own dropout, or over sampled actions), or the
/// extra critic that offers it (Q′ with T = `method.passes` dropout passes, the ensemble).
pub fn uncertainty_source<'a>(cfg: &ValidConfig, pop: &'a Sac, critics: &'a PopCritics) -> Result<Box<dyn Uncertainty + 'a>, RunError> {
    let (policy, act) = (&pop.policy.net, pop.act_dim());
    let source: Box<dyn Uncertainty + 'a> = match cfg.source() {
        Source::DeterministicQ => Box::new(DeterministicQ::new(PolicyQ::new(policy, &pop.q1.net, act)?)),
        Source::ProbCritic(d) => Box::new(QPrime::new(policy, &pop.q1.net, act, d.spec(), cfg.method().passes)?),
        Source::StartStateVariance => Box::new(StartStateVariance::new(&pop.policy, &pop.q1.net, cfg.method().actions)?),
        // PopCritics builds every critic whose section the config has, and the config check
        // gives this source only where that section is.
        &Source::ExtraCritic(kind) => critics.source(kind, pop, cfg.method().passes).expect("the critic of a checked source is trained")?,
    };
    Ok(source)
}
