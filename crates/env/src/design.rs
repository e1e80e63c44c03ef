//! Design spaces: the names and bounds of the limb scale factors ξ.

use crate::EnvError;
use rand::Rng;
use serde::{Deserialize, Serialize};

/// Box-bounded space of design vectors ξ: one scale factor per limb.
///
/// Built with [`DesignSpace::new`], which checks that the bounds and the default are consistent.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DesignSpace {
    /// Limb names, in the order of ξ.
    names: Vec<String>,
    /// Lower bound per limb.
    lower: Vec<f32>,
    /// Upper bound per limb.
    upper: Vec<f32>,
    /// Default design (the unscaled body).
    default: Vec<f32>,
}

impl DesignSpace {
    /// A space with per-limb bounds. Errors name the limb whose bounds or default are wrong.
    pub fn new(names: &[&str], lower: &[f32], upper: &[f32], default: &[f32]) -> Result<Self, EnvError> {
        let n = names.len();
        for (field, len) in [("lower", lower.len()), ("upper", upper.len()), ("default", default.len())] {
            if len != n {
                return Err(EnvError::InvalidSpace {
                    field: field.into(),
                    reason: format!("has {len} values, expected one per limb ({n})"),
                });
            }
        }
        for i in 0..n {
            if !(lower[i].is_finite() && upper[i].is_finite() && lower[i] < upper[i]) {
                return Err(EnvError::InvalidSpace {
                    field: format!("bounds of `{}`", names[i]),
                    reason: format!("need finite lower < upper, got [{}, {}]", lower[i], upper[i]),
                });
            }
        }
        let space = Self {
            names: names.iter().map(|s| s.to_string()).collect(),
            lower: lower.to_vec(),
            upper: upper.to_vec(),
            default: default.to_vec(),
        };
        space.check(default)?;
        Ok(space)
    }

    /// A space with the same bounds on every limb.
    pub fn uniform(names: &[&str], lower: f32, upper: f32, default: f32) -> Result<Self, EnvError> {
        let n = names.len();
        Self::new(names, &vec![lower; n], &vec![upper; n], &vec![default; n])
    }

    /// Number of design values.
    pub fn dim(&self) -> usize {
        self.names.len()
    }

    /// Limb names, in the order of ξ.
    pub fn names(&self) -> &[String] {
        &self.names
    }

    /// Lower bounds.
    pub fn lower(&self) -> &[f32] {
        &self.lower
    }

    /// Upper bounds.
    pub fn upper(&self) -> &[f32] {
        &self.upper
    }

    /// The default design.
    pub fn default_design(&self) -> &[f32] {
        &self.default
    }

    /// Checks length and bounds (inclusive); NaN is out of bounds.
    pub fn check(&self, xi: &[f32]) -> Result<(), EnvError> {
        if xi.len() != self.dim() {
            return Err(EnvError::DesignLength { expected: self.dim(), got: xi.len(), names: self.names.join(",") });
        }
        for (i, &value) in xi.iter().enumerate() {
            // Written so that NaN fails too.
            if !(value >= self.lower[i] && value <= self.upper[i]) {
                return Err(EnvError::DesignOutOfBounds { limb: self.names[i].clone(), value, lower: self.lower[i], upper: self.upper[i] });
            }
        }
        Ok(())
    }

    /// Parses a comma-separated design such as `"1,1.2,0.9,1,1,1"` and checks it.
    pub fn parse(&self, text: &str) -> Result<Vec<f32>, EnvError> {
        let xi = text
            .split(',')
            .enumerate()
            .map(|(index, part)| {
                part.trim().parse::<f32>().map_err(|_| EnvError::DesignParse {
                    index,
                    limb: self.names.get(index).cloned().unwrap_or_else(|| "(extra)".into()),
                    text: part.to_string(),
                })
            })
            .collect::<Result<Vec<f32>, _>>()?;
        self.check(&xi)?;
        Ok(xi)
    }

    /// Clips each value into its bounds (for optimisers that step outside).
    pub fn clip(&self, xi: &mut [f32]) {
        for ((x, &lo), &hi) in xi.iter_mut().zip(&self.lower).zip(&self.upper) {
            *x = x.clamp(lo, hi);
        }
    }

    /// A design drawn uniformly in the bounds (the baseline's exploration).
    pub fn sample<R: Rng + ?Sized>(&self, rng: &mut R) -> Vec<f32> {
        self.lower.iter().zip(&self.upper).map(|(&lo, &hi)| rng.random_range(lo..=hi)).collect()
    }

    /// Up to `k` distinct corners of the box, each with its mask (bit i set = value i at its
    /// upper bound): all 2^dim of them in mask order where there are at most `k`, else `k`
    /// masks drawn by `rng` (rand's `index::sample`, Floyd's or rejection sampling: the
    /// corners are never enumerated, which a body with 30 design values could not afford). From 64 values on a mask no longer fits, and
    /// the `k` corners are drawn bit by bit, without a mask (distinct all but surely).
    pub fn corner_sample<R: Rng + ?Sized>(&self, k: usize, rng: &mut R) -> Vec<(Option<usize>, Vec<f32>)> {
        let at_mask = |mask: usize| self.corner_where(|i| mask >> i & 1 == 1);
        match u32::try_from(self.dim()).ok().and_then(|d| 1usize.checked_shl(d)) {
            Some(n) if n <= k => (0..n).map(|mask| (Some(mask), at_mask(mask))).collect(),
            Some(n) => rand::seq::index::sample(rng, n, k).into_iter().map(|mask| (Some(mask), at_mask(mask))).collect(),
            None => (0..k).map(|_| (None, self.corner_where(|_| rng.random::<bool>()))).collect(),
        }
    }

    /// The corner with value i at its upper bound where `upper(i)`, else at its lower.
    fn corner_where(&self, mut upper: impl FnMut(usize) -> bool) -> Vec<f32> {
        (0..self.dim()).map(|i| if upper(i) { self.upper[i] } else { self.lower[i] }).collect()
    }
}
