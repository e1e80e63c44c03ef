//! What one episode's updates report: SAC's losses of both network sets and the extra critics'
//! losses, as the one list of metrics that the metrics log and the divergence guard both read.

use coadapt_sac::Losses;

/// The extra critics' losses of one update, or their mean over an episode: `(metric, loss)`
/// per critic, in the run's critic order (empty: the run has no extra critic).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct CriticLosses(pub Vec<(&'static str, f32)>);

impl CriticLosses {
    /// Adds `other` (the same critics, as every update of a run has) to these sums.
    pub fn accumulate(&mut self, other: &CriticLosses) {
        if self.0.is_empty() {
            self.0 = other.0.clone();
            return;
        }
        for ((_, sum), (_, v)) in self.0.iter_mut().zip(&other.0) {
            *sum += v;
        }
    }

    /// Every loss divided by `k`.
    pub fn scaled(mut self, k: f32) -> Self {
        self.0.iter_mut().for_each(|(_, v)| *v /= k);
        self
    }
}

/// Losses averaged over one episode's updates.
#[derive(Clone, Debug, Default)]
pub struct EpisodeLosses {
    /// Individual networks; none where that side ran no update (with updates per step, a short
    /// episode's share can round to 0).
    pub ind: Option<Losses>,
    /// Population networks; none where they ran no update.
    pub pop: Option<Losses>,
    /// The population's extra critics (Q′, ensemble), when the run has them.
    pub critics: CriticLosses,
}

/// What a logged value is, for the divergence guard's limits.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MetricKind {
    /// A critic's regression loss (limited by `guard.max_critic_loss`).
    CriticLoss,
    /// A policy loss (only a non-finite one diverges: it is unbounded below).
    PolicyLoss,
    /// Mean Q(s, a) over the batches (limited by `guard.max_abs_q`).
    QMean,
}

/// One logged value of an episode's losses.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LossMetric {
    /// Its metrics name, e.g. `losses/pop_q1`.
    pub name: &'static str,
    /// Its value.
    pub value: f32,
    /// What it is.
    pub kind: MetricKind,
}

impl EpisodeLosses {
    /// Every value the episode logs under `losses/` and `charts/`: the individual then the
    /// population networks' SAC losses, the extra critics' losses, and the mean Q values; a
    /// side that ran no update logs nothing (not zeros).
    pub fn metrics(&self) -> Vec<LossMetric> {
        use MetricKind::{CriticLoss, PolicyLoss, QMean};
        let m = |name, value, kind| LossMetric { name, value, kind };
        let sac = |l: Option<Losses>, [q1, q2, policy]: [&'static str; 3]| {
            l.into_iter().flat_map(move |l| [m(q1, l.q1, CriticLoss), m(q2, l.q2, CriticLoss), m(policy, l.policy, PolicyLoss)])
        };
        let mut metrics: Vec<LossMetric> = sac(self.ind, ["losses/q1", "losses/q2", "losses/policy"]).collect();
        metrics.extend(sac(self.pop, ["losses/pop_q1", "losses/pop_q2", "losses/pop_policy"]));
        metrics.extend(self.critics.0.iter().map(|&(name, value)| m(name, value, CriticLoss)));
        metrics.extend(self.ind.iter().map(|l| m("charts/q1_mean", l.q1_mean, QMean)));
        metrics.extend(self.pop.iter().map(|l| m("charts/pop_q1_mean", l.q1_mean, QMean)));
        metrics
    }
}
