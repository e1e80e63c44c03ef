//! The first observation of every training episode, which the design search scores on.

use std::io::{Read, Write};

use coadapt_nn::Matrix;
use rand::Rng;

use super::{DesignId, MAX_DIM, check_len};
use crate::SacError;
use crate::codec::{Decoder, Encoder, checked_size};

/// First observation of every training episode, with its design id; the design search scores
/// candidates on these (with their ξ part replaced). Few (one per episode), so stored whole.
#[derive(Clone, Debug, PartialEq)]
pub struct StartStates {
    obs_dim: usize,
    obs: Vec<f32>,
    pub(super) design_ids: Vec<DesignId>,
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
        Self { obs_dim, obs: Vec::new(), design_ids: Vec::new() }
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
    pub fn sample_into(&self, n: usize, rng: &mut impl Rng, out: &mut Matrix) -> Result<(), SacError> {
        if self.is_empty() {
            return Err(SacError::Empty { buffer: "start-state" });
        }
        out.resize(n, self.obs_dim);
        for row in 0..n {
            let i = rng.random_range(0..self.len());
            out.row_mut(row).copy_from_slice(&self.obs[i * self.obs_dim..][..self.obs_dim]);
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
        Ok(Self { obs_dim, obs, design_ids })
    }
}
