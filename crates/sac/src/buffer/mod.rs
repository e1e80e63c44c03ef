//! Replay buffers of the co-adaptation loop (Luck et al. 2019): the individual (species) buffer of
//! the current design, the population buffer of all designs, and the start states.
//!
//! Observations are `robot ++ ξ`. Within one design ξ never changes, so both transition buffers
//! store only the robot part of `obs` and `next_obs`; the population buffer keeps each ξ once, in a
//! design table, plus a `u32` design id per transition. Sampling rebuilds the full observations,
//! bit for bit as they were pushed ([`PopulationBuffer::push`] checks the ξ tail to guarantee it).

mod individual;
mod population;
mod replay;
mod ring;
mod start_states;

pub use individual::IndividualBuffer;
pub use population::PopulationBuffer;
pub use replay::{ReplayBuffers, ReplayParams};
pub use start_states::StartStates;

use std::io::{Read, Write};

use coadapt_nn::Matrix;
use serde::{Deserialize, Serialize};

use crate::SacError;
use crate::codec::{Decoder, Encoder};

/// Index of a design in the population buffer's design table.
pub type DesignId = u32;

/// Largest dimension a decoded buffer may claim (guards sizes computed from corrupt headers).
pub(crate) const MAX_DIM: usize = 1 << 16;

/// Sizes of the parts of a transition.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Dims {
    /// Robot part of an observation (17 for HalfCheetah and Walker2d).
    pub robot_obs: usize,
    /// Design vector ξ, the tail of every observation (6).
    pub design: usize,
    /// Action (6).
    pub action: usize,
}

impl Dims {
    /// A full observation, robot ++ ξ.
    pub fn obs(&self) -> usize {
        self.robot_obs + self.design
    }

    pub(crate) fn write<W: Write>(&self, enc: &mut Encoder<'_, W>) -> Result<(), SacError> {
        enc.len(self.robot_obs)?;
        enc.len(self.design)?;
        enc.len(self.action)
    }

    pub(crate) fn read<R: Read>(dec: &mut Decoder<'_, R>) -> Result<Self, SacError> {
        Ok(Self { robot_obs: dec.len("robot_obs", MAX_DIM)?, design: dec.len("design", MAX_DIM)?, action: dec.len("action", MAX_DIM)? })
    }
}

/// One environment step, with full observations as the env returns them (robot ++ ξ).
#[derive(Clone, Copy, Debug)]
pub struct Transition<'a> {
    /// Observation before the step.
    pub obs: &'a [f32],
    /// Action taken.
    pub action: &'a [f32],
    /// Reward received.
    pub reward: f32,
    /// Observation after the step.
    pub next_obs: &'a [f32],
    /// True when the episode ended in a terminal state (no bootstrap). The loop passes `false`
    /// for HalfCheetah, which never terminates, and for time-limit truncations.
    pub terminal: bool,
}

/// A minibatch, reused between updates: rows are transitions.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Batch {
    /// Observations, `rows × obs`.
    pub obs: Matrix,
    /// Actions, `rows × action`.
    pub actions: Matrix,
    /// Rewards, one per row.
    pub rewards: Vec<f32>,
    /// Next observations, `rows × obs`.
    pub next_obs: Matrix,
    /// 1.0 where the transition was terminal, else 0.0.
    pub terminals: Vec<f32>,
}

impl Batch {
    /// Number of transitions.
    pub fn len(&self) -> usize {
        self.rewards.len()
    }

    /// True when the batch holds no transitions.
    pub fn is_empty(&self) -> bool {
        self.rewards.is_empty()
    }

    /// Shapes the batch for `rows` transitions of `dims`, reusing its allocations.
    pub fn resize(&mut self, rows: usize, dims: &Dims) {
        self.obs.resize(rows, dims.obs());
        self.actions.resize(rows, dims.action);
        self.rewards.resize(rows, 0.0);
        self.next_obs.resize(rows, dims.obs());
        self.terminals.resize(rows, 0.0);
    }
}

/// Checks that `found` has the `expected` length.
pub(crate) fn check_len(what: &'static str, expected: usize, found: usize) -> Result<(), SacError> {
    if expected == found { Ok(()) } else { Err(SacError::Length { what, expected, found }) }
}
