//! The Q-ensemble: N population Q networks, each trained on its share of the population
//! batch. It offers the `ensemble` source (σ is the members' spread) and, with
//! `ensemble.role = "replace"`, stands in for Q_pop in π_pop's loss and as Q_ind's start.

use super::ExtraCritic;
use crate::config::ValidConfig;
use coadapt_design::{Ensemble, PolicyQError, SourceKind, Uncertainty};
use coadapt_nn::{Mlp, NamedTensor, TensorMap};
use coadapt_sac::{Batch, EnsembleCritics, Policy, SacError};
use rand_chacha::ChaCha8Rng;

/// The ensemble when the config has an `[ensemble]` section.
pub(super) fn build(cfg: &ValidConfig, obs_dim: usize, act_dim: usize, rng: &mut ChaCha8Rng) -> Option<Box<dyn ExtraCritic>> {
    cfg.ensemble().map(|p| Box::new(EnsembleCritics::new(p, cfg.sac(), obs_dim, act_dim, rng)) as Box<dyn ExtraCritic>)
}

impl ExtraCritic for EnsembleCritics {
    fn loss_metric(&self) -> &'static str {
        "losses/ensemble"
    }

    fn update(&mut self, batch: &Batch, policy: &Policy, rng: &mut ChaCha8Rng) -> f32 {
        EnsembleCritics::update(self, batch, policy, rng)
    }

    fn set_lr_scale(&mut self, scale: f32) {
        EnsembleCritics::set_lr_scale(self, scale);
    }

    fn named_tensors(&self) -> Vec<NamedTensor<'_>> {
        EnsembleCritics::named_tensors(self)
    }

    fn load_named(&mut self, tensors: &TensorMap) -> Result<(), SacError> {
        EnsembleCritics::load_named(self, tensors)
    }

    fn source_kind(&self) -> SourceKind {
        SourceKind::Ensemble
    }

    fn source<'a>(&'a self, policy: &'a Mlp, action_dim: usize, _passes: usize) -> Result<Box<dyn Uncertainty + 'a>, PolicyQError> {
        Ok(Box::new(Ensemble::new(policy, self.members().collect(), action_dim)?))
    }

    fn policy_critic(&self) -> Option<&Mlp> {
        EnsembleCritics::policy_critic(self)
    }

    fn individual_critic(&self) -> Option<(&Mlp, &Mlp)> {
        EnsembleCritics::individual_critic(self)
    }

    fn clone_box(&self) -> Box<dyn ExtraCritic> {
        Box::new(self.clone())
    }
}
