//! The three buffers of a run, filled together, and their settings.

use std::io::{Read, Write};

use coadapt_nn::Matrix;
use rand::Rng;
use serde::{Deserialize, Serialize};

use super::{Batch, DesignId, Dims, IndividualBuffer, PopulationBuffer, StartStates, Transition};
use crate::SacError;
use crate::codec::{Decoder, Encoder};
use coadapt_params::{Check, Invalid, Valid, require};

/// Replay settings; the defaults are those of the reference (Luck et al. 2019).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ReplayParams {
    /// Capacity of the individual buffer in transitions; the oldest are overwritten beyond it.
    pub individual_capacity: usize,
    /// Individual-buffer transitions in an individual batch (reference: floor(0.9 · 256) = 230).
    pub ind_batch_from_individual: usize,
    /// Population-buffer transitions in an individual batch (reference: ceil(0.1 · 256) = 26).
    pub ind_batch_from_population: usize,
    /// Transitions in a population batch, all from the population buffer.
    pub pop_batch: usize,
}

/// Most rows a batch (or a part of one) may have.
const MAX_BATCH: usize = 1 << 20;

impl Default for ReplayParams {
    fn default() -> Self {
        Self { individual_capacity: 1_000_000, ind_batch_from_individual: 230, ind_batch_from_population: 26, pop_batch: 256 }
    }
}

impl ReplayParams {
    /// Rows of an individual batch.
    pub fn ind_batch(&self) -> usize {
        self.ind_batch_from_individual + self.ind_batch_from_population
    }
}

impl Check for ReplayParams {
    /// Checks every field; the error names the first field out of range.
    fn validate(&self) -> Result<(), Invalid> {
        require(self.individual_capacity >= 1, "individual_capacity", self.individual_capacity, ">= 1")?;
        // Batches are allocated whole and their two parts added: the upper bounds keep a typo
        // from aborting on allocation or overflowing the sum.
        require(self.ind_batch_from_individual >= 1, "ind_batch_from_individual", self.ind_batch_from_individual, ">= 1")?;
        require(self.pop_batch >= 1, "pop_batch", self.pop_batch, ">= 1")?;
        for (field, rows) in [
            ("ind_batch_from_individual", self.ind_batch_from_individual),
            ("ind_batch_from_population", self.ind_batch_from_population),
            ("pop_batch", self.pop_batch),
        ] {
            require(rows <= MAX_BATCH, field, rows, "at most 1048576")?;
        }
        Ok(())
    }
}

/// The three buffers of a run, filled together: every training transition goes to the
/// individual and the population buffer, every episode's first state to the start states.
#[derive(Clone, Debug, PartialEq)]
pub struct ReplayBuffers {
    params: ReplayParams,
    individual: IndividualBuffer,
    population: PopulationBuffer,
    start_states: StartStates,
    current: Option<DesignId>,
}

const REPLAY_MAGIC: &[u8; 8] = b"CAD-RPL\0";

impl ReplayBuffers {
    /// Empty buffers for transitions of `dims`.
    pub fn new(dims: Dims, params: &Valid<ReplayParams>) -> Self {
        Self {
            params: (**params).clone(),
            individual: IndividualBuffer::new(dims, params.individual_capacity).expect("checked capacity"),
            population: PopulationBuffer::new(dims),
            start_states: StartStates::new(dims.obs()),
            current: None,
        }
    }

    /// Starts design `xi` (Alg. 4 line 8): adds it to the design table and empties the
    /// individual buffer. Returns its id.
    pub fn start_design(&mut self, xi: &[f32]) -> Result<DesignId, SacError> {
        self.individual.start_design(xi)?;
        let id = self.population.add_design(xi)?;
        self.current = Some(id);
        Ok(id)
    }

    /// Stores a transition of the current design in the individual and the population buffer.
    pub fn push(&mut self, t: &Transition<'_>) -> Result<(), SacError> {
        let id = self.current.ok_or(SacError::NoDesign)?;
        // The population checks first: once it accepted `t`, the individual buffer (same
        // dimensions, same ξ) cannot refuse it, so the two never disagree.
        self.population.push(id, t)?;
        self.individual.push(t)
    }

    /// Stores the first observation of a training episode of the current design.
    pub fn push_start_state(&mut self, obs: &[f32]) -> Result<(), SacError> {
        let id = self.current.ok_or(SacError::NoDesign)?;
        self.start_states.push(id, obs)
    }

    /// An individual batch: `ind_batch_from_population` population rows first, then
    /// `ind_batch_from_individual` individual rows (the reference's order).
    pub fn individual_batch(&self, rng: &mut impl Rng, batch: &mut Batch) -> Result<(), SacError> {
        let n_pop = self.params.ind_batch_from_population;
        batch.resize(self.params.ind_batch(), &self.individual.dims());
        self.population.sample_into(rng, batch, 0..n_pop)?;
        self.individual.sample_into(rng, batch, n_pop..self.params.ind_batch())
    }

    /// A population batch: `pop_batch` population rows.
    pub fn population_batch(&self, rng: &mut impl Rng, batch: &mut Batch) -> Result<(), SacError> {
        batch.resize(self.params.pop_batch, &self.population.dims());
        self.population.sample_into(rng, batch, 0..self.params.pop_batch)
    }

    /// The individual buffer.
    pub fn individual(&self) -> &IndividualBuffer {
        &self.individual
    }

    /// The population buffer.
    pub fn population(&self) -> &PopulationBuffer {
        &self.population
    }

    /// The start states.
    pub fn start_states(&self) -> &StartStates {
        &self.start_states
    }

    /// Every start state seen, one full observation (ending with its ξ) per row: the pool a
    /// design search draws its start states from.
    pub fn start_state_pool(&self) -> Matrix {
        self.start_states.to_matrix()
    }

    /// Id of the current design, if one was started.
    pub fn current_design(&self) -> Option<DesignId> {
        self.current
    }

    /// Serialises the three buffers and the current design id.
    pub fn write_to(&self, out: &mut impl Write) -> Result<(), SacError> {
        let mut enc = Encoder::new(out, REPLAY_MAGIC, "replay buffers")?;
        enc.scalar(u8::from(self.current.is_some()))?;
        enc.scalar(self.current.unwrap_or(0))?;
        enc.finish()?;
        self.individual.write_to(out)?;
        self.population.write_to(out)?;
        self.start_states.write_to(out)
    }

    /// Reads buffers written by [`ReplayBuffers::write_to`] and checks that the parts agree with
    /// each other and with `params`.
    pub fn read_from(input: &mut impl Read, params: &Valid<ReplayParams>) -> Result<Self, SacError> {
        let mut dec = Decoder::new(input, REPLAY_MAGIC, "replay buffers")?;
        let has_current: u8 = dec.scalar()?;
        let current: DesignId = dec.scalar()?;
        if has_current > 1 {
            return Err(dec.corrupt(format!("current-design flag {has_current}")));
        }
        dec.finish()?;
        let buffers = Self {
            params: (**params).clone(),
            individual: IndividualBuffer::read_from(input)?,
            population: PopulationBuffer::read_from(input)?,
            start_states: StartStates::read_from(input)?,
            current: (has_current == 1).then_some(current),
        };
        buffers.consistency().map_err(|reason| SacError::Corrupt { what: "replay buffers", reason })?;
        Ok(buffers)
    }

    /// Why the decoded parts do not fit together, if they do not.
    fn consistency(&self) -> Result<(), String> {
        let dims = self.population.dims();
        if self.individual.dims() != dims || self.start_states.obs_dim() != dims.obs() {
            return Err("the buffers have different dimensions".into());
        }
        if self.individual.capacity() != self.params.individual_capacity {
            return Err(format!(
                "individual capacity {} in the data, {} in the settings",
                self.individual.capacity(),
                self.params.individual_capacity
            ));
        }
        let current_xi = self.current.map(|id| self.population.design(id)).transpose().map_err(|e| e.to_string())?;
        if current_xi != self.individual.design() {
            return Err("the individual buffer's design is not the current design".into());
        }
        let n = self.population.n_designs();
        if self.start_states.design_ids.iter().any(|&id| id as usize >= n) {
            return Err(format!("a start state names a design beyond the {n} known"));
        }
        Ok(())
    }
}
