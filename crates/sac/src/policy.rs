//! The tanh-Gaussian policy of rlkit (`TanhGaussianPolicy`).
//!
//! One [`Mlp`] maps an observation to `2 · act_dim` values: the mean `m` (first half) and the raw
//! log-std `r` (second half); rlkit's separate `last_fc` and `last_fc_log_std` heads are the two
//! halves of this one output layer (same init: both uniform in ±1e-3). Then
//!
//! ```text
//! ls = clamp(r, -20, 2),  s = exp(ls),  u = m + s·ε  (ε ~ N(0, I)),  a = tanh(u)
//! log π(a|obs) = Σ_j [ log N(u_j; m_j, s_j) − log(1 − a_j² + 1e-6) ]
//! ```
//!
//! the reparameterisation trick and the tanh correction exactly as rlkit's `TanhNormal`.

use std::path::Path;

use coadapt_nn::{Grads, Linear, Matrix, Mlp, MlpSpec, NamedTensor, NnError, Tape, TensorMap, load_safetensors, save_safetensors};
use rand::Rng;
use rand_distr::StandardNormal;

use crate::SacError;

/// rlkit's bounds on the log-std.
pub const LOG_STD_MIN: f32 = -20.0;
/// rlkit's bounds on the log-std.
pub const LOG_STD_MAX: f32 = 2.0;
/// Added inside the log of the tanh correction (rlkit's `TanhNormal.epsilon`).
const TANH_EPS: f32 = 1e-6;
/// log(sqrt(2π)).
const LOG_SQRT_2PI: f32 = 0.918_938_5;

/// A tanh-Gaussian policy over an [`Mlp`] with output `2 · act_dim` (mean, log-std).
#[derive(Clone, Debug, PartialEq)]
pub struct Policy {
    /// The network; its parameters are checkpointed as `policy.fc0.weight`, ….
    pub net: Mlp,
}

/// One stochastic pass, kept for [`Policy::backward`]. Reused between calls.
#[derive(Clone, Debug, Default)]
pub struct PolicySample {
    /// Network activations; its output is `rows × 2A` (mean, raw log-std).
    tape: Tape,
    /// Network output of a pass without gradients.
    out: Matrix,
    /// The noise ε, `rows × A`.
    noise: Matrix,
    /// The actions a = tanh(u), `rows × A`.
    pub actions: Matrix,
    /// log π(a|obs) per row.
    pub log_prob: Vec<f32>,
    /// d loss / d network output, scratch for backward.
    grad_out: Matrix,
    /// Whether the last pass was [`Policy::sample`], whose tape backward uses.
    recorded: bool,
}

impl Policy {
    /// A new policy for `obs_dim` observations and `act_dim` actions with the given hidden widths,
    /// initialised as rlkit (hidden bias `hidden_bias`, last layer uniform ±`last_init`).
    pub fn new(obs_dim: usize, act_dim: usize, hidden: Vec<usize>, hidden_bias: f32, last_init: f32, rng: &mut impl Rng) -> Self {
        let spec = MlpSpec { input: obs_dim, hidden, output: 2 * act_dim, hidden_bias, last_init };
        Self { net: Mlp::new(&spec, rng) }
    }

    /// Action dimension.
    pub fn act_dim(&self) -> usize {
        self.net.output_dim() / 2
    }

    /// Observation dimension.
    pub fn obs_dim(&self) -> usize {
        self.net.input_dim()
    }

    /// Reparameterised sample for the rows of `obs` with the given noise ε (`obs.rows × A`),
    /// recording what [`Policy::backward`] needs in `sample`.
    pub fn sample(&self, obs: &Matrix, noise: &Matrix, sample: &mut PolicySample) {
        copy_matrix(noise, &mut sample.noise);
        sample.recorded = true;
        let out = self.net.forward(obs, None, &mut sample.tape);
        squash(out, &sample.noise, &mut sample.actions, &mut sample.log_prob);
    }

    /// As [`Policy::sample`], without recording activations (for targets).
    pub fn sample_no_grad(&self, obs: &Matrix, noise: &Matrix, sample: &mut PolicySample) {
        copy_matrix(noise, &mut sample.noise);
        self.sample_own_noise(obs, sample);
    }

    /// Stochastic actions for the rows of `obs` (rollouts), with ε drawn from `rng`.
    pub fn act(&self, obs: &Matrix, rng: &mut impl Rng, sample: &mut PolicySample) {
        fill_normal(&mut sample.noise, obs.rows, self.act_dim(), rng);
        self.sample_own_noise(obs, sample);
    }

    /// A pass without gradients using the noise already in `sample`.
    fn sample_own_noise(&self, obs: &Matrix, sample: &mut PolicySample) {
        sample.recorded = false;
        self.net.predict(obs, None, &mut sample.out, &mut sample.tape);
        squash(&sample.out, &sample.noise, &mut sample.actions, &mut sample.log_prob);
    }

    /// The deterministic action tanh(mean) for the rows of `obs`, into `actions` (`rows × A`).
    pub fn deterministic(&self, obs: &Matrix, actions: &mut Matrix, scratch: &mut PolicySample) {
        self.net.predict(obs, None, &mut scratch.out, &mut scratch.tape);
        let a = self.act_dim();
        actions.resize(obs.rows, a);
        for (dst, out) in actions.data.chunks_exact_mut(a).zip(scratch.out.data.chunks_exact(2 * a)) {
            dst.iter_mut().zip(&out[..a]).for_each(|(d, m)| *d = m.tanh());
        }
    }

    /// Backprop through the pass in `sample` (which must come from [`Policy::sample`]):
    /// `grad_actions` = d loss / d a (`rows × A`), `grad_log_prob` = d loss / d log π per row.
    /// ACCUMULATES the parameter gradients into `grads`.
    ///
    /// With u = m + s·ε and the log-likelihood written as `−ε²/2 − ls − log√(2π)` (rlkit's
    /// log N(u; m, s) for this u, without its rounding: `(u − m)/s` loses ε entirely when
    /// s ≈ e⁻²⁰, and in float32 it makes the policy gradient noisy; see tests/oracle.rs), the
    /// gradients are
    /// `du = ga·(1 − a²) + gl · 2a(1 − a²)/(1 − a² + 1e-6)`, `dm = du`,
    /// `dls = du·s·ε − gl`, and `dr = dls` inside the clamp (torch passes the boundary), else 0.
    pub fn backward(&self, sample: &mut PolicySample, grad_actions: &Matrix, grad_log_prob: &[f32], grads: &mut Grads) {
        let a = self.act_dim();
        let rows = sample.actions.rows;
        assert_eq!(grad_actions.shape(), [rows, a], "Policy::backward: grad_actions has the wrong shape");
        assert_eq!(grad_log_prob.len(), rows, "Policy::backward: one log-prob gradient per row");
        sample.grad_out.resize(rows, 2 * a);
        assert!(sample.recorded, "Policy::backward: the last pass was not Policy::sample");
        let out = sample.tape.output();
        let rows = sample.grad_out.data.chunks_exact_mut(2 * a).zip(out.data.chunks_exact(2 * a));
        let inputs = sample.noise.data.chunks_exact(a).zip(sample.actions.data.chunks_exact(a));
        let upstream = grad_actions.data.chunks_exact(a).zip(grad_log_prob);
        for (((grad_out, out), (eps, act)), (ga, &gl)) in rows.zip(inputs).zip(upstream) {
            let (d_mean, d_log_std) = grad_out.split_at_mut(a);
            for j in 0..a {
                let one_minus_a2 = 1.0 - act[j] * act[j];
                let du = ga[j] * one_minus_a2 + gl * 2.0 * act[j] * one_minus_a2 / (one_minus_a2 + TANH_EPS);
                d_mean[j] = du;
                let raw = out[a + j];
                let std = raw.clamp(LOG_STD_MIN, LOG_STD_MAX).exp();
                let inside = (LOG_STD_MIN..=LOG_STD_MAX).contains(&raw);
                d_log_std[j] = if inside { du * std * eps[j] - gl } else { 0.0 };
            }
        }
        self.net.backward(&sample.tape, &sample.grad_out, grads, None);
    }

    /// Checkpoint tensors, `"{prefix}.fc0.weight"`, …, `"{prefix}.last_fc.bias"`.
    pub fn named_tensors(&self, prefix: &str) -> Vec<NamedTensor<'_>> {
        self.net.named_tensors(prefix)
    }

    /// Loads what [`Policy::named_tensors`] wrote (shape-checked; unchanged on error).
    pub fn load_named(&mut self, prefix: &str, tensors: &TensorMap) -> Result<(), NnError> {
        self.net.load_named(prefix, tensors)
    }

    /// Saves the policy as `policy.*` and the design `xi` it was trained for as `design`, in one
    /// safetensors file (atomically).
    pub fn save(&self, path: &Path, xi: &[f32]) -> Result<(), SacError> {
        let mut tensors = self.named_tensors("policy");
        tensors.push(NamedTensor { name: "design".into(), shape: vec![xi.len()], data: xi });
        Ok(save_safetensors(path, &tensors)?)
    }

    /// Reads a file written by [`Policy::save`]: the policy (its shape read from the file) and
    /// its design.
    pub fn load(path: &Path) -> Result<(Self, Vec<f32>), SacError> {
        let tensors = load_safetensors(path)?;
        let xi = tensors.get("design").ok_or_else(|| NnError::Missing { name: "design".into() })?.1.clone();
        Ok((Self::from_named("policy", &tensors)?, xi))
    }

    /// A policy whose layer shapes are read from `{prefix}.fc{i}.weight` and
    /// `{prefix}.last_fc.weight`, then loaded with [`Policy::load_named`].
    pub fn from_named(prefix: &str, tensors: &TensorMap) -> Result<Self, SacError> {
        let bad = |reason: String| SacError::Corrupt { what: "policy tensors", reason };
        let names = (0..).map(|i| format!("{prefix}.fc{i}.weight")).take_while(|n| tensors.contains_key(n));
        let names: Vec<String> = names.chain([format!("{prefix}.last_fc.weight")]).collect();
        let mut layers: Vec<Linear> = Vec::with_capacity(names.len());
        for name in &names {
            let (shape, _) = tensors.get(name).ok_or_else(|| NnError::Missing { name: name.clone() })?;
            let &[out, input] = shape.as_slice() else {
                return Err(bad(format!("`{name}` has shape {shape:?}, expected 2-D")));
            };
            let fits = layers.last().map_or(input > 0, |prev| prev.output_dim() == input);
            if out == 0 || !fits {
                return Err(bad(format!("`{name}` has shape {shape:?}, which does not follow the layer before")));
            }
            layers.push(Linear::zeros(input, out));
        }
        let out = layers.last().map_or(0, Linear::output_dim);
        if !out.is_multiple_of(2) {
            return Err(bad(format!("the output has {out} values, not 2 · act_dim (mean, log-std)")));
        }
        let mut policy = Self { net: Mlp::from_layers(layers) };
        policy.load_named(prefix, tensors)?;
        Ok(policy)
    }
}

/// `dst = src`, reusing `dst`'s allocation (`Matrix`'s derived `clone_from` reallocates).
fn copy_matrix(src: &Matrix, dst: &mut Matrix) {
    dst.resize(src.rows, src.cols);
    dst.data.copy_from_slice(&src.data);
}

/// Resizes `noise` to `rows × cols` and fills it with N(0, 1) draws, row-major.
pub fn fill_normal(noise: &mut Matrix, rows: usize, cols: usize, rng: &mut impl Rng) {
    noise.resize(rows, cols);
    noise.data.iter_mut().for_each(|v| *v = rng.sample(StandardNormal));
}

/// Actions a = tanh(m + s·ε) and their log-probs from the network output `out` (rows of mean
/// ++ log-std, the log-std clamped) and noise ε (`rows × act`). Public so that a caller that
/// needs many actions per state can run the network once and repeat its output rows.
pub fn squash(out: &Matrix, noise: &Matrix, actions: &mut Matrix, log_probs: &mut Vec<f32>) {
    let a = out.cols / 2;
    assert_eq!(noise.shape(), [out.rows, a], "Policy: noise must be rows × act_dim");
    actions.resize(out.rows, a);
    log_probs.resize(out.rows, 0.0);
    let rows = out.data.chunks_exact(2 * a).zip(noise.data.chunks_exact(a));
    for ((out, eps), (act, log_prob)) in rows.zip(actions.data.chunks_exact_mut(a).zip(log_probs.iter_mut())) {
        let (mean, raw_log_std) = out.split_at(a);
        *log_prob = 0.0;
        for j in 0..a {
            let log_std = raw_log_std[j].clamp(LOG_STD_MIN, LOG_STD_MAX);
            let u = mean[j] + log_std.exp() * eps[j];
            act[j] = u.tanh();
            *log_prob += -0.5 * eps[j] * eps[j] - log_std - LOG_SQRT_2PI - (1.0 - act[j] * act[j] + TANH_EPS).ln();
        }
    }
}
