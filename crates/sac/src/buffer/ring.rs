//! The ring of robot-part transitions that both transition buffers store into.

use std::io::{Read, Write};
use std::ops::Range;

use rand::Rng;

use super::{Batch, DesignId, Dims, Transition, check_len};
use crate::SacError;
use crate::codec::{Decoder, Encoder, checked_size};

/// Ring of robot-part transitions: the storage shared by both transition buffers.
#[derive(Clone, Debug, PartialEq)]
pub(super) struct Ring {
    pub(super) dims: Dims,
    pub(super) capacity: usize,
    /// Slot the next push writes once the ring is full (equals the length until then).
    pub(super) head: usize,
    pub(super) robot_obs: Vec<f32>,
    pub(super) next_robot_obs: Vec<f32>,
    pub(super) actions: Vec<f32>,
    pub(super) rewards: Vec<f32>,
    pub(super) terminals: Vec<u8>,
}

impl Ring {
    pub(super) fn new(dims: Dims, capacity: usize) -> Self {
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

    pub(super) fn len(&self) -> usize {
        self.rewards.len()
    }

    pub(super) fn clear(&mut self) {
        self.head = 0;
        self.robot_obs.clear();
        self.next_robot_obs.clear();
        self.actions.clear();
        self.rewards.clear();
        self.terminals.clear();
    }

    /// Checks the lengths of `t` and that both observations end with `xi`.
    pub(super) fn check(&self, t: &Transition<'_>, id: DesignId, xi: &[f32]) -> Result<(), SacError> {
        let d = &self.dims;
        check_len("obs", d.obs(), t.obs.len())?;
        check_len("next_obs", d.obs(), t.next_obs.len())?;
        check_len("action", d.action, t.action.len())?;
        for (what, obs) in [("obs", t.obs), ("next_obs", t.next_obs)] {
            let tail = &obs[d.robot_obs..];
            if tail != xi {
                return Err(SacError::DesignMismatch { what, id, expected: xi.to_vec(), found: tail.to_vec() });
            }
        }
        Ok(())
    }

    /// Stores the robot part of a checked transition; returns the slot it went to.
    pub(super) fn push(&mut self, t: &Transition<'_>) -> usize {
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
    pub(super) fn copy_to(&self, i: usize, xi: &[f32], batch: &mut Batch, row: usize) {
        let (r, a) = (self.dims.robot_obs, self.dims.action);
        for (dst, src) in [(batch.obs.row_mut(row), &self.robot_obs), (batch.next_obs.row_mut(row), &self.next_robot_obs)] {
            dst[..r].copy_from_slice(&src[i * r..][..r]);
            dst[r..].copy_from_slice(xi);
        }
        batch.actions.row_mut(row).copy_from_slice(&self.actions[i * a..][..a]);
        batch.rewards[row] = self.rewards[i];
        batch.terminals[row] = f32::from(self.terminals[i]);
    }

    /// Bytes held by the stored transitions (lengths, not spare capacity).
    pub(super) fn stored_bytes(&self) -> usize {
        size_of::<f32>() * (self.robot_obs.len() + self.next_robot_obs.len() + self.actions.len() + self.rewards.len())
            + size_of::<u8>() * self.terminals.len()
    }

    pub(super) fn write<W: Write>(&self, enc: &mut Encoder<'_, W>) -> Result<(), SacError> {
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

    pub(super) fn read<R: Read>(dec: &mut Decoder<'_, R>) -> Result<Self, SacError> {
        let dims = Dims::read(dec)?;
        let capacity = dec.len("capacity", usize::MAX)?;
        let head = dec.len("head", usize::MAX)?;
        let len = dec.len("len", capacity)?;
        let head_ok = if len < capacity { head == len } else { head < capacity };
        if capacity == 0 || !head_ok {
            return Err(dec.corrupt(format!("ring head {head}, len {len}, capacity {capacity} are inconsistent")));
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
pub(super) fn sample_rows<'a>(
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
