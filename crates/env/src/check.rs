//! `coadapt env check`: a body spec, tried at the designs a run may reach.

use crate::{EnvError, EnvKind, random_policy};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// Random steps per checked design.
pub const STEPS: usize = 1000;
/// Designs with more corners than this check a seeded sample of this many.
pub const MAX_CORNERS: usize = 1024;

/// How one design behaved under random actions.
#[derive(Debug, Clone, PartialEq)]
pub struct DesignCheck {
    /// `default`, `centre` or `corner k`.
    pub label: String,
    /// The design.
    pub xi: Vec<f32>,
    /// Episodes MuJoCo flagged as unstable (truncated) during the steps.
    pub instabilities: u64,
    /// Episodes that ended in a terminal state.
    pub terminations: usize,
    /// Total reward of the steps.
    pub total_reward: f64,
}

/// The designs a check tries: the default, the centre of the box, then the corners.
pub fn designs(kind: &EnvKind) -> Vec<(String, Vec<f32>)> {
    let space = kind.design_space();
    let centre: Vec<f32> = space.lower().iter().zip(space.upper()).map(|(lo, hi)| (lo + hi) / 2.0).collect();
    let mut out = vec![("default".to_string(), space.default_design().to_vec()), ("centre".to_string(), centre)];
    let mut corners = space.corner_sample(MAX_CORNERS, &mut ChaCha8Rng::seed_from_u64(0));
    corners.sort_by_key(|(mask, _)| *mask);
    let label = |mask: Option<usize>| mask.map_or("random corner".to_string(), |k| format!("corner {k}"));
    out.extend(corners.into_iter().map(|(mask, xi)| (label(mask), xi)));
    out
}

/// Builds and steps `kind` at every design of [`designs`] for [`STEPS`] random steps each
/// (seeded by `seed`), restarting episodes as they end.
pub fn check(kind: &EnvKind, seed: u64) -> Result<Vec<DesignCheck>, EnvError> {
    designs(kind).into_iter().map(|(label, xi)| check_design(kind, label, xi, seed)).collect()
}

fn check_design(kind: &EnvKind, label: String, xi: Vec<f32>, seed: u64) -> Result<DesignCheck, EnvError> {
    let mut env = kind.build_with(&xi)?;
    let mut policy = random_policy(seed);
    let mut obs = env.reset(seed);
    let mut action = vec![0.0; env.action_dim()];
    let (mut terminations, mut total_reward) = (0, 0.0);
    for k in 0..STEPS {
        policy(&obs, &mut action);
        let t = env.step_into(&action, &mut obs)?;
        total_reward += t.reward as f64;
        terminations += t.terminated as usize;
        if t.done() {
            obs = env.reset(seed + k as u64 + 1);
        }
    }
    Ok(DesignCheck { label, xi, instabilities: env.instabilities(), terminations, total_reward })
}
