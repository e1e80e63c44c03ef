//! Running a policy for one episode and keeping what is needed to draw and score it.

use crate::{Env, EnvError, Frame};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// One episode (or its first `max_steps` steps) of a policy.
#[derive(Debug, Clone)]
pub struct Rollout {
    /// The frame after reset, then one per step.
    pub frames: Vec<Frame>,
    /// Reward of each step.
    pub rewards: Vec<f32>,
    /// Sum of the rewards.
    pub episode_return: f32,
    /// The episode ended in a terminal state (the walker fell).
    pub terminated: bool,
    /// The episode was truncated (time limit or simulator instability).
    pub truncated: bool,
    /// Simulated seconds per step.
    pub dt: f32,
    /// The design the episode ran with.
    pub design: Vec<f32>,
}

impl Rollout {
    /// Torso x displacement from the first to the last frame (m).
    pub fn distance(&self) -> f32 {
        match (self.frames.first(), self.frames.last()) {
            (Some(a), Some(b)) => b.torso_x - a.torso_x,
            _ => 0.0,
        }
    }

    /// Number of steps taken.
    pub fn steps(&self) -> usize {
        self.rewards.len()
    }
}

/// Resets `env` with `seed` and runs `policy(obs, action_out)` until the episode ends or
/// `max_steps` steps were taken, recording a frame per step.
pub fn rollout(env: &mut dyn Env, seed: u64, max_steps: usize, mut policy: impl FnMut(&[f32], &mut [f32])) -> Result<Rollout, EnvError> {
    let mut obs = env.reset(seed);
    let mut action = vec![0.0; env.action_dim()];
    let mut out = Rollout {
        frames: vec![env.frame()],
        rewards: Vec::with_capacity(max_steps.min(env.max_episode_steps())),
        episode_return: 0.0,
        terminated: false,
        truncated: false,
        dt: env.dt(),
        design: env.design().to_vec(),
    };
    for _ in 0..max_steps {
        policy(&obs, &mut action);
        let t = env.step_into(&action, &mut obs)?;
        out.rewards.push(t.reward);
        out.episode_return += t.reward;
        out.frames.push(env.frame());
        if t.done() {
            out.terminated = t.terminated;
            out.truncated = t.truncated;
            break;
        }
    }
    Ok(out)
}

/// A policy of uniform random actions in [-1, 1], reproducible from `seed`.
pub fn random_policy(seed: u64) -> impl FnMut(&[f32], &mut [f32]) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    move |_obs, action| {
        for a in action {
            *a = rng.random_range(-1.0..=1.0);
        }
    }
}
