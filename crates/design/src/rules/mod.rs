//! Design-selection rules: for one design decision, where the swarm searches and what it
//! maximises there. Each [`Objective`] is one [`Rule`], in a module of its own:
//! - `random`: no search, a uniform draw (the baseline's exploration);
//! - [`confidence`]: μ, μ + λσ or μ − λσ over the whole box (the baseline's exploitation, Q′'s);
//! - [`trust_region`]: μ − λσ inside a box around the best design so far (TuRBO);
//! - [`bo`]: expected improvement of a Gaussian process over the returns so far, alone or on
//!   the residual of the surrogate's μ.
//!
//! A rule sees the networks through the uncertainty source and the run through the designs
//! evaluated so far ([`Observed`]), so that rules which read the history need no other path.

pub mod bo;
pub mod confidence;
pub mod trust_region;

use crate::objective::Objective;
use crate::select::SelectError;
use crate::sources::Uncertainty;
use coadapt_nn::Matrix;
use rand_chacha::ChaCha8Rng;

/// A design evaluated so far and the return it reached (the run's choice of measure: its
/// robust return where the run measures one, else its best evaluation return, or the median of
/// its evaluation returns): what the rules that read the history see.
#[derive(Clone, Debug, PartialEq)]
pub struct Observed {
    /// The design ξ.
    pub xi: Vec<f32>,
    /// The return it reached.
    pub value: f32,
}

/// What the swarm maximises: one score per candidate.
pub trait Acquisition {
    /// Whether [`Acquisition::scores`] reads the source's μ and σ; when false the search never
    /// runs the source (μ and σ come as zeros).
    fn reads_source(&self) -> bool {
        true
    }

    /// Writes one score per row of `candidates` into `out` (appending), from the source's
    /// `mu` and `sigma` on them.
    fn scores(&self, candidates: &Matrix, mu: &[f32], sigma: &[f32], out: &mut Vec<f32>);
}

/// Where and what a rule searches for one design decision.
pub struct Plan {
    /// The box the swarm searches, `(lower, upper)` per dimension, inside the design bounds.
    pub bounds: Vec<(f32, f32)>,
    /// The score it maximises there.
    pub acquisition: Box<dyn Acquisition>,
}

/// What a rule may read for one design decision.
pub struct Inputs<'a> {
    /// The design bounds, `(lower, upper)` per dimension.
    pub bounds: &'a [(f32, f32)],
    /// Every design evaluated so far, presets first, in the order they were trained.
    pub history: &'a [Observed],
    /// How many of `history` are presets (the designs no rule chose).
    pub presets: usize,
    /// The method's uncertainty source.
    pub source: &'a mut dyn Uncertainty,
    /// The start states of this decision (μ and σ average over them).
    pub states: &'a Matrix,
    /// The draws the search scores every candidate with (common random numbers): a rule that
    /// reads the source itself reads it on a clone of them.
    pub draws: &'a ChaCha8Rng,
}

impl Inputs<'_> {
    /// The source's μ at each of `designs` (rows), on the search's draws.
    pub fn mu_at(&mut self, designs: &Matrix) -> Vec<f32> {
        let (mut mu, mut sigma) = (Vec::new(), Vec::new());
        self.source.estimate(designs, self.states, &mut self.draws.clone(), &mut mu, &mut sigma);
        mu
    }
}

/// One design-selection rule.
pub trait Rule {
    /// Where the swarm searches for this decision and what it maximises, or `None` to draw the
    /// design uniformly in the bounds instead.
    fn plan(&self, inputs: Inputs<'_>) -> Result<Option<Plan>, SelectError>;
}

/// The rule of `objective`.
pub fn rule(objective: Objective) -> Box<dyn Rule> {
    match objective {
        Objective::Random => Box::new(Random),
        Objective::Mean | Objective::Ucb { .. } | Objective::Lcb { .. } => Box::new(confidence::Confidence(objective)),
        Objective::TrustRegion { lambda, initial, min, max } => {
            Box::new(trust_region::TrustRegion { lambda, sides: trust_region::Sides { initial, min, max } })
        }
        Objective::Bo => Box::new(bo::Bo { hybrid: false }),
        Objective::BoHybrid => Box::new(bo::Bo { hybrid: true }),
    }
}

/// A uniform draw, no search (the baseline's exploration).
struct Random;

impl Rule for Random {
    fn plan(&self, _: Inputs<'_>) -> Result<Option<Plan>, SelectError> {
        Ok(None)
    }
}
