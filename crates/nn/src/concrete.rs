//! Concrete dropout (Gal, Hron & Kendall 2017): the dropout probability of each hidden layer is
//! learned with the net, through a continuous relaxation of the Bernoulli masks and the
//! regulariser of the variational objective.
//!
//! Conventions (the paper's reference code, placed on this MLP's dropout of hidden outputs):
//!
//! - Hidden layer `l` with dropout has a logit θ_l and rate p_l = σ(θ_l).
//! - A training pass multiplies unit j of row r of `h_l` by the relaxed mask
//!   `m = (1 − z) / (1 − p)`, `z = σ((log p − log(1 − p) + log u − log(1 − u)) / t)`, with one
//!   `u ~ U(0, 1)` per row and unit and the temperature `t`. `log p − log(1 − p)` is θ itself,
//!   so `z = σ((θ + L) / t)` with the logistic noise `L = log u − log(1 − u)`.
//! - The dropped units `h_l` are the input of the next layer, so dropout `l` is regularised with
//!   that layer's weights `W = net.layers()[l + 1].weight` and `K` = its input width (the width of
//!   `h_l`, what the reference calls `input_dim`):
//!   `R_l = wr · ‖W‖² / (1 − p_l) + dr · K · (p_l log p_l + (1 − p_l) log(1 − p_l))`.
//!   Biases are not regularised (the authors' Keras code regularises the kernel only). Layers
//!   without dropout (the input layer always) have no regulariser.
//! - Monte-Carlo inference (the design search) uses ordinary Bernoulli masks with the learned
//!   rates ([`ConcreteDropout::write_rates`]).
//!
//! Gradients, with `a = (θ + L) / t`, `z = σ(a)`, `m = (1 − z)(1 + e^θ)` (as `1/(1 − p) = 1 + e^θ`):
//! `dm/dθ = m · (p − z/t)`, so for `h = relu(x) · m`, `d loss/dθ = Σ dh ⊙ h ⊙ (p − z/t)`;
//! `dR/dW = 2 wr W / (1 − p)` and `dR/dθ = wr ‖W‖² e^θ + dr K θ p (1 − p)` (the entropy term's
//! derivative in p is `log p − log(1 − p) = θ`).

use rand::Rng;
use serde::{Deserialize, Serialize};

use crate::dropout::{DropoutMasks, DropoutRates, WyRand};
use crate::error::NnError;
use crate::io::{NamedTensor, TensorMap, join_key, lookup};
use crate::matrix::Matrix;
use crate::mlp::{Grads, Mlp, RelaxedPass, Tape};
use coadapt_params::{Check, Invalid, require};

/// Settings of concrete dropout.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ConcreteSpec {
    /// Temperature t of the relaxed masks, > 0 (reference: 0.1; lower is closer to Bernoulli
    /// masks, with noisier logit gradients).
    pub temperature: f32,
    /// wr, the weight term's factor, ≥ 0. The paper sets it to l²/(τN): prior length-scale l,
    /// model precision τ, N data points (reference default 1e-6).
    pub weight_regularizer: f32,
    /// dr, the entropy term's factor, ≥ 0. The paper sets it to 2/(τN) (reference default 1e-5).
    /// Larger pulls the rates toward 0.5.
    pub dropout_regularizer: f32,
}

impl Default for ConcreteSpec {
    /// The defaults of the reference implementation's `ConcreteDropout` layer.
    fn default() -> Self {
        Self { temperature: 0.1, weight_regularizer: 1e-6, dropout_regularizer: 1e-5 }
    }
}

impl Check for ConcreteSpec {
    /// Checks `temperature > 0` and both regularisers `>= 0`, all finite.
    fn validate(&self) -> Result<(), Invalid> {
        let t = self.temperature;
        require(t.is_finite() && t > 0.0, "concrete.temperature", t, "finite and > 0")?;
        let (w, d) = (self.weight_regularizer, self.dropout_regularizer);
        require(w.is_finite() && w >= 0.0, "concrete.weight_regularizer", w, "finite and >= 0")?;
        require(d.is_finite() && d >= 0.0, "concrete.dropout_regularizer", d, "finite and >= 0")
    }
}

/// The learnable dropout of a net's hidden layers: one logit per layer with dropout.
#[derive(Clone, Debug, PartialEq)]
pub struct ConcreteDropout {
    spec: ConcreteSpec,
    /// The hidden layers with dropout, ascending.
    layers: Vec<usize>,
    /// θ of each of `layers`.
    logits: Vec<f32>,
    /// Hidden layers of the net.
    n_hidden: usize,
}

/// Relaxed masks of one training pass, one row per batch row ([`ConcreteDropout::sample`]).
#[derive(Clone, Debug, Default)]
pub struct RelaxedMasks {
    /// The mask values, as the forward pass reads them.
    masks: DropoutMasks,
    /// Per hidden layer, `(dm/dθ) / m = p − z/t`.
    dlogs: Vec<Option<Matrix>>,
    /// Per hidden layer, the logistic noise `L`.
    noise: Vec<Option<Matrix>>,
}

impl RelaxedMasks {
    /// Empty masks; buffers grow on the first [`ConcreteDropout::sample`].
    pub fn new() -> Self {
        Self::default()
    }

    /// The mask values (`(1 − z)/(1 − p)` per row and unit).
    pub fn masks(&self) -> &DropoutMasks {
        &self.masks
    }

    /// The logistic noise `L = log u − log(1 − u)` of hidden layer `l`, `[rows, units]`
    /// (`None` without dropout): with the logit it determines the masks.
    pub fn noise(&self, l: usize) -> Option<&Matrix> {
        self.noise.get(l)?.as_ref()
    }
}

impl ConcreteDropout {
    /// Concrete dropout on the hidden layers of `net` (all of them, or all but the last without
    /// `last_hidden`), every rate starting at `init_p`.
    pub fn new(spec: ConcreteSpec, net: &Mlp, init_p: f32, last_hidden: bool) -> Result<Self, NnError> {
        spec.validate()?;
        require(init_p > 0.0 && init_p < 1.0, "concrete.init_p", init_p, "in (0, 1)")?;
        let n_hidden = net.layers().len() - 1;
        let layers: Vec<usize> = (0..n_hidden).filter(|&l| l + 1 < n_hidden || last_hidden).collect();
        let p = f64::from(init_p);
        let logit = (p.ln() - (1.0 - p).ln()) as f32;
        Ok(Self { spec, logits: vec![logit; layers.len()], layers, n_hidden })
    }

    /// The settings.
    pub fn spec(&self) -> &ConcreteSpec {
        &self.spec
    }

    /// The hidden layers with dropout, ascending (`logits()[i]` belongs to `layers()[i]`).
    pub fn layers(&self) -> &[usize] {
        &self.layers
    }

    /// θ of each layer with dropout.
    pub fn logits(&self) -> &[f32] {
        &self.logits
    }

    /// θ of each layer with dropout, for the optimiser.
    pub fn logits_mut(&mut self) -> &mut [f32] {
        &mut self.logits
    }

    /// `(hidden layer, p = σ(θ))` of each layer with dropout.
    pub fn rates(&self) -> Vec<(usize, f32)> {
        let rates = self.logits.iter().map(|&t| sigmoid(f64::from(t)) as f32);
        self.layers.iter().copied().zip(rates).collect()
    }

    /// Writes the learned rates into `out` as [`DropoutRates::PerLayer`], for Bernoulli masks
    /// (reusing `out`'s allocation).
    pub fn write_rates(&self, out: &mut DropoutRates) {
        if !matches!(out, DropoutRates::PerLayer(_)) {
            *out = DropoutRates::PerLayer(Vec::new());
        }
        let DropoutRates::PerLayer(rates) = out else { unreachable!("just set") };
        rates.clear();
        rates.resize(self.n_hidden, None);
        for (&l, &t) in self.layers.iter().zip(&self.logits) {
            rates[l] = Some(sigmoid(f64::from(t)) as f32);
        }
    }

    /// Draws relaxed masks for a batch of `rows` rows: one `u64` of `rng` per layer with
    /// dropout seeds that layer's noise (as [`DropoutMasks::sample`] does).
    ///
    /// # Panics
    /// If `rows == 0` or `net` has another number of hidden layers than the one this was made
    /// for.
    pub fn sample(&self, net: &Mlp, rows: usize, rng: &mut impl Rng, out: &mut RelaxedMasks) {
        assert!(rows > 0, "ConcreteDropout: masks for at least one row");
        assert_eq!(net.layers().len(), self.n_hidden + 1, "ConcreteDropout: net differs from the one it was made for");
        let masks = &mut out.masks;
        masks.groups = rows;
        masks.relaxed = true;
        masks.scales.clear();
        masks.scales.resize(self.n_hidden, 1.0);
        for v in [&mut masks.layers, &mut out.dlogs, &mut out.noise] {
            v.resize_with(self.n_hidden, || None);
        }
        let mut next = self.layers.iter().zip(&self.logits).peekable();
        for l in 0..self.n_hidden {
            let slots = [&mut masks.layers[l], &mut out.dlogs[l], &mut out.noise[l]];
            let Some((_, &theta)) = next.next_if(|(d, _)| **d == l) else {
                slots.into_iter().for_each(|s| *s = None);
                continue;
            };
            let units = net.layers()[l].output_dim();
            let [mask, dlog, noise] = slots.map(|s| resized(s.get_or_insert_with(Matrix::default), rows, units));
            fill_logistic(&mut noise.data, rng);
            relax(theta, self.spec.temperature, &noise.data, &mut mask.data, &mut dlog.data);
        }
    }

    /// Forward pass with the relaxed masks of [`ConcreteDropout::sample`] for `x.rows` rows;
    /// backprop it with [`ConcreteDropout::backward`].
    ///
    /// # Panics
    /// As [`Mlp::forward`], or when the masks were drawn for another number of rows.
    pub fn forward<'t>(&self, net: &Mlp, x: &Matrix, masks: &RelaxedMasks, tape: &'t mut Tape) -> &'t Matrix {
        assert_eq!(masks.masks.groups, x.rows, "ConcreteDropout: masks were drawn for another batch size");
        net.forward(x, Some(&masks.masks), tape)
    }

    /// Backprops `grad_out` through the pass [`ConcreteDropout::forward`] recorded in `tape`
    /// with `masks`: ACCUMULATES the parameter gradients into `grads` and d loss / dθ into
    /// `grad_logits` (one per layer with dropout).
    ///
    /// # Panics
    /// As [`Mlp::backward`], or when `grad_logits` has another length than the logits.
    pub fn backward(&self, net: &Mlp, tape: &Tape, masks: &RelaxedMasks, grad_out: &Matrix, grads: &mut Grads, grad_logits: &mut [f32]) {
        assert_eq!(grad_logits.len(), self.logits.len(), "ConcreteDropout: one gradient per logit");
        let layers = &self.layers;
        let mut add = |l: usize, g: f64| {
            let i = layers.binary_search(&l).expect("relaxed masks only on layers with dropout");
            grad_logits[i] += g as f32;
        };
        let relaxed = RelaxedPass { masks: &masks.masks, dlogs: &masks.dlogs, grad_logit: &mut add };
        net.backward_relaxed(tape, grad_out, grads, relaxed);
    }

    /// The regulariser `Σ_l R_l` (see the module docs); ADDS its gradients to `grads` (the
    /// weights of each layer fed by dropped units) and to `grad_logits`.
    ///
    /// # Panics
    /// When `net`, `grads` or `grad_logits` are shaped for another net.
    pub fn regularizer(&self, net: &Mlp, grads: &mut Grads, grad_logits: &mut [f32]) -> f32 {
        assert_eq!(grad_logits.len(), self.logits.len(), "ConcreteDropout: one gradient per logit");
        let wr = f64::from(self.spec.weight_regularizer);
        let dr = f64::from(self.spec.dropout_regularizer);
        let mut total = 0.0;
        for ((&l, &theta), grad_logit) in self.layers.iter().zip(&self.logits).zip(grad_logits) {
            // The dropped units of hidden layer l are the input of layer l + 1.
            let w = &net.layers()[l + 1].weight;
            let grad_w = &mut grads.layers[l + 1].weight;
            assert_eq!(grad_w.shape(), w.shape(), "regularizer: grads belong to another net");
            let theta = f64::from(theta);
            let (p, keep) = (sigmoid(theta), sigmoid(-theta));
            let k = w.cols as f64;
            let sq: f64 = w.data.iter().map(|&v| f64::from(v) * f64::from(v)).sum();
            let (ln_p, ln_keep) = (-softplus(-theta), -softplus(theta));
            total += wr * sq / keep + dr * k * (p * ln_p + keep * ln_keep);
            let c = (2.0 * wr / keep) as f32;
            grad_w.data.iter_mut().zip(&w.data).for_each(|(g, &v)| *g += c * v);
            *grad_logit += (wr * sq * theta.exp() + dr * k * theta * p * keep) as f32;
        }
        total as f32
    }

    /// The logits for checkpoints: `"{prefix}.fc{l}.dropout_logit"`, shape `[1]`, for each
    /// hidden layer `l` with dropout (`fc{l}` is the layer whose output it drops).
    pub fn named_tensors(&self, prefix: &str) -> Vec<NamedTensor<'_>> {
        self.layers
            .iter()
            .zip(self.logits.chunks_exact(1))
            .map(|(l, data)| NamedTensor { name: logit_name(prefix, *l), shape: vec![1], data })
            .collect()
    }

    /// Loads what [`ConcreteDropout::named_tensors`] wrote; on error nothing changes.
    pub fn load_named(&mut self, prefix: &str, tensors: &TensorMap) -> Result<(), NnError> {
        let found: Vec<f32> =
            self.layers.iter().map(|&l| lookup(tensors, &logit_name(prefix, l), &[1]).map(|v| v[0])).collect::<Result<_, _>>()?;
        self.logits = found;
        Ok(())
    }
}

fn logit_name(prefix: &str, l: usize) -> String {
    join_key(prefix, &format!("fc{l}.dropout_logit"))
}

/// `m` resized to `rows × cols`, for chaining.
fn resized(m: &mut Matrix, rows: usize, cols: usize) -> &mut Matrix {
    m.resize(rows, cols);
    m
}

/// Logistic noise `log u − log(1 − u)` with `u = (k + 0.5) / 2^23` from 23-bit draws `k`: `u`
/// and `1 − u` are exact in f32 and never 0, so `|L| ≤ 16.6`. The bits come from [`WyRand`]
/// seeded by one draw of `rng`, as the Bernoulli masks' do.
fn fill_logistic(noise: &mut [f32], rng: &mut impl Rng) {
    const HALF_RANGE: f32 = (1u32 << 23) as f32;
    let logistic = |word: u32| {
        let k = (word >> 9) as f32;
        ((k + 0.5) / (HALF_RANGE - k - 0.5)).ln()
    };
    let mut bits = WyRand(rng.next_u64());
    let (pairs, rest) = noise.as_chunks_mut::<2>();
    for pair in pairs {
        let word = bits.next_u64();
        *pair = [logistic(word as u32), logistic((word >> 32) as u32)];
    }
    if let [last] = rest {
        *last = logistic(bits.next_u64() as u32);
    }
}

/// Relaxed masks `m = (1 − z)/(1 − p)` and `dlog = p − z/t` from the noise, with
/// `z = σ((θ + L)/t)`; `1 − z` is computed as `σ(−a)`, so it keeps its precision near 0.
fn relax(theta: f32, t: f32, noise: &[f32], mask: &mut [f32], dlog: &mut [f32]) {
    let p = sigmoid(f64::from(theta)) as f32;
    let inv_keep = (1.0 + f64::from(theta).exp()) as f32;
    for ((&l, m), d) in noise.iter().zip(mask.iter_mut()).zip(dlog.iter_mut()) {
        let a = (theta + l) / t;
        let e = (-a.abs()).exp();
        let (big, small) = (1.0 / (1.0 + e), e / (1.0 + e));
        let (z, keep) = if a >= 0.0 { (big, small) } else { (small, big) };
        *m = keep * inv_keep;
        *d = p - z / t;
    }
}

fn sigmoid(x: f64) -> f64 {
    if x >= 0.0 {
        1.0 / (1.0 + (-x).exp())
    } else {
        let e = x.exp();
        e / (1.0 + e)
    }
}

/// `log(1 + e^x)` without overflow.
fn softplus(x: f64) -> f64 {
    x.max(0.0) + (-x.abs()).exp().ln_1p()
}
