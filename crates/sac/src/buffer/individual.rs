//! The individual (species) buffer of the current design.

use std::io::{Read, Write};
use std::ops::Range;

use rand::Rng;

use super::ring::{Ring, sample_rows};
use super::{Batch, Dims, Transition, check_len};
use crate::SacError;
use crate::codec::{Decoder, Encoder};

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
            return Err(coadapt_params::Invalid::new("individual_capacity", 0, "at least 1").into());
        }
        Ok(Self { ring: Ring::new(dims, capacity), xi: None })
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
    pub fn sample_into(&self, rng: &mut impl Rng, batch: &mut Batch, rows: Range<usize>) -> Result<(), SacError> {
        match self.xi.as_deref() {
            Some(xi) if self.ring.len() > 0 => {
                sample_rows(&self.ring, |_| xi, rng, batch, rows);
                Ok(())
            }
            _ => Err(SacError::Empty { buffer: "individual" }),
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
        Ok(Self { ring, xi: (has_xi == 1).then_some(xi) })
    }
}
