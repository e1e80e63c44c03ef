//! Monte-Carlo dropout with one mask per pass (group of rows).

use rand::Rng;
use serde::{Deserialize, Serialize};

use crate::error::NnError;
use crate::matrix::Matrix;
use crate::mlp::Mlp;

/// Monte-Carlo dropout (inverted: kept units are scaled by `1/(1-p)`, so test mode = no mask).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct DropoutSpec {
    /// Probability of dropping a hidden unit, in `[0, 1)`.
    pub p: f32,
    /// Whether the last hidden layer gets dropout too (`false`: only the earlier ones).
    pub last_hidden: bool,
}

impl DropoutSpec {
    /// Checks that `p` is in `[0, 1)`.
    pub fn check(&self) -> Result<(), NnError> {
        if (0.0..1.0).contains(&self.p) {
            Ok(())
        } else {
            Err(NnError::Invalid {
                field: "dropout.p",
                value: self.p.to_string(),
                allowed: "[0, 1)",
            })
        }
    }
}

/// One mask per hidden layer, shape `[groups, units]`, values 0 (dropped) or `1/(1-p)` (kept).
///
/// Rows of the input batch are split into `groups` equal contiguous blocks; block `g` uses mask
/// row `g`. `groups = batch` gives per-sample masks (training); `groups = 1` one mask shared by
/// the whole batch (one posterior sample); `groups = T` gives T passes in one batch.
#[derive(Clone, Debug)]
pub struct DropoutMasks {
    groups: usize,
    scale: f32,
    /// `None` for a layer without dropout.
    layers: Vec<Option<Matrix>>,
}

impl DropoutMasks {
    /// Draws masks for the hidden layers of `net`.
    ///
    /// Each unit is dropped with probability `p`, quantised to 1/65536 (16-bit draws from a
    /// fast generator seeded by one `u64` of `rng` per masked layer, which keeps sampling cheap
    /// next to the matmuls). With `p = 0` every mask is exactly 1 and `rng` is not used.
    ///
    /// # Panics
    /// If `spec.check()` fails or `groups == 0` (validate configs on load).
    pub fn sample(spec: &DropoutSpec, net: &Mlp, groups: usize, rng: &mut impl Rng) -> Self {
        let mut masks = Self {
            groups: 0,
            scale: 1.0,
            layers: Vec::new(),
        };
        masks.resample(spec, net, groups, rng);
        masks
    }

    /// Redraws the masks in place, reusing the allocations (same draws as [`DropoutMasks::sample`]).
    ///
    /// # Panics
    /// As [`DropoutMasks::sample`].
    pub fn resample(&mut self, spec: &DropoutSpec, net: &Mlp, groups: usize, rng: &mut impl Rng) {
        if let Err(e) = spec.check() {
            panic!("DropoutMasks: {e}");
        }
        assert!(groups > 0, "DropoutMasks: groups must be >= 1");
        let hidden = &net.layers[..net.layers.len() - 1];
        self.groups = groups;
        self.scale = 1.0 / (1.0 - spec.p);
        self.layers.resize_with(hidden.len(), || None);
        for (l, (slot, layer)) in self.layers.iter_mut().zip(hidden).enumerate() {
            if l + 1 == hidden.len() && !spec.last_hidden {
                *slot = None;
                continue;
            }
            let mask = slot.get_or_insert_with(Matrix::default);
            mask.resize(groups, layer.output_dim());
            fill_mask(&mut mask.data, spec.p, self.scale, rng);
        }
    }

    /// Number of row groups (passes) the masks cover.
    pub fn groups(&self) -> usize {
        self.groups
    }

    /// The value of a kept unit, `1/(1-p)`.
    pub fn scale(&self) -> f32 {
        self.scale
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
        if (word >> (16 * i)) & 0xffff >= threshold {
            scale
        } else {
            0.0
        }
    };
    let (quads, rest) = mask.as_chunks_mut::<4>();
    for quad in quads {
        let word = bits.next_u64();
        *quad = [unit(word, 0), unit(word, 1), unit(word, 2), unit(word, 3)];
    }
    let word = bits.next_u64();
    rest.iter_mut()
        .enumerate()
        .for_each(|(i, v)| *v = unit(word, i));
}

/// wyrand (Wang Yi's 64-bit generator): passes BigCrush and PractRand, one multiply per word.
struct WyRand(u64);

impl WyRand {
    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0xa076_1d64_78bd_642f);
        let t = u128::from(self.0) * u128::from(self.0 ^ 0xe703_7ed1_a0b4_28db);
        (t >> 64) as u64 ^ t as u64
    }
}
