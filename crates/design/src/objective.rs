//! What a design search maximises ([`Objective`]) and when it explores or exploits ([`Schedule`]).

use serde::{Deserialize, Serialize};

/// The score a design search maximises over a source's (μ, σ), or a uniform random draw.
///
/// In TOML: `exploit = "mean"`, `explore = "random"`, `explore = { ucb = { lambda = 1.0 } }`.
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
}

fn one() -> f32 {
    1.0
}

impl Objective {
    /// The score of a design with estimate (μ, σ); `None` for [`Objective::Random`], which draws
    /// a design instead of scoring candidates.
    pub fn score(&self, mu: f32, sigma: f32) -> Option<f32> {
        match *self {
            Self::Mean => Some(mu),
            Self::Ucb { lambda } => Some(mu + lambda * sigma),
            Self::Lcb { lambda } => Some(mu - lambda * sigma),
            Self::Random => None,
        }
    }

    /// λ, for the objectives that have one.
    pub fn lambda(&self) -> Option<f32> {
        match *self {
            Self::Ucb { lambda } | Self::Lcb { lambda } => Some(lambda),
            Self::Mean | Self::Random => None,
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
/// `schedule = "explore-only"`.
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
}

impl Schedule {
    /// The phase of the design at `step` (0 = first design after the presets).
    pub fn phase(&self, step: usize) -> Phase {
        let cycle = match *self {
            Self::Alternate => 2,
            Self::Ratio { explore } => explore.saturating_add(1),
            Self::ExploreOnly => return Phase::Explore,
        };
        if step.is_multiple_of(cycle) { Phase::Exploit } else { Phase::Explore }
    }
}
