//! Replay buffers of the co-adaptation loop (Luck et al. 2019): the individual (species) buffer of
//! the current design, the population buffer of all designs, and the start states.
//!
//! Observations are `robot ++ ξ`. Within one design ξ never changes, so both transition buffers
//! store only the robot part of `obs` and `next_obs`; the population buffer keeps each ξ once, in a
//! design table, plus a `u32` design id per transition. Sampling rebuilds the full observations,
//! bit for bit as they were pushed ([`PopulationBuffer::push`] checks the ξ tail to guarantee it).

use std::io::{Read, Write};
use std::ops::Range;

use coadapt_nn::Matrix;
use rand::Rng;
use serde::{Deserialize, Serialize};

use crate::SacError;
use crate::codec::{Decoder, Encoder, checked_size};
use crate::params::{Valid, require};

/// Index of a design in the population buffer's design table.
pub type DesignId = u32;

/// Largest dimension a decoded buffer may claim (guards sizes computed from corrupt headers).
const MAX_DIM: usize = 1 << 16;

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

    fn write<W: Write>(&self, enc: &mut Encoder<'_, W>) -> Result<(), SacError> {
        enc.len(self.robot_obs)?;
        enc.len(self.design)?;
        enc.len(self.action)
    }

    fn read<R: Read>(dec: &mut Decoder<'_, R>) -> Result<Self, SacError> {
        Ok(Self {
            robot_obs: dec.len("robot_obs", MAX_DIM)?,
            design: dec.len("design", MAX_DIM)?,
            action: dec.len("action", MAX_DIM)?,
        })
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
fn check_len(what: &'static str, expected: usize, found: usize) -> Result<(), SacError> {
    if expected == found {
        Ok(())
    } else {
        Err(SacError::Length {
            what,
            expected,
            found,
        })
    }
}

/// Ring of robot-part transitions: the storage shared by both transition buffers.
#[derive(Clone, Debug, PartialEq)]
struct Ring {
    dims: Dims,
    capacity: usize,
    /// Slot the next push writes once the ring is full (equals the length until then).
    head: usize,
    robot_obs: Vec<f32>,
    next_robot_obs: Vec<f32>,
    actions: Vec<f32>,
    rewards: Vec<f32>,
    terminals: Vec<u8>,
}

impl Ring {
    fn new(dims: Dims, capacity: usize) -> Self {
        Self {
            dims,
            capacity,
            head: 0,
            robot_obs: Vec::new(),
            next_robot_obs: Vec::new(),
            actions: Vec::new(),
            rewards: Vec::new(),
            terminals: Vec::new(),
        }
    }

    fn len(&self) -> usize {
        self.rewards.len()
    }

    fn clear(&mut self) {
        self.head = 0;
        self.robot_obs.clear();
        self.next_robot_obs.clear();
        self.actions.clear();
        self.rewards.clear();
        self.terminals.clear();
    }

    /// Checks the lengths of `t` and that both observations end with `xi`.
    fn check(&self, t: &Transition<'_>, id: DesignId, xi: &[f32]) -> Result<(), SacError> {
        let d = &self.dims;
        check_len("obs", d.obs(), t.obs.len())?;
        check_len("next_obs", d.obs(), t.next_obs.len())?;
        check_len("action", d.action, t.action.len())?;
        for (what, obs) in [("obs", t.obs), ("next_obs", t.next_obs)] {
            let tail = &obs[d.robot_obs..];
            if tail != xi {
                return Err(SacError::DesignMismatch {
                    what,
                    id,
                    expected: xi.to_vec(),
                    found: tail.to_vec(),
                });
            }
        }
        Ok(())
    }

    /// Stores the robot part of a checked transition; returns the slot it went to.
    fn push(&mut self, t: &Transition<'_>) -> usize {
        let (r, a) = (self.dims.robot_obs, self.dims.action);
        let slot = self.head;
        if self.len() < self.capacity {
            self.robot_obs.extend_from_slice(&t.obs[..r]);
            self.next_robot_obs.extend_from_slice(&t.next_obs[..r]);
            self.actions.extend_from_slice(t.action);
            self.rewards.push(t.reward);
            self.terminals.push(u8::from(t.terminal));
        } else {
            self.robot_obs[slot * r..][..r].copy_from_slice(&t.obs[..r]);
            self.next_robot_obs[slot * r..][..r].copy_from_slice(&t.next_obs[..r]);
            self.actions[slot * a..][..a].copy_from_slice(t.action);
            self.rewards[slot] = t.reward;
            self.terminals[slot] = u8::from(t.terminal);
        }
        self.head = (slot + 1) % self.capacity;
        slot
    }

    /// Writes transition `i`, with design `xi`, into row `row` of `batch`.
    fn copy_to(&self, i: usize, xi: &[f32], batch: &mut Batch, row: usize) {
        let (r, a) = (self.dims.robot_obs, self.dims.action);
        for (dst, src) in [
            (batch.obs.row_mut(row), &self.robot_obs),
            (batch.next_obs.row_mut(row), &self.next_robot_obs),
        ] {
            dst[..r].copy_from_slice(&src[i * r..][..r]);
            dst[r..].copy_from_slice(xi);
        }
        batch
            .actions
            .row_mut(row)
            .copy_from_slice(&self.actions[i * a..][..a]);
        batch.rewards[row] = self.rewards[i];
        batch.terminals[row] = f32::from(self.terminals[i]);
    }

    /// Bytes held by the stored transitions (lengths, not spare capacity).
    fn stored_bytes(&self) -> usize {
        size_of::<f32>()
            * (self.robot_obs.len()
                + self.next_robot_obs.len()
                + self.actions.len()
                + self.rewards.len())
            + size_of::<u8>() * self.terminals.len()
    }

    fn write<W: Write>(&self, enc: &mut Encoder<'_, W>) -> Result<(), SacError> {
        self.dims.write(enc)?;
        enc.len(self.capacity)?;
        enc.len(self.head)?;
        enc.len(self.len())?;
        enc.block(&self.robot_obs)?;
        enc.block(&self.next_robot_obs)?;
        enc.block(&self.actions)?;
        enc.block(&self.rewards)?;
        enc.block(&self.terminals)
    }

    fn read<R: Read>(dec: &mut Decoder<'_, R>) -> Result<Self, SacError> {
        let dims = Dims::read(dec)?;
        let capacity = dec.len("capacity", usize::MAX)?;
        let head = dec.len("head", usize::MAX)?;
        let len = dec.len("len", capacity)?;
        let head_ok = if len < capacity {
            head == len
        } else {
            head < capacity
        };
        if capacity == 0 || !head_ok {
            return Err(dec.corrupt(format!(
                "ring head {head}, len {len}, capacity {capacity} are inconsistent"
            )));
        }
        let robot = checked_size(dec, len, dims.robot_obs)?;
        let action = checked_size(dec, len, dims.action)?;
        let ring = Self {
            dims,
            capacity,
            head,
            robot_obs: dec.block("robot_obs", robot)?,
            next_robot_obs: dec.block("next_robot_obs", robot)?,
            actions: dec.block("actions", action)?,
            rewards: dec.block("rewards", len)?,
            terminals: dec.block("terminals", len)?,
        };
        if ring.terminals.iter().any(|&t| t > 1) {
            return Err(dec.corrupt("terminal flag other than 0 or 1".into()));
        }
        Ok(ring)
    }
}

/// Draws `rows.len()` indices uniformly with replacement from `0..len` and copies those
/// transitions into `rows` of `batch`, with the ξ that `xi_of(index)` gives.
fn sample_rows<'a>(
    ring: &'a Ring,
    xi_of: impl Fn(usize) -> &'a [f32],
    rng: &mut impl Rng,
    batch: &mut Batch,
    rows: Range<usize>,
) {
    for row in rows {
        let i = rng.random_range(0..ring.len());
        ring.copy_to(i, xi_of(i), batch, row);
    }
}

/// The individual (species) buffer: transitions of the current design only, a ring of fixed
/// capacity (reference: 10⁶), emptied by [`IndividualBuffer::start_design`].
#[derive(Clone, Debug, PartialEq)]
pub struct IndividualBuffer {
    ring: Ring,
    xi: Option<Vec<f32>>,
}

const INDIVIDUAL_MAGIC: &[u8; 8] = b"CAD-IND\0";

impl IndividualBuffer {
    /// An empty buffer holding at most `capacity` transitions (oldest overwritten first).
    pub fn new(dims: Dims, capacity: usize) -> Result<Self, SacError> {
        if capacity == 0 {
            return Err(SacError::Invalid {
                field: "individual_capacity",
                value: "0".into(),
                allowed: ">= 1",
            });
        }
        Ok(Self {
            ring: Ring::new(dims, capacity),
            xi: None,
        })
    }

    /// Empties the buffer and files the following transitions under design `xi`.
    pub fn start_design(&mut self, xi: &[f32]) -> Result<(), SacError> {
        check_len("xi", self.ring.dims.design, xi.len())?;
        self.ring.clear();
        self.xi = Some(xi.to_vec());
        Ok(())
    }

    /// Stores one transition of the current design.
    pub fn push(&mut self, t: &Transition<'_>) -> Result<(), SacError> {
        let xi = self.xi.as_deref().ok_or(SacError::NoDesign)?;
        self.ring.check(t, 0, xi)?;
        self.ring.push(t);
        Ok(())
    }

    /// Fills `rows` of `batch` (shaped by [`Batch::resize`]) with uniform draws, with replacement.
    pub fn sample_into(
        &self,
        rng: &mut impl Rng,
        batch: &mut Batch,
        rows: Range<usize>,
    ) -> Result<(), SacError> {
        match self.xi.as_deref() {
            Some(xi) if self.ring.len() > 0 => {
                sample_rows(&self.ring, |_| xi, rng, batch, rows);
                Ok(())
            }
            _ => Err(SacError::Empty {
                buffer: "individual",
            }),
        }
    }

    /// Number of transitions held.
    pub fn len(&self) -> usize {
        self.ring.len()
    }

    /// True when the buffer holds nothing.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Most transitions it holds.
    pub fn capacity(&self) -> usize {
        self.ring.capacity
    }

    /// The dimensions it was made for.
    pub fn dims(&self) -> Dims {
        self.ring.dims
    }

    /// ξ of the current design, if one was started.
    pub fn design(&self) -> Option<&[f32]> {
        self.xi.as_deref()
    }

    /// Serialises the whole buffer (raw little-endian, versioned, checksummed).
    pub fn write_to(&self, out: &mut impl Write) -> Result<(), SacError> {
        let mut enc = Encoder::new(out, INDIVIDUAL_MAGIC, "individual buffer")?;
        self.ring.write(&mut enc)?;
        let xi = self.xi.as_deref().unwrap_or(&[]);
        enc.scalar(u8::from(self.xi.is_some()))?;
        enc.block(xi)?;
        enc.finish()
    }

    /// Reads a buffer written by [`IndividualBuffer::write_to`].
    pub fn read_from(input: &mut impl Read) -> Result<Self, SacError> {
        let mut dec = Decoder::new(input, INDIVIDUAL_MAGIC, "individual buffer")?;
        let ring = Ring::read(&mut dec)?;
        let has_xi: u8 = dec.scalar()?;
        let xi = dec.block("xi", if has_xi == 1 { ring.dims.design } else { 0 })?;
        if has_xi > 1 || (has_xi == 0 && ring.len() > 0) {
            return Err(dec.corrupt("transitions without a design".into()));
        }
        dec.finish()?;
        Ok(Self {
            ring,
            xi: (has_xi == 1).then_some(xi),
        })
    }
}

/// The population buffer: every transition of every design, never emptied. Each ξ is stored
/// once in a design table; a transition stores its robot observations and a [`DesignId`].
#[derive(Clone, Debug, PartialEq)]
pub struct PopulationBuffer {
    ring: Ring,
    design_ids: Vec<DesignId>,
    /// ξ of design `i` at `designs[i * dims.design..][..dims.design]`.
    designs: Vec<f32>,
    n_designs: usize,
}

const POPULATION_MAGIC: &[u8; 8] = b"CAD-POP\0";

impl PopulationBuffer {
    /// An empty, unbounded buffer.
    pub fn new(dims: Dims) -> Self {
        Self {
            ring: Ring::new(dims, usize::MAX),
            design_ids: Vec::new(),
            designs: Vec::new(),
            n_designs: 0,
        }
    }

    /// Bytes one stored transition takes: robot obs and next obs, action and reward as `f32`,
    /// a `u8` terminal flag and a `u32` design id. For the 17 + 6 + 6 bodies: 169 bytes, against
    /// 217 with full observations; 14 M transitions take 2.37 GB.
    pub fn bytes_per_transition(dims: &Dims) -> usize {
        size_of::<f32>() * (2 * dims.robot_obs + dims.action + 1)
            + size_of::<u8>()
            + size_of::<DesignId>()
    }

    /// Bytes held by the stored transitions and the design table (lengths, not spare capacity).
    pub fn stored_bytes(&self) -> usize {
        self.ring.stored_bytes()
            + size_of::<DesignId>() * self.design_ids.len()
            + size_of::<f32>() * self.designs.len()
    }

    /// Adds `xi` to the design table; transitions of it are pushed under the returned id.
    pub fn add_design(&mut self, xi: &[f32]) -> Result<DesignId, SacError> {
        check_len("xi", self.ring.dims.design, xi.len())?;
        let id = DesignId::try_from(self.n_designs()).map_err(|_| SacError::Invalid {
            field: "design id",
            value: self.n_designs().to_string(),
            allowed: "below 2^32",
        })?;
        self.designs.extend_from_slice(xi);
        self.n_designs += 1;
        Ok(id)
    }

    /// Number of designs in the table.
    pub fn n_designs(&self) -> usize {
        self.n_designs
    }

    /// ξ of design `id`.
    pub fn design(&self, id: DesignId) -> Result<&[f32], SacError> {
        if id as usize >= self.n_designs {
            return Err(SacError::UnknownDesign {
                id,
                known: self.n_designs,
            });
        }
        let d = self.ring.dims.design;
        Ok(&self.designs[id as usize * d..][..d])
    }

    /// Stores one transition of design `id`; both observations must end with that design's ξ.
    pub fn push(&mut self, id: DesignId, t: &Transition<'_>) -> Result<(), SacError> {
        let xi = self.design(id)?;
        self.ring.check(t, id, xi)?;
        match self.ring.push(t) {
            slot if slot == self.design_ids.len() => self.design_ids.push(id),
            slot => self.design_ids[slot] = id,
        }
        Ok(())
    }

    /// Fills `rows` of `batch` (shaped by [`Batch::resize`]) with uniform draws, with replacement,
    /// rebuilding each observation from its robot part and its design's ξ.
    pub fn sample_into(
        &self,
        rng: &mut impl Rng,
        batch: &mut Batch,
        rows: Range<usize>,
    ) -> Result<(), SacError> {
        if self.is_empty() {
            return Err(SacError::Empty {
                buffer: "population",
            });
        }
        let d = self.ring.dims.design;
        let xi_of = |i: usize| {
            let start = self.design_ids[i] as usize * d;
            &self.designs[start..start + d]
        };
        sample_rows(&self.ring, xi_of, rng, batch, rows);
        Ok(())
    }

    /// Number of transitions held.
    pub fn len(&self) -> usize {
        self.ring.len()
    }

    /// True when the buffer holds nothing.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The dimensions it was made for.
    pub fn dims(&self) -> Dims {
        self.ring.dims
    }

    /// Serialises the whole buffer (raw little-endian, versioned, checksummed).
    pub fn write_to(&self, out: &mut impl Write) -> Result<(), SacError> {
        let mut enc = Encoder::new(out, POPULATION_MAGIC, "population buffer")?;
        self.ring.write(&mut enc)?;
        enc.block(&self.design_ids)?;
        enc.len(self.n_designs())?;
        enc.block(&self.designs)?;
        enc.finish()
    }

    /// Reads a buffer written by [`PopulationBuffer::write_to`].
    pub fn read_from(input: &mut impl Read) -> Result<Self, SacError> {
        let mut dec = Decoder::new(input, POPULATION_MAGIC, "population buffer")?;
        let ring = Ring::read(&mut dec)?;
        if ring.capacity != usize::MAX {
            return Err(dec.corrupt(format!(
                "population capacity {} (it is unbounded)",
                ring.capacity
            )));
        }
        let design_ids: Vec<DesignId> = dec.block("design_ids", ring.len())?;
        let n_designs = dec.len("n_designs", DesignId::MAX as usize + 1)?;
        let designs = dec.block("designs", checked_size(&dec, n_designs, ring.dims.design)?)?;
        if let Some(&id) = design_ids.iter().find(|&&id| id as usize >= n_designs) {
            return Err(dec.corrupt(format!("design id {id} but only {n_designs} designs")));
        }
        dec.finish()?;
        Ok(Self {
            ring,
            design_ids,
            designs,
            n_designs,
        })
    }
}

/// First observation of every training episode, with its design id; the design search scores
/// candidates on these (with their ξ part replaced). Few (one per episode), so stored whole.
#[derive(Clone, Debug, PartialEq)]
pub struct StartStates {
    obs_dim: usize,
    obs: Vec<f32>,
    design_ids: Vec<DesignId>,
}

const START_MAGIC: &[u8; 8] = b"CAD-STA\0";

impl StartStates {
    /// Every start state, one full observation (ending with its ξ) per row.
    pub fn to_matrix(&self) -> Matrix {
        let mut m = Matrix::zeros(self.len(), self.obs_dim());
        for i in 0..self.len() {
            let (obs, _) = self.get(i).expect("index below len");
            m.row_mut(i).copy_from_slice(obs);
        }
        m
    }

    /// An empty set of `obs_dim`-sized start states.
    pub fn new(obs_dim: usize) -> Self {
        Self {
            obs_dim,
            obs: Vec::new(),
            design_ids: Vec::new(),
        }
    }

    /// Adds the first observation of an episode of design `id`.
    pub fn push(&mut self, id: DesignId, obs: &[f32]) -> Result<(), SacError> {
        check_len("start state", self.obs_dim, obs.len())?;
        self.obs.extend_from_slice(obs);
        self.design_ids.push(id);
        Ok(())
    }

    /// Start state `i` and its design id.
    pub fn get(&self, i: usize) -> Option<(&[f32], DesignId)> {
        let id = *self.design_ids.get(i)?;
        Some((&self.obs[i * self.obs_dim..][..self.obs_dim], id))
    }

    /// Draws `n` start states uniformly with replacement into the rows of `out` (resized to
    /// `n × obs_dim`).
    pub fn sample_into(
        &self,
        n: usize,
        rng: &mut impl Rng,
        out: &mut Matrix,
    ) -> Result<(), SacError> {
        if self.is_empty() {
            return Err(SacError::Empty {
                buffer: "start-state",
            });
        }
        out.resize(n, self.obs_dim);
        for row in 0..n {
            let i = rng.random_range(0..self.len());
            out.row_mut(row)
                .copy_from_slice(&self.obs[i * self.obs_dim..][..self.obs_dim]);
        }
        Ok(())
    }

    /// Number of start states.
    pub fn len(&self) -> usize {
        self.design_ids.len()
    }

    /// True when there are none.
    pub fn is_empty(&self) -> bool {
        self.design_ids.is_empty()
    }

    /// Size of one start state.
    pub fn obs_dim(&self) -> usize {
        self.obs_dim
    }

    /// Serialises the start states (raw little-endian, versioned, checksummed).
    pub fn write_to(&self, out: &mut impl Write) -> Result<(), SacError> {
        let mut enc = Encoder::new(out, START_MAGIC, "start states")?;
        enc.len(self.obs_dim)?;
        enc.len(self.len())?;
        enc.block(&self.design_ids)?;
        enc.block(&self.obs)?;
        enc.finish()
    }

    /// Reads start states written by [`StartStates::write_to`].
    pub fn read_from(input: &mut impl Read) -> Result<Self, SacError> {
        let mut dec = Decoder::new(input, START_MAGIC, "start states")?;
        let obs_dim = dec.len("obs_dim", MAX_DIM)?;
        let len = dec.len("len", usize::MAX)?;
        let design_ids = dec.block("design_ids", len)?;
        let obs = dec.block("obs", checked_size(&dec, len, obs_dim)?)?;
        dec.finish()?;
        Ok(Self {
            obs_dim,
            obs,
            design_ids,
        })
    }
}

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
        Self {
            individual_capacity: 1_000_000,
            ind_batch_from_individual: 230,
            ind_batch_from_population: 26,
            pop_batch: 256,
        }
    }
}

impl ReplayParams {
    /// Checks every field; the error names the first field out of range.
    pub fn check(self) -> Result<Valid<Self>, SacError> {
        require(
            self.individual_capacity >= 1,
            "individual_capacity",
            self.individual_capacity,
            ">= 1",
        )?;
        // Batches are allocated whole and their two parts added: the upper bounds keep a typo
        // from aborting on allocation or overflowing the sum.
        require(
            self.ind_batch_from_individual >= 1,
            "ind_batch_from_individual",
            self.ind_batch_from_individual,
            ">= 1",
        )?;
        require(self.pop_batch >= 1, "pop_batch", self.pop_batch, ">= 1")?;
        for (field, rows) in [
            ("ind_batch_from_individual", self.ind_batch_from_individual),
            ("ind_batch_from_population", self.ind_batch_from_population),
            ("pop_batch", self.pop_batch),
        ] {
            require(rows <= MAX_BATCH, field, rows, "at most 1048576")?;
        }
        Ok(Valid::checked(self))
    }

    /// Rows of an individual batch.
    pub fn ind_batch(&self) -> usize {
        self.ind_batch_from_individual + self.ind_batch_from_population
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
            individual: IndividualBuffer::new(dims, params.individual_capacity)
                .expect("checked capacity"),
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
        self.individual
            .sample_into(rng, batch, n_pop..self.params.ind_batch())
    }

    /// A population batch: `pop_batch` population rows.
    pub fn population_batch(&self, rng: &mut impl Rng, batch: &mut Batch) -> Result<(), SacError> {
        batch.resize(self.params.pop_batch, &self.population.dims());
        self.population
            .sample_into(rng, batch, 0..self.params.pop_batch)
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
    pub fn read_from(
        input: &mut impl Read,
        params: &Valid<ReplayParams>,
    ) -> Result<Self, SacError> {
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
        buffers.consistency().map_err(|reason| SacError::Corrupt {
            what: "replay buffers",
            reason,
        })?;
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
        let current_xi = self
            .current
            .map(|id| self.population.design(id))
            .transpose()
            .map_err(|e| e.to_string())?;
        if current_xi != self.individual.design() {
            return Err("the individual buffer's design is not the current design".into());
        }
        let n = self.population.n_designs();
        if self
            .start_states
            .design_ids
            .iter()
            .any(|&id| id as usize >= n)
        {
            return Err(format!("a start state names a design beyond the {n} known"));
        }
        Ok(())
    }
}
