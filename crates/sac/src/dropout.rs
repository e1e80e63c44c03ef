//! The probabilistic SAC critic (the seed's §3.2, §4.3): Monte-Carlo dropout inside SAC's own
//! Q1/Q2, with U passes in the Q loss, T passes (or test mode) for the targets and W passes (or
//! test mode) in the policy loss. Test mode is a pass without masks: dropout is inverted (kept
//! units are scaled by 1/(1−p) in training), so that is the expected activation.

use coadapt_nn::{DropoutMasks, DropoutSpec, Mlp};
use rand::Rng;
use serde::{Deserialize, Serialize};

use coadapt_params::{Check, Invalid, require};

/// How a critic pass outside its own loss sees the dropout.
///
/// In TOML: `"test-mode"` or `{ mc = { passes = 10 } }`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields)]
pub enum Passes {
    /// One pass without masks (the expected activation of inverted dropout).
    TestMode,
    /// The mean of `passes` stochastic passes, each with fresh per-sample masks.
    Mc {
        /// Number of passes, at least 1.
        passes: usize,
    },
}

impl Passes {
    /// Number of forward passes.
    pub fn count(&self) -> usize {
        self.masked().max(1)
    }

    /// Number of passes with masks (0 in test mode).
    fn masked(&self) -> usize {
        match *self {
            Self::TestMode => 0,
            Self::Mc { passes } => passes,
        }
    }

    fn validate(&self, field: &str) -> Result<(), Invalid> {
        match *self {
            Self::TestMode => Ok(()),
            Self::Mc { passes } => require(passes >= 1, field, passes, "at least 1"),
        }
    }
}

/// How the U loss passes of a probabilistic critic train it. The seed describes both: Eq. 3.2
/// averages the U passes inside one loss, and the text speaks of U "more gradient steps".
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum UMode {
    /// One loss, the mean over the U passes, and one gradient step (Eq. 3.2).
    #[default]
    Average,
    /// U gradient steps per update on the same batch and targets, each on one pass.
    Steps,
}

/// How the policy loss reduces the W passes of Q1 and Q2 at (s, ã).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum PolicyReduce {
    /// min(mean_w Q1_w, mean_w Q2_w): the min of the two critics' W-pass means (the seed).
    #[default]
    MinOfMeans,
    /// mean_w min(Q1_w, Q2_w): the mean over the passes of each pass's min.
    MeanOfMins,
}

/// MC dropout in SAC's Q1 and Q2 (`[sac.dropout]`; absent: deterministic critics, rlkit's SAC).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CriticDropout {
    /// Dropout probability p of the critics' hidden units, in [0, 1).
    pub p: f32,
    /// Whether the last hidden layer has dropout too (`false`: dropout off on it).
    pub last_hidden_dropout: bool,
    /// U: stochastic passes of each critic on (s, a) per update, each regressed to the same
    /// targets. At least 1.
    pub loss_passes: usize,
    /// How the U passes train: `"average"` (one loss averaged over them, Eq. 3.2; the default)
    /// or `"steps"` (U gradient steps, one pass each).
    pub u_mode: UMode,
    /// How the target nets give V̄(s′, a′): the mean of T stochastic passes, or test mode.
    pub targets: Passes,
    /// How the policy loss reads min(Q1, Q2)(s, ã): W stochastic passes, or test mode.
    pub policy: Passes,
    /// How the W policy passes are reduced: `"min-of-means"` (the seed; the default) or
    /// `"mean-of-mins"`. The same for W = 1.
    pub policy_reduce: PolicyReduce,
}

impl Default for CriticDropout {
    fn default() -> Self {
        Self {
            p: 0.2,
            last_hidden_dropout: true,
            loss_passes: 1,
            u_mode: UMode::Average,
            targets: Passes::Mc { passes: 1 },
            policy: Passes::Mc { passes: 1 },
            policy_reduce: PolicyReduce::MinOfMeans,
        }
    }
}

impl CriticDropout {
    /// The dropout of every stochastic pass through Q1 and Q2.
    pub fn spec(&self) -> DropoutSpec {
        DropoutSpec { p: self.p, last_hidden: self.last_hidden_dropout }
    }
}

impl Check for CriticDropout {
    /// Checks every field; the error names the field (`dropout.p`, …).
    fn validate(&self) -> Result<(), Invalid> {
        require((0.0..1.0).contains(&self.p), "dropout.p", self.p, "in [0, 1)")?;
        require(self.loss_passes >= 1, "dropout.loss_passes", self.loss_passes, "at least 1")?;
        self.targets.validate("dropout.targets.mc.passes")?;
        self.policy.validate("dropout.policy.mc.passes")
    }
}

/// The masks of one critic for one update: U for its loss, T for its target net, W for the
/// policy loss (empty in test mode). Part of [`crate::Noise`], so an update stays a pure
/// function of its inputs.
#[derive(Clone, Debug, Default)]
pub struct CriticMasks {
    /// Masks of the U passes on (s, a).
    pub loss: Vec<DropoutMasks>,
    /// Masks of the T target passes on (s′, a′); empty: test mode.
    pub target: Vec<DropoutMasks>,
    /// Masks of the W passes on (s, ã); empty: test mode.
    pub policy: Vec<DropoutMasks>,
}

impl CriticMasks {
    /// Draws per-sample masks for `rows` transitions from `rng`: loss, then target, then
    /// policy passes.
    pub fn draw(&mut self, cfg: &CriticDropout, net: &Mlp, rows: usize, rng: &mut impl Rng) {
        let spec = cfg.spec();
        for (masks, n) in
            [(&mut self.loss, cfg.loss_passes), (&mut self.target, cfg.targets.masked()), (&mut self.policy, cfg.policy.masked())]
        {
            masks.truncate(n);
            for m in masks.iter_mut() {
                m.resample(&spec, net, rows, rng);
            }
            while masks.len() < n {
                masks.push(DropoutMasks::sample(&spec, net, rows, rng));
            }
        }
    }

    /// The masks of `count` passes from `masks` (`None` each when there are none: test mode or
    /// a deterministic critic).
    pub(crate) fn passes(masks: &[DropoutMasks], count: usize) -> impl Iterator<Item = Option<&DropoutMasks>> {
        (0..count).map(move |i| masks.get(i))
    }
}
