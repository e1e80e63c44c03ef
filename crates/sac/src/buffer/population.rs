//! The population buffer of every design, each ξ stored once.

use std::io::{Read, Write};
use std::ops::Range;

use rand::Rng;

use super::ring::{Ring, sample_rows};
use super::{Batch, DesignId, Dims, Transition, check_len};
use crate::SacError;
use crate::codec::{Decoder, Encoder, checked_size};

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
        Self { ring: Ring::new(dims, usize::MAX), design_ids: Vec::new(), designs: Vec::new(), n_designs: 0 }
    }

    /// Bytes one stored transition takes: robot obs and next obs, action and reward as `f32`,
    /// a `u8` terminal flag and a `u32` design id. For the 17 + 6 + 6 bodies: 169 bytes, against
    /// 217 with full observations; 14 M transitions take 2.37 GB.
    pub fn bytes_per_transition(dims: &Dims) -> usize {
        size_of::<f32>() * (2 * dims.robot_obs + dims.action + 1) + size_of::<u8>() + size_of::<DesignId>()
    }

    /// Bytes held by the stored transitions and the design table (lengths, not spare capacity).
    pub fn stored_bytes(&self) -> usize {
        self.ring.stored_bytes() + size_of::<DesignId>() * self.design_ids.len() + size_of::<f32>() * self.designs.len()
    }

    /// Adds `xi` to the design table; transitions of it are pushed under the returned id.
    pub fn add_design(&mut self, xi: &[f32]) -> Result<DesignId, SacError> {
        check_len("xi", self.ring.dims.design, xi.len())?;
        let n = self.n_designs();
        let id = DesignId::try_from(n).map_err(|_| SacError::from(coadapt_params::Invalid::new("design id", n, "below 2^32")))?;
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
            return Err(SacError::UnknownDesign { id, known: self.n_designs });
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
    pub fn sample_into(&self, rng: &mut impl Rng, batch: &mut Batch, rows: Range<usize>) -> Result<(), SacError> {
        if self.is_empty() {
            return Err(SacError::Empty { buffer: "population" });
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
            return Err(dec.corrupt(format!("population capacity {} (it is unbounded)", ring.capacity)));
        }
        let design_ids: Vec<DesignId> = dec.block("design_ids", ring.len())?;
        let n_designs = dec.len("n_designs", DesignId::MAX as usize + 1)?;
        let designs = dec.block("designs", checked_size(&dec, n_designs, ring.dims.design)?)?;
        if let Some(&id) = design_ids.iter().find(|&&id| id as usize >= n_designs) {
            return Err(dec.corrupt(format!("design id {id} but only {n_designs} designs")));
        }
        dec.finish()?;
        Ok(Self { ring, design_ids, designs, n_designs })
    }
}
