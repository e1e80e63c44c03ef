//! The env registry: names, construction and preset designs.

use crate::{DesignSpace, Env, EnvError, HalfCheetah, HalfCheetahGym, Walker2d, planar::Body};
use serde::{Deserialize, Serialize};
use std::fmt;
use std::str::FromStr;

/// Which body to simulate; serialised as `half-cheetah` / `half-cheetah-gym` / `walker2d`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum EnvKind {
    /// HalfCheetah, ξ ∈ [0.8, 2.0]^6, never terminates: the seed's body (Luck et al.'s joint
    /// ranges).
    HalfCheetah,
    /// The same HalfCheetah with Gymnasium's joint ranges.
    HalfCheetahGym,
    /// Walker2d, ξ ∈ [0.5, 1.5]^6, terminates when it falls.
    Walker2d,
}

/// Reference presets (Luck et al. 2019): the first designs of every run.
const CHEETAH_PRESETS: [[f32; 6]; 5] = [
    [1.0, 1.0, 1.0, 1.0, 1.0, 1.0],
    [1.41, 0.96, 1.97, 1.73, 1.97, 1.17],
    [1.52, 1.07, 1.11, 1.97, 1.51, 0.99],
    [1.08, 1.18, 1.39, 1.76, 1.85, 0.92],
    [0.85, 1.54, 0.97, 1.38, 1.10, 1.49],
];
const WALKER_PRESETS: [[f32; 6]; 5] = [
    [1.0, 1.0, 1.0, 1.0, 1.0, 1.0],
    [0.96, 1.37, 0.64, 1.48, 1.09, 0.69],
    [1.09, 0.55, 1.17, 0.82, 0.57, 0.86],
    [0.95, 1.47, 0.89, 1.16, 0.85, 1.33],
    [0.95, 0.89, 1.03, 1.42, 0.56, 0.64],
];

impl EnvKind {
    /// Every kind, for listings and tests.
    pub const ALL: [EnvKind; 3] = [EnvKind::HalfCheetah, EnvKind::HalfCheetahGym, EnvKind::Walker2d];

    /// The env with its default design (ξ = 1).
    pub fn build(&self) -> Box<dyn Env> {
        match self {
            EnvKind::HalfCheetah => Box::new(HalfCheetah::with_default_design()),
            EnvKind::HalfCheetahGym => Box::new(HalfCheetahGym::with_default_design()),
            EnvKind::Walker2d => Box::new(Walker2d::with_default_design()),
        }
    }

    /// The env with design `xi`; errors name the limb and bound that are violated.
    pub fn build_with(&self, xi: &[f32]) -> Result<Box<dyn Env>, EnvError> {
        Ok(match self {
            EnvKind::HalfCheetah => Box::new(HalfCheetah::new(xi)?),
            EnvKind::HalfCheetahGym => Box::new(HalfCheetahGym::new(xi)?),
            EnvKind::Walker2d => Box::new(Walker2d::new(xi)?),
        })
    }

    /// Names and bounds of the design (without building a model).
    pub fn design_space(&self) -> DesignSpace {
        match self {
            EnvKind::HalfCheetah | EnvKind::HalfCheetahGym => crate::half_cheetah::design_space(),
            EnvKind::Walker2d => crate::walker2d::Walker::design_space(),
        }
    }

    /// The five preset designs of the reference, default design first.
    pub fn presets(&self) -> Vec<Vec<f32>> {
        let table = match self {
            EnvKind::HalfCheetah | EnvKind::HalfCheetahGym => &CHEETAH_PRESETS,
            EnvKind::Walker2d => &WALKER_PRESETS,
        };
        table.iter().map(|xi| xi.to_vec()).collect()
    }

    /// Steps after which the body truncates an episode.
    pub fn episode_steps(&self) -> usize {
        crate::planar::EPISODE_STEPS
    }

    /// Whether episodes can end in a real terminal state (bootstrapping must stop there).
    pub fn terminates(&self) -> bool {
        matches!(self, EnvKind::Walker2d)
    }

    /// The serialised name.
    pub fn name(&self) -> &'static str {
        match self {
            EnvKind::HalfCheetah => "half-cheetah",
            EnvKind::HalfCheetahGym => "half-cheetah-gym",
            EnvKind::Walker2d => "walker2d",
        }
    }
}

impl fmt::Display for EnvKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for EnvKind {
    type Err = EnvError;

    fn from_str(s: &str) -> Result<Self, EnvError> {
        Self::ALL.into_iter().find(|k| k.name() == s).ok_or_else(|| EnvError::UnknownEnv(s.to_string()))
    }
}
