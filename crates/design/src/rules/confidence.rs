//! μ, μ + λσ or μ − λσ over the whole design box: the baseline's exploitation (μ of Q_pop) and
//! Q′'s optimistic exploration and pessimistic exploitation.

use super::{Acquisition, Inputs, Plan, Rule};
use crate::objective::Objective;
use crate::select::SelectError;
use coadapt_nn::Matrix;

/// The rule of [`Objective::Mean`], [`Objective::Ucb`] and [`Objective::Lcb`].
pub struct Confidence(pub Objective);

impl Rule for Confidence {
    fn plan(&self, inputs: Inputs<'_>) -> Result<Option<Plan>, SelectError> {
        Ok(Some(Plan { bounds: inputs.bounds.to_vec(), acquisition: Box::new(ByObjective(self.0)) }))
    }
}

/// Scores each candidate by an objective of its (μ, σ) ([`Objective::score`]).
pub(crate) struct ByObjective(pub Objective);

impl Acquisition for ByObjective {
    fn scores(&self, _candidates: &Matrix, mu: &[f32], sigma: &[f32], out: &mut Vec<f32>) {
        out.extend(mu.iter().zip(sigma).map(|(&m, &s)| self.0.score(m, s).expect("an objective that scores by (μ, σ)")));
    }
}
