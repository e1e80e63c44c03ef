//! Bayesian optimisation over the returns observed so far: a Gaussian process (egobox-gp's
//! Kriging: Matérn 5/2 kernel, ARD length-scales fitted by marginal likelihood, constant mean)
//! on the designs evaluated so far, and the swarm maximises its expected improvement over the
//! best return so far.
//!
//! The hybrid's GP models the residual of the surrogate: its prior mean is a + b·μ(ξ), a line
//! fitted by least squares to the returns so far against the source's μ at their designs (μ
//! and returns have different scales: Q is a discounted, reward-scaled value). Where the
//! surrogate ranks designs well the line carries it; where it does not, b → 0 and the GP alone
//! remains.
//!
//! With fewer than [`MIN_OBSERVATIONS`] designs (or returns that do not vary) no GP can be
//! fitted: the rule then draws uniformly, as BO's own initial design does, and says so in the
//! log.

use super::{Acquisition, Inputs, Plan, Rule};
use crate::select::SelectError;
use coadapt_nn::Matrix;
use egobox_gp::GaussianProcess;
use egobox_gp::correlation_models::Matern52Corr;
use egobox_gp::mean_models::ConstantMean;
use linfa::prelude::{Dataset, Fit};
use ndarray::{Array1, Array2};

/// Fewest evaluated designs a GP is fitted to.
pub const MIN_OBSERVATIONS: usize = 2;

/// Fewest evaluated designs the hybrid fits its line to (two points fit any line exactly and
/// leave the GP nothing).
pub const MIN_LINE_OBSERVATIONS: usize = 3;

/// Starts of the length-scale optimisation. Above 1, so that egobox draws them from its
/// seeded Latin hypercube (with 1 it seeds a start from the OS's entropy: no run would repeat).
const LIKELIHOOD_STARTS: usize = 10;

/// The rule of [`crate::Objective::Bo`] and [`crate::Objective::BoHybrid`].
pub struct Bo {
    /// Whether the GP models the residual of the source's μ.
    pub hybrid: bool,
}

impl Rule for Bo {
    fn plan(&self, mut inputs: Inputs<'_>) -> Result<Option<Plan>, SelectError> {
        let history = inputs.history;
        if history.len() < MIN_OBSERVATIONS {
            log::info!("bo: {} designs evaluated, a GP needs {MIN_OBSERVATIONS}: drawing this one uniformly", history.len());
            return Ok(None);
        }
        let designs = Matrix::from_vec(history.len(), inputs.bounds.len(), history.iter().flat_map(|o| o.xi.clone()).collect());
        let returns: Vec<f64> = history.iter().map(|o| f64::from(o.value)).collect();
        // The plain GP's prior mean is 0 and reads no μ.
        let (line, mu) = if self.hybrid {
            let mu = inputs.mu_at(&designs);
            (Line::fit(&mu, &returns), mu)
        } else {
            (Line::ZERO, vec![0.0; history.len()])
        };
        let residuals: Vec<f64> = returns.iter().zip(&mu).map(|(y, &m)| y - line.at(m)).collect();
        let gp = match Gp::fit(&designs, &residuals, inputs.bounds) {
            Ok(gp) => gp,
            Err(why) => {
                log::warn!("bo: no GP fits the {} returns so far ({why}): drawing this design uniformly", history.len());
                return Ok(None);
            }
        };
        let best = returns.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let acquisition = ExpectedImprovement { gp, line: self.hybrid.then_some(line), best };
        Ok(Some(Plan { bounds: inputs.bounds.to_vec(), acquisition: Box::new(acquisition) }))
    }
}

/// The hybrid's prior mean a + b·μ.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Line {
    /// a.
    pub intercept: f64,
    /// b.
    pub slope: f64,
}

impl Line {
    /// The zero mean of the plain GP.
    pub const ZERO: Self = Self { intercept: 0.0, slope: 0.0 };

    /// Least squares of `y` on `mu`; below [`MIN_LINE_OBSERVATIONS`] or with a constant μ, the
    /// constant mean(y).
    pub fn fit(mu: &[f32], y: &[f64]) -> Self {
        let n = y.len() as f64;
        let mean_y = y.iter().sum::<f64>() / n;
        let mean_mu = mu.iter().map(|&m| f64::from(m)).sum::<f64>() / n;
        let sxx: f64 = mu.iter().map(|&m| (f64::from(m) - mean_mu).powi(2)).sum();
        if y.len() < MIN_LINE_OBSERVATIONS || sxx <= 0.0 || !sxx.is_finite() {
            return Self { intercept: mean_y, slope: 0.0 };
        }
        let sxy: f64 = mu.iter().zip(y).map(|(&m, &v)| (f64::from(m) - mean_mu) * (v - mean_y)).sum();
        let slope = sxy / sxx;
        Self { intercept: mean_y - slope * mean_mu, slope }
    }

    /// a + b·μ.
    pub fn at(&self, mu: f32) -> f64 {
        self.intercept + self.slope * f64::from(mu)
    }
}

/// A GP over designs scaled to the unit box.
pub struct Gp {
    model: GaussianProcess<f64, ConstantMean, Matern52Corr>,
    bounds: Vec<(f32, f32)>,
}

impl Gp {
    /// Fits the GP to `designs` (rows) and their values `y`, with length-scales (one per
    /// dimension, of the unit-scaled design) by marginal likelihood. Its noise is egobox's
    /// nugget (100 machine epsilons): it interpolates its data.
    pub fn fit(designs: &Matrix, y: &[f64], bounds: &[(f32, f32)]) -> Result<Self, String> {
        if y.len() < MIN_OBSERVATIONS || y.iter().any(|v| !v.is_finite()) {
            return Err(format!("{} finite values, at least {MIN_OBSERVATIONS} needed", y.iter().filter(|v| v.is_finite()).count()));
        }
        let x = unit_scaled(designs, bounds);
        let params = GaussianProcess::<f64, ConstantMean, Matern52Corr>::params(ConstantMean::default(), Matern52Corr::default())
            .n_start(LIKELIHOOD_STARTS);
        let model = params.fit(&Dataset::new(x, Array1::from(y.to_vec()))).map_err(|e| e.to_string())?;
        Ok(Self { model, bounds: bounds.to_vec() })
    }

    /// The posterior mean and standard deviation at each row of `designs`.
    pub fn predict(&self, designs: &Matrix) -> (Vec<f64>, Vec<f64>) {
        let x = unit_scaled(designs, &self.bounds);
        let (mean, var) = self.model.predict_valvar(&x).expect("a fitted GP predicts at designs of its dimension");
        (mean.to_vec(), var.iter().map(|v| v.max(0.0).sqrt()).collect())
    }

    /// The fitted length-scale parameters θ (egobox's: a larger θ is a shorter length-scale).
    pub fn theta(&self) -> Vec<f64> {
        self.model.theta().to_vec()
    }
}

/// Each design row mapped to the unit box of `bounds`.
fn unit_scaled(designs: &Matrix, bounds: &[(f32, f32)]) -> Array2<f64> {
    Array2::from_shape_fn((designs.rows, designs.cols), |(r, c)| {
        let (lo, hi) = bounds[c];
        f64::from((designs.row(r)[c] - lo) / (hi - lo))
    })
}

/// Expected improvement of a normal posterior (mean `m`, standard deviation `s`) over `best`:
/// (m − best)·Φ(z) + s·φ(z), z = (m − best)/s; max(m − best, 0) where s = 0.
pub fn expected_improvement(m: f64, s: f64, best: f64) -> f64 {
    let gain = m - best;
    if s <= 0.0 {
        return gain.max(0.0);
    }
    let z = gain / s;
    let cdf = 0.5 * libm::erfc(-z / std::f64::consts::SQRT_2);
    let pdf = (-0.5 * z * z).exp() / (2.0 * std::f64::consts::PI).sqrt();
    (gain * cdf + s * pdf).max(0.0)
}

/// EI of the GP (on the hybrid's line, where it has one) over the best return so far.
struct ExpectedImprovement {
    gp: Gp,
    line: Option<Line>,
    best: f64,
}

impl Acquisition for ExpectedImprovement {
    fn reads_source(&self) -> bool {
        self.line.is_some()
    }

    fn scores(&self, candidates: &Matrix, mu: &[f32], _sigma: &[f32], out: &mut Vec<f32>) {
        let (mean, sd) = self.gp.predict(candidates);
        let prior = |c: usize| self.line.map_or(0.0, |line| line.at(mu[c]));
        out.extend((0..candidates.rows).map(|c| expected_improvement(prior(c) + mean[c], sd[c], self.best) as f32));
    }
}
