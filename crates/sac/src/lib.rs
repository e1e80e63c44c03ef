//! coadapt-sac: design-conditioned Soft Actor-Critic as Luck et al. (2019) use it through rlkit.
//!
//! - [`buffer`]: the individual, population and start-state buffers; the population buffer
//!   stores each design vector ξ once and rebuilds observations (robot ++ ξ) at sample time.
//! - [`policy`]: the tanh-Gaussian policy.
//! - [`loss`]: the soft Bellman target, critic and policy losses as small functions, shared by
//!   SAC and its uncertainty variants.
//! - [`sac`]: twin-Q SAC with target nets, its settings ([`SacParams`]) and checkpoints.
//! - [`qprime`] and [`ensemble`]: the extra population critics of the uncertainty methods (Q′
//!   with MC dropout, a Q-ensemble), trained on SAC's population batches, read by nothing in SAC.
#![warn(missing_docs)]

pub mod buffer;
mod codec;
mod critic;
pub mod dropout;
pub mod ensemble;
mod error;
pub mod loss;
mod mc;
pub mod policy;
pub mod qprime;
pub mod sac;

pub use buffer::{Batch, DesignId, Dims, IndividualBuffer, PopulationBuffer, ReplayBuffers, ReplayParams, StartStates, Transition};
pub use critic::{Critic, TargetUpdate};
pub use dropout::{CriticDropout, CriticMasks, Passes, PolicyReduce, UMode};
pub use ensemble::{EnsembleCritics, EnsembleMember, EnsembleParams, EnsembleRole, MemberData, PolicyCritic};
pub use error::SacError;
pub use policy::{Policy, PolicySample};
pub use qprime::{QPrimeCritic, QPrimeParams};
pub use sac::{Losses, Noise, Sac, SacParams};
