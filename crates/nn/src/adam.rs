//! Adam, exactly as `torch.optim.Adam` (single-tensor CPU path, no weight decay, no amsgrad).

use serde::{Deserialize, Serialize};

use crate::error::NnError;
use crate::io::{NamedTensor, TensorMap, join_key, lookup};
use crate::mlp::{Grads, Linear, Mlp, linear_tensors, load_linears};
use coadapt_params::Invalid;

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
        let zeros: Vec<Linear> = net.layers().iter().map(|l| Linear::zeros(l.input_dim(), l.output_dim())).collect();
        Self { lr, beta1: 0.9, beta2: 0.999, eps: 1e-8, exp_avg: zeros.clone(), exp_avg_sq: zeros, step: [0.0; 2] }
    }

    /// Steps taken since creation or the last [`Adam::reset`].
    pub fn step_count(&self) -> u64 {
        stored_steps(self.step)
    }

    /// One update of `net` from `grads`, in torch's order of operations:
    /// `m = lerp(m, g, 1-b1)`, `v = b2 v + (1-b2) g²`, `p -= lr/(1-b1^t) · m / (sqrt(v)/sqrt(1-b2^t) + eps)`,
    /// with the bias corrections computed in f64 as Python does.
    ///
    /// # Panics
    /// When `net` or `grads` are shaped unlike the net this optimiser was made for.
    pub fn step(&mut self, net: &mut Mlp, grads: &Grads) {
        assert_eq!(net.layers().len(), self.exp_avg.len(), "Adam: net differs from the optimiser's");
        let t = self.step_count() + 1;
        self.step = step_words(t);
        let rule = StepRule::new(self.lr, self.beta1, self.beta2, self.eps, t);
        let params = net.layers_mut().iter_mut().flat_map(Linear::params_mut);
        let m = self.exp_avg.iter_mut().flat_map(Linear::params_mut);
        let v = self.exp_avg_sq.iter_mut().flat_map(Linear::params_mut);
        for (((p, g), m), v) in params.zip(grads.values()).zip(m).zip(v) {
            assert_eq!(p.len(), g.len(), "Adam: grads differ from the net's shape");
            assert_eq!(p.len(), m.len(), "Adam: net differs from the optimiser's");
            rule.apply(p, g, m, v);
        }
    }

    /// Zeroes the moments and the step count (a fresh optimiser for a new design).
    pub fn reset(&mut self) {
        self.step = [0.0; 2];
        let moments = self.exp_avg.iter_mut().chain(self.exp_avg_sq.iter_mut());
        moments.flat_map(Linear::params_mut).for_each(|v| v.fill(0.0));
    }

    /// The moments and step count for checkpoints: `"{prefix}.exp_avg.fc0.weight"`, ...,
    /// `"{prefix}.exp_avg_sq.last_fc.bias"`, and `"{prefix}.step"`, shape `[2]`, holding the
    /// step count exactly as `[hi, lo]` with `step = hi · 2^24 + lo`.
    /// The hyper-parameters are not included: they come from the config.
    pub fn named_tensors(&self, prefix: &str) -> Vec<NamedTensor<'_>> {
        let mut tensors = linear_tensors(&self.exp_avg, &join_key(prefix, "exp_avg"));
        tensors.extend(linear_tensors(&self.exp_avg_sq, &join_key(prefix, "exp_avg_sq")));
        tensors.push(NamedTensor { name: join_key(prefix, "step"), shape: vec![2], data: &self.step });
        tensors
    }

    /// Loads what [`Adam::named_tensors`] wrote; all shapes are checked first, so on error the
    /// optimiser is unchanged.
    pub fn load_named(&mut self, prefix: &str, tensors: &TensorMap) -> Result<(), NnError> {
        let step = load_step(prefix, tensors)?;
        let mut exp_avg = self.exp_avg.clone();
        let mut exp_avg_sq = self.exp_avg_sq.clone();
        load_linears(&mut exp_avg, &join_key(prefix, "exp_avg"), tensors)?;
        load_linears(&mut exp_avg_sq, &join_key(prefix, "exp_avg_sq"), tensors)?;
        (self.exp_avg, self.exp_avg_sq, self.step) = (exp_avg, exp_avg_sq, step_words(step));
        Ok(())
    }
}

/// Adam for one flat vector of parameters (concrete dropout's logits), with [`Adam`]'s update.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FlatAdam {
    /// Learning rate.
    pub lr: f32,
    /// Decay of the first moment (torch default 0.9).
    pub beta1: f32,
    /// Decay of the second moment (torch default 0.999).
    pub beta2: f32,
    /// Added to `sqrt(v_hat)` (torch default 1e-8).
    pub eps: f32,
    exp_avg: Vec<f32>,
    exp_avg_sq: Vec<f32>,
    /// Steps taken, as [`Adam`] stores them.
    step: [f32; 2],
}

impl FlatAdam {
    /// Adam for `len` parameters with torch's defaults and learning rate `lr`.
    pub fn new(len: usize, lr: f32) -> Self {
        Self { lr, beta1: 0.9, beta2: 0.999, eps: 1e-8, exp_avg: vec![0.0; len], exp_avg_sq: vec![0.0; len], step: [0.0; 2] }
    }

    /// Steps taken since creation.
    pub fn step_count(&self) -> u64 {
        stored_steps(self.step)
    }

    /// One update of `params` from `grads`, exactly as [`Adam::step`] updates a tensor.
    ///
    /// # Panics
    /// When `params` or `grads` have another length than this optimiser's.
    pub fn step(&mut self, params: &mut [f32], grads: &[f32]) {
        assert_eq!(params.len(), self.exp_avg.len(), "FlatAdam: params differ from the optimiser's");
        assert_eq!(grads.len(), params.len(), "FlatAdam: one gradient per parameter");
        let t = self.step_count() + 1;
        self.step = step_words(t);
        StepRule::new(self.lr, self.beta1, self.beta2, self.eps, t).apply(params, grads, &mut self.exp_avg, &mut self.exp_avg_sq);
    }

    /// The moments and step count for checkpoints: `"{prefix}.exp_avg"`, `"{prefix}.exp_avg_sq"`
    /// (shape `[len]`) and `"{prefix}.step"` (as [`Adam::named_tensors`]).
    pub fn named_tensors(&self, prefix: &str) -> Vec<NamedTensor<'_>> {
        let named = [("exp_avg", &self.exp_avg[..]), ("exp_avg_sq", &self.exp_avg_sq), ("step", &self.step)];
        named.into_iter().map(|(name, data)| NamedTensor { name: join_key(prefix, name), shape: vec![data.len()], data }).collect()
    }

    /// Loads what [`FlatAdam::named_tensors`] wrote; on error the optimiser is unchanged.
    pub fn load_named(&mut self, prefix: &str, tensors: &TensorMap) -> Result<(), NnError> {
        let step = load_step(prefix, tensors)?;
        let shape = [self.exp_avg.len()];
        let m = lookup(tensors, &join_key(prefix, "exp_avg"), &shape)?;
        let v = lookup(tensors, &join_key(prefix, "exp_avg_sq"), &shape)?;
        self.exp_avg.copy_from_slice(m);
        self.exp_avg_sq.copy_from_slice(v);
        self.step = step_words(step);
        Ok(())
    }
}

/// The constants of Adam step `t` and the update of one tensor with them, in torch's order of
/// operations (shared by [`Adam`] and [`FlatAdam`]).
struct StepRule {
    step_size: f32,
    bias2_sqrt: f32,
    w1: f32,
    b2: f32,
    w2: f32,
    eps: f32,
}

impl StepRule {
    /// The bias corrections are computed in f64, as Python does.
    fn new(lr: f32, beta1: f32, beta2: f32, eps: f32, t: u64) -> Self {
        let t = t as f64;
        let bias1 = 1.0 - f64::from(beta1).powf(t);
        let bias2_sqrt = (1.0 - f64::from(beta2).powf(t)).sqrt();
        Self {
            step_size: (f64::from(lr) / bias1) as f32,
            bias2_sqrt: bias2_sqrt as f32,
            w1: (1.0 - f64::from(beta1)) as f32,
            b2: beta2,
            w2: (1.0 - f64::from(beta2)) as f32,
            eps,
        }
    }

    /// `m = lerp(m, g, 1-b1)`, `v = b2 v + (1-b2) g²`, `p -= step_size · m / (sqrt(v)/bias2_sqrt + eps)`.
    #[inline]
    fn apply(&self, p: &mut [f32], g: &[f32], m: &mut [f32], v: &mut [f32]) {
        let Self { step_size, bias2_sqrt, w1, b2, w2, eps } = *self;
        for (((p, &g), m), v) in p.iter_mut().zip(g).zip(m.iter_mut()).zip(v.iter_mut()) {
            *m += w1 * (g - *m);
            *v = *v * b2 + w2 * g * g;
            // torch's addcdiv computes `p + (value * m) / denom`, in that order.
            *p += (-step_size * *m) / (v.sqrt() / bias2_sqrt + eps);
        }
    }
}

/// The step count stored under `"{prefix}.step"`.
fn load_step(prefix: &str, tensors: &TensorMap) -> Result<u64, NnError> {
    let words = lookup(tensors, &join_key(prefix, "step"), &[2])?;
    step_from_words(words).ok_or_else(|| Invalid::new("adam.step", format!("{words:?}"), "two non-negative integers below 2^24").into())
}

/// The step count held in two words; saturating casts, so a hand-edited serde checkpoint cannot
/// make this panic.
fn stored_steps(words: [f32; 2]) -> u64 {
    words[0] as u64 * STEP_WORD + words[1] as u64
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
