//! The one error type of the crate.

use coadapt_nn::NnError;
use coadapt_params::Invalid;

/// Everything that can go wrong in the replay buffers, the SAC settings and SAC checkpoints.
#[derive(Debug, thiserror::Error)]
pub enum SacError {
    /// A setting is outside its allowed range.
    #[error(transparent)]
    Invalid(#[from] Invalid),
    /// A slice handed in has the wrong length for the buffer's dimensions.
    #[error("{what} has {found} values, expected {expected}")]
    Length {
        /// What was handed in, e.g. `obs` or `xi`.
        what: &'static str,
        /// Length the dimensions call for.
        expected: usize,
        /// Length given.
        found: usize,
    },
    /// An observation's design part (its ξ tail) differs from the design it is filed under.
    #[error("{what} ends with design {found:?}, but it is filed under design {id} = {expected:?}")]
    DesignMismatch {
        /// `obs` or `next_obs`.
        what: &'static str,
        /// The design id it was pushed under (0 in the individual buffer, which has one design).
        id: u32,
        /// ξ of that design.
        expected: Vec<f32>,
        /// The tail of the observation.
        found: Vec<f32>,
    },
    /// A design id that the population buffer has not handed out.
    #[error("unknown design id {id} ({known} designs known)")]
    UnknownDesign {
        /// The id given.
        id: u32,
        /// How many designs the table holds.
        known: usize,
    },
    /// A transition was pushed before any design was started.
    #[error("no design started: call start_design before pushing transitions")]
    NoDesign,
    /// Sampling from a buffer that holds nothing.
    #[error("cannot sample from the empty {buffer} buffer")]
    Empty {
        /// Which buffer: `individual`, `population` or `start-state`.
        buffer: &'static str,
    },
    /// Reading or writing a serialised buffer failed at the I/O level.
    #[error("{op} {what}: {source}")]
    Io {
        /// `read` or `write`.
        op: &'static str,
        /// What was being read or written.
        what: &'static str,
        /// The underlying error.
        source: std::io::Error,
    },
    /// A serialised buffer is truncated, corrupt or of another version.
    #[error("corrupt {what}: {reason}")]
    Corrupt {
        /// What was being read.
        what: &'static str,
        /// What is wrong with it.
        reason: String,
    },
    /// A network or optimiser checkpoint could not be loaded or saved.
    #[error(transparent)]
    Nn(#[from] NnError),
}
