//! coadapt-design: choosing the next design ξ.
//!
//! A method is an uncertainty source ([`Uncertainty`]: μ(ξ), σ(ξ) over start states), an
//! exploration and an exploitation [`Objective`] (each a rule of [`rules`]: over (μ, σ), in a
//! trust region, or Bayesian optimisation over the returns so far), and a [`Schedule`] saying
//! which phase each design is in. [`Selection::select_design`] runs the [`Pso`] over the objective,
//! one batched `estimate` per swarm iteration, and returns the chosen ξ with its μ, σ and phase.
//! The baseline (Luck et al. 2019) is [`SelectionParams::default`]: [`DeterministicQ`], explore
//! by a random design, exploit μ, alternate 1:1.
#![warn(missing_docs)]

pub mod objective;
pub mod pso;
pub mod rules;
pub mod select;
pub mod sources;

pub use objective::{Objective, Phase, Schedule};
pub use pso::{BoundsError, EarlyStop, Pso, PsoParams, PsoResult};
pub use rules::Observed;
pub use select::{DesignChoice, Masks, SelectError, Selection, SelectionParams, SourceKind, estimate_at, random_design, sample_rows};
pub use sources::{
    DeterministicQ, Ensemble, PolicyQ, PolicyQError, QFunction, QPrime, StartStateVariance, Uncertainty, substitute_designs,
};
