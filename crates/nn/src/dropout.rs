//! Monte-Carlo dropout with one mask per pass (group of rows).

use rand::Rng;
use serde::{Deserialize, Serialize};

use crate::matrix::Matrix;
use crate::mlp::Mlp;
use coadapt_params::{Check, Invalid, require};

/// Monte-Carlo dropout (inverted: kept units are scaled by `1/(1-p)`, so test mode = no mask).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct DropoutSpec {
    /// Probability of dropping a hidden unit, in `[0, 1)`.
    pub p: f32,
    /// Whether the last hidden layer gets dropout too (`false`: only the earlier ones).
    pub last_hidden: bool,
}

impl Check for DropoutSpec {
    /// Checks that `p` is in `[0, 1)`.
    fn validate(&self) -> Result<(), Invalid> {
        require((0.0..1.0).contains(&self.p), "dropout.p", self.p, "in [0, 1)")
    }
}

/// The dropout probability of each hidden layer: one `p` for all of them ([`DropoutSpec`]), or
/// one per layer (the rates concrete dropout learns, [`crate::ConcreteDropout`]).
#[derive(Clone, Debug, PartialEq)]
pub enum DropoutRates {
    /// `spec.p` on every hidden layer (the last one only with `spec.last_hidden`).
    Uniform(DropoutSpec),
    /// `rates[l]` on hidden layer `l`; `None` = no dropout there. One entry per hidden layer.
    PerLayer(Vec<Option<f32>>),
}

impl From<DropoutSpec> for DropoutRates {
    fn from(spec: DropoutSpec) -> Self {
        Self::Uniform(spec)
    }
}

impl DropoutRates {
    /// The dropout probability of hidden layer `l` of `n_hidden` (`None`: no dropout).
    pub fn layer(&self, l: usize, n_hidden: usize) -> Option<f32> {
        match self {
            Self::Uniform(spec) => (l + 1 < n_hidden || spec.last_hidden).then_some(spec.p),
            Self::PerLayer(rates) => rates.get(l).copied().flatten(),
        }
    }

    /// Whether these rates are for a net with `net`'s number of hidden layers.
    pub fn fits(&self, net: &Mlp) -> bool {
        match self {
            Self::Uniform(_) => true,
            Self::PerLayer(rates) => rates.len() + 1 == net.layers().len(),
        }
    }

    /// The first probability outside `[0, 1)`, if any.
    pub fn invalid(&self) -> Option<f32> {
        let valid = |p: &f32| (0.0..1.0).contains(p);
        match self {
            Self::Uniform(spec) => Some(spec.p).filter(|p| !valid(p)),
            Self::PerLayer(rates) => rates.iter().flatten().copied().find(|p| !valid(p)),
        }
    }
}

/// One mask per hidden layer, shape `[groups, units]`, values 0 (dropped) or `1/(1-p)` (kept),
/// or, for concrete dropout's training passes, relaxed values in between
/// ([`crate::RelaxedMasks`]).
///
/// Rows of the input batch are split into `groups` equal contiguous blocks; block `g` uses mask
/// row `g`. `groups = batch` gives per-sample masks (training); `groups = 1` one mask shared by
/// the whole batch (one posterior sample); `groups = T` gives T passes in one batch.
#[derive(Clone, Debug, Default)]
pub struct DropoutMasks {
    pub(crate) groups: usize,
    /// `1/(1-p)` of each hidden layer (1 without dropout).
    pub(crate) scales: Vec<f32>,
    /// `None` for a layer without dropout.
    pub(crate) layers: Vec<Option<Matrix>>,
    /// Relaxed (continuous) masks: backprop needs each value, not one scale per layer.
    pub(crate) relaxed: bool,
}

impl DropoutMasks {
    /// Draws masks for the hidden layers of `net`.
    ///
    /// Each unit is dropped with probability `p`, quantised to 1/65536 (16-bit draws from a
    /// fast generator seeded by one `u64` of `rng` per masked layer, which keeps sampling cheap
    /// next to the matmuls). With `p = 0` every mask is exactly 1 and `rng` is not used.
    ///
    /// # Panics
    /// If `spec.validate()` fails or `groups == 0` (validate configs on load).
    pub fn sample(spec: &DropoutSpec, net: &Mlp, groups: usize, rng: &mut impl Rng) -> Self {
        Self::sample_rates(&DropoutRates::Uniform(*spec), net, groups, rng)
    }

    /// [`DropoutMasks::sample`] with a probability per hidden layer; for uniform rates the
    /// draws are exactly those of `sample`.
    ///
    /// # Panics
    /// If a rate is outside `[0, 1)`, the rates are for another net, or `groups == 0`.
    pub fn sample_rates(rates: &DropoutRates, net: &Mlp, groups: usize, rng: &mut impl Rng) -> Self {
        let mut masks = Self::default();
        masks.resample_rates(rates, net, groups, rng);
        masks
    }

    /// Redraws the masks in place, reusing the allocations (same draws as [`DropoutMasks::sample`]).
    ///
    /// # Panics
    /// As [`DropoutMasks::sample`].
    pub fn resample(&mut self, spec: &DropoutSpec, net: &Mlp, groups: usize, rng: &mut impl Rng) {
        self.resample_rates(&DropoutRates::Uniform(*spec), net, groups, rng);
    }

    /// Redraws the masks in place for a probability per hidden layer (same draws as
    /// [`DropoutMasks::sample_rates`]): one `u64` of `rng` per masked layer, first to last.
    ///
    /// # Panics
    /// As [`DropoutMasks::sample_rates`].
    pub fn resample_rates(&mut self, rates: &DropoutRates, net: &Mlp, groups: usize, rng: &mut impl Rng) {
        if let Some(p) = rates.invalid() {
            panic!("DropoutMasks: dropout p = {p} outside [0, 1)");
        }
        assert!(rates.fits(net), "DropoutMasks: rates are for another net");
        assert!(groups > 0, "DropoutMasks: groups must be >= 1");
        let hidden = &net.layers()[..net.layers().len() - 1];
        self.groups = groups;
        self.relaxed = false;
        self.scales.resize(hidden.len(), 1.0);
        self.layers.resize_with(hidden.len(), || None);
        let slots = self.layers.iter_mut().zip(self.scales.iter_mut());
        for (l, ((slot, scale), layer)) in slots.zip(hidden).enumerate() {
            let Some(p) = rates.layer(l, hidden.len()) else {
                (*slot, *scale) = (None, 1.0);
                continue;
            };
            *scale = 1.0 / (1.0 - p);
            let mask = slot.get_or_insert_with(Matrix::default);
            mask.resize(groups, layer.output_dim());
            fill_mask(&mut mask.data, p, *scale, rng);
        }
    }

    /// Number of row groups (passes) the masks cover.
    pub fn groups(&self) -> usize {
        self.groups
    }

    /// The value of a kept unit of hidden layer `l`, `1/(1-p)` (1 for a layer without dropout).
    pub fn layer_scale(&self, l: usize) -> f32 {
        self.scales[l]
    }

    /// Number of hidden layers the masks were drawn for.
    pub fn layer_count(&self) -> usize {
        self.layers.len()
    }

    /// The `[groups, units]` mask of hidden layer `l`, or `None` when that layer has no dropout.
    pub fn layer(&self, l: usize) -> Option<&Matrix> {
        self.layers.get(l)?.as_ref()
    }
}

/// Fills `mask` with 0 (probability `p`) or `scale`, from 16-bit draws.
///
/// The bits come from [`WyRand`] seeded by one draw of `rng`: masks stay a pure function of the
/// caller's seed, at a fraction of the cost of drawing every word from ChaCha (per-sample masks
/// of a 3×200 net at batch 256 need 150 k draws per update).
fn fill_mask(mask: &mut [f32], p: f32, scale: f32, rng: &mut impl Rng) {
    if p == 0.0 {
        mask.fill(1.0);
        return;
    }
    let threshold = (f64::from(p) * 65536.0).round() as u64;
    let mut bits = WyRand(rng.next_u64());
    let unit = |word: u64, i: usize| {
        if (word >> (16 * i)) & 0xffff >= threshold { scale } else { 0.0 }
    };
    let (quads, rest) = mask.as_chunks_mut::<4>();
    for quad in quads {
        let word = bits.next_u64();
        *quad = [unit(word, 0), unit(word, 1), unit(word, 2), unit(word, 3)];
    }
    let word = bits.next_u64();
    rest.iter_mut().enumerate().for_each(|(i, v)| *v = unit(word, i));
}

/// wyrand (Wang Yi's 64-bit generator): passes BigCrush and PractRand, one multiply per word.
pub(crate) struct WyRand(pub(crate) u64);

impl WyRand {
    pub(crate) fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0xa076_1d64_78bd_642f);
        let t = u128::from(self.0) * u128::from(self.0 ^ 0xe703_7ed1_a0b4_28db);
        (t >> 64) as u64 ^ t as u64
    }
}
