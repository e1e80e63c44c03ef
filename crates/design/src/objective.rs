//! What a design search maximises ([`Objective`]) and when it explores or exploits ([`Schedule`]).
//!
//! Each objective is a rule of [`crate::rules`]: where the swarm searches and what it maximises
//! there, given the networks' (μ, σ) and the designs evaluated so far.

use serde::{Deserialize, Serialize};

/// The score a design search maximises over a source's (μ, σ), or a uniform random draw.
///
/// In TOML: `exploit = "mean"`, `explore = "random"`, `explore = { ucb = { lambda = 1.0 } }`,
/// `exploit = { trust-region = { lambda = 1.0 } }`, `exploit = "bo"`, `exploit = "bo-hybrid"`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields)]
pub enum Objective {
    /// μ: the baseline's exploitation.
    Mean,
    /// μ + λσ (optimism: exploration toward uncertain designs).
    Ucb {
        /// Weight λ of σ. Finite, ≥ 0; default 1.
        #[serde(default = "one")]
        lambda: f32,
    },
    /// μ − λσ (pessimism: exploitation that avoids uncertain designs).
    Lcb {
        /// Weight λ of σ. Finite, ≥ 0; default 1.
        #[serde(default = "one")]
        lambda: f32,
    },
    /// A design drawn uniformly in the bounds, without a search: the baseline's exploration.
    Random,
    /// μ − λσ, searched only inside a box around the best design so far (TuRBO, Eriksson et
    /// al., NeurIPS 2019; [`crate::rules::trust_region`]). The box's side, a fraction of each
    /// dimension's range, doubles after a design that beats the best so far and halves after
    /// two in a row that do not.
    TrustRegion {
        /// Weight λ of σ (0: maximise μ). Finite, ≥ 0; default 1 (μ − σ where the source has
        /// a σ; the deterministic source's σ is 0).
        #[serde(default = "one")]
        lambda: f32,
        /// The box's side after the presets, as a fraction of each range: in
        /// [`min`, `max`]; default 0.8 (TuRBO's).
        #[serde(default = "turbo_initial")]
        initial: f32,
        /// Below this side the box restarts at `initial` (TuRBO's restart): in (0, initial];
        /// default 2⁻⁷ (TuRBO's).
        #[serde(default = "turbo_min")]
        min: f32,
        /// The side never doubles beyond this: at least `initial`, at most 100; default 1.6
        /// (TuRBO's; ≥ 1 covers the whole box from any centre).
        #[serde(default = "turbo_max")]
        max: f32,
    },
    /// Expected improvement over the best return so far, of a Gaussian process fitted to the
    /// designs evaluated so far and their returns (Matérn 5/2, ARD length-scales by marginal
    /// likelihood; [`crate::rules::bo`]). It reads no network.
    Bo,
    /// [`Objective::Bo`] whose GP models the residual of the surrogate: its prior mean is
    /// a + b·μ(ξ), a line fitted to the returns so far against the source's μ.
    BoHybrid,
}

fn one() -> f32 {
    1.0
}

// TuRBO's constants (Eriksson et al. 2019, §2: L_init 0.8, L_min 2⁻⁷, L_max 1.6), the trust
// region's defaults, fixed before any evaluation run.
fn turbo_initial() -> f32 {
    0.8
}

fn turbo_min() -> f32 {
    0.5f32.powi(7)
}

fn turbo_max() -> f32 {
    1.6
}

impl Objective {
    /// The score of a design with estimate (μ, σ), for the objectives that score by (μ, σ)
    /// alone; `None` for [`Objective::Random`], which draws a design instead, and for the
    /// Bayesian optimisers, whose score is their GP's.
    pub fn score(&self, mu: f32, sigma: f32) -> Option<f32> {
        match *self {
            Self::Mean => Some(mu),
            Self::Ucb { lambda } => Some(mu + lambda * sigma),
            Self::Lcb { lambda } | Self::TrustRegion { lambda, .. } => Some(mu - lambda * sigma),
            Self::Random | Self::Bo | Self::BoHybrid => None,
        }
    }

    /// λ, for the objectives that have one.
    pub fn lambda(&self) -> Option<f32> {
        match *self {
            Self::Ucb { lambda } | Self::Lcb { lambda } | Self::TrustRegion { lambda, .. } => Some(lambda),
            Self::Mean | Self::Random | Self::Bo | Self::BoHybrid => None,
        }
    }

    /// True when choosing by it searches (every objective but [`Objective::Random`]).
    pub fn searches(&self) -> bool {
        *self != Self::Random
    }

    /// Its name in `designs.csv`: `mean`, `ucb(1)`, `lcb(1)`, `random`, `trust-region(1)`,
    /// `bo`, `bo-hybrid`.
    pub fn name(&self) -> String {
        match *self {
            Self::Mean => "mean".into(),
            Self::Ucb { lambda } => format!("ucb({lambda})"),
            Self::Lcb { lambda } => format!("lcb({lambda})"),
            Self::Random => "random".into(),
            Self::TrustRegion { lambda, .. } => format!("trust-region({lambda})"),
            Self::Bo => "bo".into(),
            Self::BoHybrid => "bo-hybrid".into(),
        }
    }
}

/// Whether a design is chosen to learn (explore) or to perform (exploit).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Phase {
    /// Choose with the method's exploration objective.
    Explore,
    /// Choose with the method's exploitation objective.
    Exploit,
}

/// Which phase each design after the presets is in.
///
/// `step` counts the designs chosen by the schedule before this one: the first design after the
/// presets is step 0. Every cycle starts with its exploitation (issue 3: exploit at even steps).
///
/// In TOML: `schedule = "alternate"`, `schedule = { ratio = { explore = 2 } }`,
/// `schedule = "explore-only"`, `schedule = "exploit-only"`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields)]
pub enum Schedule {
    /// 1:1: exploit at even steps, explore at odd ones (the baseline).
    Alternate,
    /// k:1: one exploitation, then `explore` explorations (the seed's Fig. 6.11 uses 2).
    Ratio {
        /// Explorations per exploitation, k. At least 1.
        explore: usize,
    },
    /// Every design explores.
    ExploreOnly,
    /// Every design exploits: a rule that chooses every design after the presets (the trust
    /// region, Bayesian optimisation).
    ExploitOnly,
}

impl Schedule {
    /// The phase of the design at `step` (0 = first design after the presets).
    pub fn phase(&self, step: usize) -> Phase {
        let cycle = match *self {
            Self::Alternate => 2,
            Self::Ratio { explore } => explore.saturating_add(1),
            Self::ExploreOnly => return Phase::Explore,
            Self::ExploitOnly => return Phase::Exploit,
        };
        if step.is_multiple_of(cycle) { Phase::Exploit } else { Phase::Explore }
    }
}
