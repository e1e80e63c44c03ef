//! Q′ (Alg. 4): an extra Q network with MC dropout, trained on the population's batches;
//! nothing bootstraps from it. It offers the `q-prime` source: μ and σ over T dropout passes.

use super::ExtraCritic;
use crate::config::ValidConfig;
use coadapt_design::{PolicyQError, QPrime, SourceKind, Uncertainty};
use coadapt_nn::{Mlp, NamedTensor, TensorMap};
use coadapt_sac::{Batch, Policy, QPrimeCritic, SacError};
use rand_chacha::ChaCha8Rng;

/// Q′ when the config has a `[q_prime]` section.
pub(super) fn build(cfg: &ValidConfig, obs_dim: usize, act_dim: usize, rng: &mut ChaCha8Rng) -> Option<Box<dyn ExtraCritic>> {
    cfg.q_prime().map(|p| Box::new(QPrimeCritic::new(p, cfg.sac(), obs_dim, act_dim, rng)) as Box<dyn ExtraCritic>)
}

impl ExtraCritic for QPrimeCritic {
    fn loss_metric(&self) -> &'static str {
        "losses/q_prime"
    }

    fn update(&mut self, batch: &Batch, policy: &Policy, rng: &mut ChaCha8Rng) -> f32 {
        QPrimeCritic::update(self, batch, policy, rng)
    }

    fn set_lr_scale(&mut self, scale: f32) {
        QPrimeCritic::set_lr_scale(self, scale);
    }

    fn named_tensors(&self) -> Vec<NamedTensor<'_>> {
        QPrimeCritic::named_tensors(self)
    }

    fn load_named(&mut self, tensors: &TensorMap) -> Result<(), SacError> {
        QPrimeCritic::load_named(self, tensors)
    }

    fn source_kind(&self) -> SourceKind {
        SourceKind::QPrime
    }

    fn source<'a>(&'a self, policy: &'a Mlp, action_dim: usize, passes: usize) -> Result<Box<dyn Uncertainty + 'a>, PolicyQError> {
        Ok(Box::new(QPrime::new(policy, self.net(), action_dim, self.dropout(), passes)?))
    }

    /// `charts/q_prime_p/fc{l}`: the dropout rate concrete dropout has learned for hidden
    /// layer `l` (none when the rate is fixed).
    fn rate_metrics(&self) -> Vec<(String, f32)> {
        let rates = self.rates().unwrap_or_default();
        rates.into_iter().map(|(l, p)| (format!("charts/q_prime_p/fc{l}"), p)).collect()
    }

    fn clone_box(&self) -> Box<dyn ExtraCritic> {
        Box::new(self.clone())
    }
}
