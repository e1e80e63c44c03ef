//! Adam, exactly as `torch.optim.Adam` (single-tensor CPU path, no weight decay, no amsgrad).

use serde::{Deserialize, Serialize};

use crate::error::NnError;
use crate::io::{NamedTensor, TensorMap};
use crate::mlp::{Grads, Linear, Mlp, join_key, linear_tensors, load_linears, lookup};

/// Step counts are stored as two exact f32 words: `hi * 2^24 + lo`.
const STEP_WORD: u64 = 1 << 24;

/// Adam as `torch.optim.Adam`: bias-corrected moments, `eps` added after `sqrt(v_hat)`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Adam {
    /// Learning rate.
    pub lr: f32,
    /// Decay of the first moment (torch default 0.9).
    pub beta1: f32,
    /// Decay of the second moment (torch default 0.999).
    pub beta2: f32,
    /// Added to `sqrt(v_hat)` (torch default 1e-8).
    pub eps: f32,
    /// First moments (torch `exp_avg`), shaped like the net.
    exp_avg: Vec<Linear>,
    /// Second moments (torch `exp_avg_sq`), shaped like the net.
    exp_avg_sq: Vec<Linear>,
    /// Steps taken since the last reset, as the two exact f32 words `[hi, lo]` that the
    /// checkpoint stores (`step = hi · 2^24 + lo`), so `named_tensors` can borrow them.
    step: [f32; 2],
}

impl Adam {
    /// Adam for `net` with torch's defaults and learning rate `lr`.
    pub fn new(net: &Mlp, lr: f32) -> Self {
        let zeros: Vec<Linear> = net
            .layers
            .iter()
            .map(|l| Linear::zeros(l.input_dim(), l.output_dim()))
            .collect();
        Self {
            lr,
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-8,
            exp_avg: zeros.clone(),
            exp_avg_sq: zeros,
            step: [0.0; 2],
        }
    }

    /// Steps taken since creation or the last [`Adam::reset`].
    pub fn step_count(&self) -> u64 {
        // Saturating casts: a hand-edited serde checkpoint cannot make this panic.
        self.step[0] as u64 * STEP_WORD + self.step[1] as u64
    }

    /// One update of `net` from `grads`, in torch's order of operations:
    /// `m = lerp(m, g, 1-b1)`, `v = b2 v + (1-b2) g²`, `p -= lr/(1-b1^t) · m / (sqrt(v)/sqrt(1-b2^t) + eps)`,
    /// with the bias corrections computed in f64 as Python does.
    ///
    /// # Panics
    /// When `net` or `grads` are shaped unlike the net this optimiser was made for.
    pub fn step(&mut self, net: &mut Mlp, grads: &Grads) {
        assert_eq!(
            net.layers.len(),
            self.exp_avg.len(),
            "Adam: net differs from the optimiser's"
        );
        let t = self.step_count() + 1;
        self.step = step_words(t);
        let t = t as f64;
        let bias1 = 1.0 - f64::from(self.beta1).powf(t);
        let bias2_sqrt = (1.0 - f64::from(self.beta2).powf(t)).sqrt();
        let step_size = (f64::from(self.lr) / bias1) as f32;
        let bias2_sqrt = bias2_sqrt as f32;
        let (w1, b2, w2) = (
            (1.0 - f64::from(self.beta1)) as f32,
            self.beta2,
            (1.0 - f64::from(self.beta2)) as f32,
        );
        let eps = self.eps;
        let params = net.layers.iter_mut().flat_map(Linear::params_mut);
        let m = self.exp_avg.iter_mut().flat_map(Linear::params_mut);
        let v = self.exp_avg_sq.iter_mut().flat_map(Linear::params_mut);
        for (((p, g), m), v) in params.zip(grads.values()).zip(m).zip(v) {
            assert_eq!(p.len(), g.len(), "Adam: grads differ from the net's shape");
            assert_eq!(p.len(), m.len(), "Adam: net differs from the optimiser's");
            for (((p, &g), m), v) in p.iter_mut().zip(g).zip(m.iter_mut()).zip(v.iter_mut()) {
                *m += w1 * (g - *m);
                *v = *v * b2 + w2 * g * g;
                // torch's addcdiv computes `p + (value * m) / denom`, in that order.
                *p += (-step_size * *m) / (v.sqrt() / bias2_sqrt + eps);
            }
        }
    }

    /// Zeroes the moments and the step count (a fresh optimiser for a new design).
    pub fn reset(&mut self) {
        self.step = [0.0; 2];
        let moments = self.exp_avg.iter_mut().chain(self.exp_avg_sq.iter_mut());
        moments
            .flat_map(Linear::params_mut)
            .for_each(|v| v.fill(0.0));
    }

    /// The moments and step count for checkpoints: `"{prefix}.exp_avg.fc0.weight"`, ...,
    /// `"{prefix}.exp_avg_sq.last_fc.bias"`, and `"{prefix}.step"`, shape `[2]`, holding the
    /// step count exactly as `[hi, lo]` with `step = hi · 2^24 + lo`.
    /// The hyper-parameters are not included: they come from the config.
    pub fn named_tensors(&self, prefix: &str) -> Vec<NamedTensor<'_>> {
        let mut tensors = linear_tensors(&self.exp_avg, &join_key(prefix, "exp_avg"));
        tensors.extend(linear_tensors(
            &self.exp_avg_sq,
            &join_key(prefix, "exp_avg_sq"),
        ));
        tensors.push(NamedTensor {
            name: join_key(prefix, "step"),
            shape: vec![2],
            data: &self.step,
        });
        tensors
    }

    /// Loads what [`Adam::named_tensors`] wrote; all shapes are checked first, so on error the
    /// optimiser is unchanged.
    pub fn load_named(&mut self, prefix: &str, tensors: &TensorMap) -> Result<(), NnError> {
        let step_name = join_key(prefix, "step");
        let words = lookup(tensors, &step_name, &[2])?;
        let step = step_from_words(words).ok_or_else(|| NnError::Invalid {
            field: "adam.step",
            value: format!("{words:?}"),
            allowed: "two non-negative integers below 2^24",
        })?;
        let mut exp_avg = self.exp_avg.clone();
        let mut exp_avg_sq = self.exp_avg_sq.clone();
        load_linears(&mut exp_avg, &join_key(prefix, "exp_avg"), tensors)?;
        load_linears(&mut exp_avg_sq, &join_key(prefix, "exp_avg_sq"), tensors)?;
        (self.exp_avg, self.exp_avg_sq, self.step) = (exp_avg, exp_avg_sq, step_words(step));
        Ok(())
    }
}

/// `step` as two f32 words that hold it exactly (f32 is exact for integers below 2^24).
fn step_words(step: u64) -> [f32; 2] {
    [(step / STEP_WORD) as f32, (step % STEP_WORD) as f32]
}

/// Inverse of [`step_words`]; `None` for words that are not small non-negative integers.
fn step_from_words(words: &[f32]) -> Option<u64> {
    let word = |w: f32| (w >= 0.0 && w < STEP_WORD as f32 && w.fract() == 0.0).then_some(w as u64);
    Some(word(words[0])? * STEP_WORD + word(words[1])?)
}
