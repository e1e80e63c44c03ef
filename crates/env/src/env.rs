//! The env interface shared by every body (Gymnasium conventions).

use crate::{DesignSpace, EnvError};
use serde::{Deserialize, Serialize};

/// What one step returns besides the observation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Transition {
    /// Reward of this step.
    pub reward: f32,
    /// The episode ended in a terminal state (the walker fell): do not bootstrap.
    pub terminated: bool,
    /// The episode was cut without a terminal state (time limit or simulator instability).
    pub truncated: bool,
}

impl Transition {
    /// The transition of an env that was just reset: no reward, not done.
    pub const IDLE: Transition = Transition { reward: 0.0, terminated: false, truncated: false };

    /// True when the episode is over and the env needs a `reset`.
    pub fn done(&self) -> bool {
        self.terminated || self.truncated
    }
}

/// One step with an owned observation, as Gymnasium's `step` returns it.
#[derive(Debug, Clone, PartialEq)]
pub struct Step {
    /// Observation after the step (robot values, then ξ).
    pub obs: Vec<f32>,
    /// Reward of this step.
    pub reward: f32,
    /// Terminal state reached.
    pub terminated: bool,
    /// Episode cut (time limit or instability).
    pub truncated: bool,
}

/// One capsule in world coordinates (the bodies are planar: x forward, z up).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Capsule {
    /// One end of the segment, (x, z) in metres.
    pub a: [f32; 2],
    /// The other end, (x, z) in metres.
    pub b: [f32; 2],
    /// Radius in metres.
    pub radius: f32,
}

/// Everything needed to draw the body at one instant.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Frame {
    /// Every capsule of the body, in model order (torso first).
    pub capsules: Vec<Capsule>,
    /// Torso x position (m), for the camera and the distance covered.
    pub torso_x: f32,
    /// Simulated time since reset (s).
    pub time: f32,
}

/// A design-parametrised body that can be reset, stepped and redesigned.
///
/// Observations end with the design ξ. Actions are clipped to [-1, 1]; a wrong length or a
/// non-finite value is an error. No NaN ever leaves an env: simulator instability ends the
/// episode as truncated and is counted by [`Env::instabilities`].
pub trait Env: Send {
    /// Length of the observation (robot values + design values).
    fn obs_dim(&self) -> usize;
    /// Length of the action.
    fn action_dim(&self) -> usize;
    /// Names and bounds of the design values.
    fn design_space(&self) -> &DesignSpace;
    /// The current design ξ.
    fn design(&self) -> &[f32];
    /// Rebuilds the body for design `xi`; the next call must be `reset`.
    fn set_design(&mut self, xi: &[f32]) -> Result<(), EnvError>;
    /// Starts an episode; the same seed gives the same initial state.
    fn reset(&mut self, seed: u64) -> Vec<f32>;
    /// Advances one step, writing the observation into `obs` (no allocation).
    fn step_into(&mut self, action: &[f32], obs: &mut [f32]) -> Result<Transition, EnvError>;
    /// Current drawing of the body. Takes `&mut self` because MuJoCo's Cartesian poses lag one
    /// substep behind the state after a step and are recomputed here (nothing else changes).
    fn frame(&mut self) -> Frame;
    /// Episodes truncated because MuJoCo warned or the state went non-finite, since creation.
    fn instabilities(&self) -> u64;
    /// Steps after which an episode is truncated.
    fn max_episode_steps(&self) -> usize;
    /// Simulated seconds per step.
    fn dt(&self) -> f32;

    /// Advances one step and returns an owned observation.
    fn step(&mut self, action: &[f32]) -> Result<Step, EnvError> {
        let mut obs = vec![0.0; self.obs_dim()];
        let t = self.step_into(action, &mut obs)?;
        Ok(Step { obs, reward: t.reward, terminated: t.terminated, truncated: t.truncated })
    }
}
