//! Dense ReLU stacks: forward with a tape, hand-derived backward, chunked inference.
//!
//! Per hidden layer `l`: `h_l = relu(h_{l-1} · W_lᵀ + b_l) ⊙ m_l`, where the dropout mask `m_l`
//! holds 0 or `1/(1-p)`. The output layer is linear. Since every kept unit is scaled by the same
//! `s = 1/(1-p)`, backward needs only the stored `h_l`: `dz_l = dh_l · s` where `h_l > 0`, else 0
//! (a dropped unit or a non-positive pre-activation both give `h_l = 0`). Concrete dropout's
//! relaxed masks have a value per unit, so their backward reads the mask itself
//! ([`crate::ConcreteDropout::backward`]).

use std::mem;
use std::ops::Range;
use std::sync::{PoisonError, RwLock, RwLockReadGuard};

use rand::Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::dropout::DropoutMasks;
use crate::error::NnError;
use crate::gemm::{Prepared, View, matmul_at};
use crate::io::{NamedTensor, TensorMap, join_key, layer_name, lookup};
use crate::matrix::Matrix;
use crate::precision::Precision;
use coadapt_params::{Check, Invalid, at_least, require};

/// Rows per block in [`Mlp::predict`]: big enough for efficient matmuls, small enough that a
/// block's activations stay in L2 cache.
const PREDICT_CHUNK: usize = 512;

/// Fewest rows per thread in [`Mlp::predict_par`]: below that, splitting costs more than it saves.
pub const PAR_MIN_ROWS: usize = 2048;

/// Shape and initialisation of an MLP (rlkit): hidden ReLU layers, linear output.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MlpSpec {
    /// Input width (features per sample).
    pub input: usize,
    /// Width of each hidden ReLU layer, first to last.
    pub hidden: Vec<usize>,
    /// Output width.
    pub output: usize,
    /// Initial value of every hidden bias (rlkit: 0.1).
    pub hidden_bias: f32,
    /// Final-layer weights and biases are drawn uniformly in `±last_init` (rlkit: 3e-3 for Q,
    /// 1e-3 for the policy).
    pub last_init: f32,
}

impl MlpSpec {
    /// rlkit's defaults for a net of the given shape (hidden bias 0.1, `last_init` 3e-3).
    pub fn rlkit(input: usize, hidden: Vec<usize>, output: usize) -> Self {
        Self { input, hidden, output, hidden_bias: 0.1, last_init: 3e-3 }
    }
}

impl Check for MlpSpec {
    /// Checks that every width is positive and the init values are finite, `last_init >= 0`.
    fn validate(&self) -> Result<(), Invalid> {
        at_least("mlp.input", self.input, 1)?;
        at_least("mlp.output", self.output, 1)?;
        require(!self.hidden.contains(&0), "mlp.hidden", format!("{:?}", self.hidden), "widths of at least 1")?;
        require(self.hidden_bias.is_finite(), "mlp.hidden_bias", self.hidden_bias, "finite")?;
        require(self.last_init.is_finite() && self.last_init >= 0.0, "mlp.last_init", self.last_init, "in [0, inf)")
    }
}

/// One dense layer; `weight` is `[out, in]` row-major (as torch), so checkpoint keys and shapes
/// match torch's `nn.Linear`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Linear {
    /// `[out, in]` weight matrix.
    pub weight: Matrix,
    /// `out` biases.
    pub bias: Vec<f32>,
}

impl Linear {
    /// A layer of zeros mapping `input` to `output` features.
    pub fn zeros(input: usize, output: usize) -> Self {
        Self { weight: Matrix::zeros(output, input), bias: vec![0.0; output] }
    }

    /// Input width.
    pub fn input_dim(&self) -> usize {
        self.weight.cols
    }

    /// Output width.
    pub fn output_dim(&self) -> usize {
        self.weight.rows
    }

    /// Weight and bias values, in checkpoint order.
    pub(crate) fn params(&self) -> [&[f32]; 2] {
        [&self.weight.data, &self.bias]
    }

    /// Weight and bias values, mutable, in checkpoint order.
    pub(crate) fn params_mut(&mut self) -> [&mut [f32]; 2] {
        [&mut self.weight.data, &mut self.bias]
    }

    /// `out = act(x · Wᵀ + b)` for the rows of `x`; `out` is contiguous `x.rows × out`, and
    /// `rhs` holds `Wᵀ` as [`Linear::prepare`] left it.
    fn apply(&self, x: View<'_>, rhs: &Prepared, out: &mut [f32], act: Act<'_>) {
        rhs.matmul(x, self.forward_rhs(), 0.0, out);
        epilogue(out, &self.bias, act);
    }

    /// `Wᵀ`, the right operand of the forward product.
    fn forward_rhs(&self) -> View<'_> {
        View::of(&self.weight).t()
    }

    /// `W`, the right operand of backprop's `dz · W`.
    fn backward_rhs(&self) -> View<'_> {
        View::of(&self.weight)
    }
}

/// What follows the matmul of a layer.
#[derive(Clone, Copy)]
enum Act<'m> {
    /// Output layer: add the bias only.
    Linear,
    /// Hidden layer: bias, ReLU, then the dropout mask when there is one.
    Relu(Option<GroupMask<'m>>),
}

/// A dropout mask seen from a block of rows: row `i` of the block is batch row `first_row + i`,
/// which belongs to group `(first_row + i) / group_rows`.
#[derive(Clone, Copy)]
struct GroupMask<'m> {
    mask: &'m Matrix,
    group_rows: usize,
    first_row: usize,
}

/// ReLU that keeps NaN (torch does), so a diverging net shows up instead of being silenced.
#[inline(always)]
fn relu(v: f32) -> f32 {
    if v < 0.0 { 0.0 } else { v }
}

/// Bias + activation (+ mask) in one pass over the matmul output, while it is still in cache.
fn epilogue(out: &mut [f32], bias: &[f32], act: Act<'_>) {
    let rows = out.chunks_exact_mut(bias.len());
    match act {
        Act::Linear => rows.for_each(|row| row.iter_mut().zip(bias).for_each(|(v, b)| *v += b)),
        Act::Relu(None) => rows.for_each(|row| row.iter_mut().zip(bias).for_each(|(v, b)| *v = relu(*v + b))),
        Act::Relu(Some(g)) => {
            for (i, row) in rows.enumerate() {
                let m = g.mask.row((g.first_row + i) / g.group_rows);
                row.iter_mut().zip(bias).zip(m).for_each(|((v, b), m)| *v = relu(*v + b) * m);
            }
        }
    }
}

/// The relaxed masks of a forward pass, for the backward of concrete dropout.
pub(crate) struct RelaxedPass<'a> {
    /// The masks the forward pass used (per-row, `groups = rows`).
    pub masks: &'a DropoutMasks,
    /// Per hidden layer, `(d mask / d logit) / mask`, shaped as its mask.
    pub dlogs: &'a [Option<Matrix>],
    /// Receives `(hidden layer, d loss / d logit)` for every relaxed layer.
    pub grad_logit: &'a mut dyn FnMut(usize, f64),
}

/// Backprop through a ReLU and a relaxed mask `m` in place: `dz = dh · m` where `h > 0`
/// (`h = relu(z) · m`, so `h > 0` iff `z > 0` for `m > 0`; where `m` is 0 both sides are 0).
/// Returns d loss / d logit `= Σ dh ⊙ relu(z) ⊙ d m / d logit = Σ dh ⊙ h ⊙ dlog`, summed in f64.
fn relu_backward_relaxed(dh: &mut Matrix, h: &Matrix, mask: &Matrix, dlog: &Matrix, mut bias_grad: Option<&mut [f32]>) -> f64 {
    assert_eq!(mask.shape(), h.shape(), "backward: relaxed masks must be per row");
    let n = dh.cols;
    let mut grad_logit = 0.0;
    let rows = dh.data.chunks_exact_mut(n).zip(h.data.chunks_exact(n));
    for ((d_row, h_row), (m_row, f_row)) in rows.zip(mask.data.chunks_exact(n).zip(dlog.data.chunks_exact(n))) {
        let mut row_sum = 0.0f32;
        for (j, d) in d_row.iter_mut().enumerate() {
            row_sum += *d * h_row[j] * f_row[j];
            *d = if h_row[j] > 0.0 { *d * m_row[j] } else { 0.0 };
        }
        if let Some(g) = bias_grad.as_deref_mut() {
            g.iter_mut().zip(d_row.iter()).for_each(|(g, d)| *g += d);
        }
        grad_logit += f64::from(row_sum);
    }
    grad_logit
}

/// Backprop through ReLU and binary dropout in place (`dh` becomes `dz`), adding `dz`'s column
/// sums to the bias gradient (when there is one) in the same pass.
fn relu_backward_scaled(dh: &mut Matrix, h: &Matrix, scale: f32, bias_grad: Option<&mut [f32]>) {
    let n = dh.cols;
    let rows = dh.data.chunks_exact_mut(n).zip(h.data.chunks_exact(n));
    let through = |d: &mut f32, h: f32| *d = if h > 0.0 { *d * scale } else { 0.0 };
    match bias_grad {
        Some(bias_grad) => {
            for (d_row, h_row) in rows {
                for ((d, &h), g) in d_row.iter_mut().zip(h_row).zip(bias_grad.iter_mut()) {
                    through(d, h);
                    *g += *d;
                }
            }
        }
        None => rows.for_each(|(d_row, h_row)| d_row.iter_mut().zip(h_row).for_each(|(d, &h)| through(d, h))),
    }
}

/// Adds the column sums of `m` to `acc`.
fn add_col_sums(m: &Matrix, acc: &mut [f32]) {
    for row in m.data.chunks_exact(m.cols) {
        acc.iter_mut().zip(row).for_each(|(a, v)| *a += v);
    }
}

/// Uniform in `±bound`, as torch's `uniform_(-bound, bound)`.
fn uniform(rng: &mut impl Rng, bound: f32) -> f32 {
    (2.0 * rng.random::<f32>() - 1.0) * bound
}

/// Activations kept by [`Mlp::forward`] for [`Mlp::backward`], plus scratch space for
/// [`Mlp::predict`] and [`Mlp::backward_input`]. Reused between calls: no allocation in steady
/// state.
#[derive(Clone, Debug, Default)]
pub struct Tape {
    /// What the last forward pass recorded.
    record: Record,
    /// Ping-pong blocks: chunked inference, and backprop without parameter gradients.
    blocks: [Matrix; 2],
    /// One pair of blocks per extra worker of [`Mlp::predict_par`].
    workers: Vec<[Matrix; 2]>,
}

/// The activations of one forward pass.
#[derive(Clone, Debug, Default)]
struct Record {
    /// Copy of the forward input (the first layer's weight gradient needs it).
    input: Matrix,
    /// Post-activation (after ReLU and mask) of every hidden layer.
    hidden: Vec<Matrix>,
    /// Scale of the kept units of every hidden layer (1 without dropout).
    scales: Vec<f32>,
    /// Whether the pass used relaxed masks, which only [`Mlp::backward_relaxed`] can backprop.
    relaxed: bool,
    /// Output of the pass.
    output: Matrix,
}

impl Tape {
    /// An empty tape; buffers grow on first use.
    pub fn new() -> Self {
        Self::default()
    }

    /// The output of the last [`Mlp::forward`].
    pub fn output(&self) -> &Matrix {
        &self.record.output
    }
}

/// Gradients, same shapes as the [`Mlp`]'s parameters (`layers[i]` matches `net.layers[i]`).
#[derive(Clone, Debug)]
pub struct Grads {
    /// d loss / d parameter of each layer.
    pub layers: Vec<Linear>,
    /// Ping-pong buffers for d loss / d hidden activation during backward.
    scratch: [Matrix; 2],
}

impl Grads {
    /// Zero gradients shaped like `net`.
    pub fn zeros_like(net: &Mlp) -> Self {
        let layers = net.layers.iter().map(|l| Linear::zeros(l.input_dim(), l.output_dim())).collect();
        Self { layers, scratch: Default::default() }
    }

    /// Sets every gradient to zero (before accumulating a new batch).
    pub fn zero(&mut self) {
        self.values_mut().for_each(|v| v.fill(0.0));
    }

    /// Clamps every gradient elementwise to `[-limit, limit]` (rlkit's gradient clipping).
    pub fn clamp(&mut self, limit: f32) {
        self.values_mut().for_each(|v| v.iter_mut().for_each(|g| *g = g.clamp(-limit, limit)));
    }

    /// Multiplies every gradient by `s` (e.g. `1/U` after summing U stochastic passes).
    pub fn scale(&mut self, s: f32) {
        self.values_mut().for_each(|v| v.iter_mut().for_each(|g| *g *= s));
    }

    /// Every gradient slice, in checkpoint order.
    pub(crate) fn values(&self) -> impl Iterator<Item = &[f32]> {
        self.layers.iter().flat_map(Linear::params)
    }

    fn values_mut(&mut self) -> impl Iterator<Item = &mut [f32]> {
        self.layers.iter_mut().flat_map(Linear::params_mut)
    }
}

/// A multilayer perceptron: ReLU hidden layers, linear output (rlkit's `Mlp`).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Mlp {
    /// Hidden layers, then the output layer (`hidden.len() + 1` in all); read with
    /// [`Mlp::layers`], changed only through [`Mlp::layers_mut`] and the other `&mut` methods,
    /// which mark `operands` stale.
    layers: Vec<Linear>,
    /// Arithmetic of the matrix products, resolved (never `Auto`); an engine setting, so
    /// neither serialised nor in checkpoints, and kept by [`Mlp::copy_from`].
    #[serde(skip)]
    precision: Precision,
    /// The layers' weights as the products take them, made on first use after a change.
    #[serde(skip)]
    operands: Operands,
}

/// Each layer's weights prepared for the products (bf16-packed at [`Precision::Bf16`]), so a
/// weight matrix is packed once per weight change, however many passes use it in between
/// (SAC runs 2 forward and 2 backward passes through Q between two of its updates).
#[derive(Debug, Default)]
struct Operands {
    /// `Wᵀ` of each layer, the forward product's right operand.
    forward: RwLock<Operand>,
    /// `W` of each layer, the right operand of backprop's `dz · W`.
    backward: RwLock<Operand>,
}

/// One operand of every layer. A lock, not a `OnceLock`, so that a change keeps the buffers
/// and steady-state training allocates nothing.
#[derive(Debug, Default)]
struct Operand {
    /// Whether `layers` were prepared from the current weights and precision.
    fresh: bool,
    /// One per layer.
    layers: Vec<Prepared>,
}

/// A copy prepares its own operands on first use.
impl Clone for Operands {
    fn clone(&self) -> Self {
        Self::default()
    }
}

impl Operands {
    /// Marks both operands stale (the weights or the precision changed).
    fn stale(&mut self) {
        for slot in [&mut self.forward, &mut self.backward] {
            slot.get_mut().unwrap_or_else(PoisonError::into_inner).fresh = false;
        }
    }
}

/// Equal parameters and precision; the prepared operands follow from those.
impl PartialEq for Mlp {
    fn eq(&self, other: &Self) -> bool {
        self.layers == other.layers && self.precision == other.precision
    }
}

impl Mlp {
    /// A net initialised as rlkit does.
    ///
    /// Hidden weights are uniform in `±1/sqrt(fan)` with rlkit's `fanin_init`, which takes
    /// `fan = weight.size(0)`, i.e. the layer's OUTPUT width (a quirk of rlkit kept on purpose,
    /// since the reference's nets start this way); hidden biases are `spec.hidden_bias`; the
    /// output weights and biases are uniform in `±spec.last_init`. Values are drawn layer by
    /// layer, weights (row-major) before biases.
    pub fn new(spec: &MlpSpec, rng: &mut impl Rng) -> Self {
        let widths: Vec<usize> = std::iter::once(spec.input).chain(spec.hidden.iter().copied()).chain([spec.output]).collect();
        let last = widths.len() - 2;
        let layers = widths
            .windows(2)
            .enumerate()
            .map(|(l, w)| {
                let mut layer = Linear::zeros(w[0], w[1]);
                let (bound, bias) = if l == last { (spec.last_init, None) } else { (1.0 / (w[1] as f32).sqrt(), Some(spec.hidden_bias)) };
                layer.weight.data.iter_mut().for_each(|v| *v = uniform(rng, bound));
                layer.bias.iter_mut().for_each(|v| *v = bias.unwrap_or_else(|| uniform(rng, bound)));
                layer
            })
            .collect();
        Self::from_layers(layers)
    }

    /// A net of the given layers (hidden ones, then the output layer), at fp32.
    pub fn from_layers(layers: Vec<Linear>) -> Self {
        Self { layers, precision: Precision::F32, operands: Operands::default() }
    }

    /// The same net with its products at `precision` ([`Mlp::set_precision`]).
    pub fn with_precision(mut self, precision: Precision) -> Self {
        self.set_precision(precision);
        self
    }

    /// Runs this net's products at `precision` from now on (`Auto` is resolved here). The
    /// parameters are untouched: they stay fp32 at every precision.
    pub fn set_precision(&mut self, precision: Precision) {
        self.precision = precision.resolve();
        self.operands.stale();
    }

    /// The precision of this net's products (resolved: `F32` or `Bf16`).
    pub fn precision(&self) -> Precision {
        self.precision
    }

    /// Hidden layers, then the output layer.
    pub fn layers(&self) -> &[Linear] {
        &self.layers
    }

    /// The layers, to change their parameters in place.
    pub fn layers_mut(&mut self) -> &mut [Linear] {
        self.operands.stale();
        &mut self.layers
    }

    /// Every layer's forward operand `Wᵀ`, prepared on first use since the last change.
    fn forward_operands(&self) -> RwLockReadGuard<'_, Operand> {
        self.operand(&self.operands.forward, Linear::forward_rhs)
    }

    /// Every layer's backprop operand `W`, prepared on first use since the last change.
    fn backward_operands(&self) -> RwLockReadGuard<'_, Operand> {
        self.operand(&self.operands.backward, Linear::backward_rhs)
    }

    /// The operand `rhs` of every layer in `slot`, prepared first if it is stale. Passes through
    /// one net on several threads share it; only a stale one waits for the one that prepares.
    fn operand<'a>(&'a self, slot: &'a RwLock<Operand>, rhs: fn(&Linear) -> View<'_>) -> RwLockReadGuard<'a, Operand> {
        let read = || slot.read().unwrap_or_else(PoisonError::into_inner);
        let current = read();
        if current.fresh {
            return current;
        }
        drop(current);
        let mut write = slot.write().unwrap_or_else(PoisonError::into_inner);
        if !write.fresh {
            write.layers.resize_with(self.layers.len(), Prepared::default);
            for (layer, prepared) in self.layers.iter().zip(&mut write.layers) {
                prepared.prepare(self.precision, rhs(layer));
            }
            write.fresh = true;
        }
        drop(write);
        // Only `&mut self` makes it stale again, and that cannot happen while `self` is lent.
        read()
    }

    /// Input width.
    pub fn input_dim(&self) -> usize {
        self.layers[0].input_dim()
    }

    /// Output width.
    pub fn output_dim(&self) -> usize {
        self.layers[self.layers.len() - 1].output_dim()
    }

    /// Widths of the hidden layers, first to last.
    pub fn hidden_dims(&self) -> Vec<usize> {
        self.layers[..self.layers.len() - 1].iter().map(Linear::output_dim).collect()
    }

    /// Number of parameters (weights and biases).
    pub fn param_count(&self) -> usize {
        self.layers.iter().map(|l| l.weight.len() + l.bias.len()).sum()
    }

    /// Forward pass that records activations in `tape`; returns `tape.output()`.
    ///
    /// `dropout`, when given, must come from [`DropoutMasks::sample`] for this net, with a group
    /// count that divides `x.rows`.
    ///
    /// # Panics
    /// On shape mismatches (programmer errors): `x.cols != input_dim()`, masks for another net,
    /// or a batch not divisible into the masks' groups.
    pub fn forward<'t>(&self, x: &Matrix, dropout: Option<&DropoutMasks>, tape: &'t mut Tape) -> &'t Matrix {
        self.check_input(x, dropout);
        let n_hidden = self.layers.len() - 1;
        let Tape { record: tape, .. } = tape;
        let forward = self.forward_operands();
        let prepared = &forward.layers;
        tape.input.resize(x.rows, x.cols);
        tape.input.data.copy_from_slice(&x.data);
        tape.hidden.resize_with(n_hidden, Matrix::default);
        tape.scales.clear();
        for l in 0..n_hidden {
            let (done, rest) = tape.hidden.split_at_mut(l);
            let input = if l == 0 { &tape.input } else { &done[l - 1] };
            let out = &mut rest[0];
            out.resize(x.rows, self.layers[l].output_dim());
            let mask = group_mask(dropout, l, x.rows, 0);
            self.layers[l].apply(View::of(input), &prepared[l], &mut out.data, Act::Relu(mask));
            tape.scales.push(dropout.map_or(1.0, |d| d.layer_scale(l)));
        }
        tape.relaxed = dropout.is_some_and(|d| d.relaxed);
        let input = if n_hidden == 0 { &tape.input } else { &tape.hidden[n_hidden - 1] };
        tape.output.resize(x.rows, self.output_dim());
        self.layers[n_hidden].apply(View::of(input), &prepared[n_hidden], &mut tape.output.data, Act::Linear);
        &tape.output
    }

    /// Backprops `grad_out` (d loss / d output, same shape as the output) through the pass
    /// recorded in `tape`.
    ///
    /// ACCUMULATES parameter gradients into `grads` (so U stochastic passes can sum); writes
    /// d loss / d input into `grad_input` when given (resized to the input's shape).
    ///
    /// # Panics
    /// When `tape` was not recorded by this net or `grad_out`/`grads` have other shapes.
    pub fn backward(&self, tape: &Tape, grad_out: &Matrix, grads: &mut Grads, grad_input: Option<&mut Matrix>) {
        assert!(!tape.record.relaxed, "backward: a pass with relaxed masks needs ConcreteDropout::backward");
        self.backward_params(tape, grad_out, grads, grad_input, None);
    }

    /// [`Mlp::backward`] for a pass with relaxed masks: each ReLU backward multiplies by the
    /// mask's values, and every relaxed layer's logit gradient goes to `relaxed.grad_logit`.
    pub(crate) fn backward_relaxed(&self, tape: &Tape, grad_out: &Matrix, grads: &mut Grads, relaxed: RelaxedPass<'_>) {
        assert!(tape.record.relaxed, "backward_relaxed: the pass had no relaxed masks");
        self.backward_params(tape, grad_out, grads, None, Some(relaxed));
    }

    /// [`Mlp::backprop`] into `grads` (checked to belong to this net).
    fn backward_params(
        &self,
        tape: &Tape,
        grad_out: &Matrix,
        grads: &mut Grads,
        grad_input: Option<&mut Matrix>,
        relaxed: Option<RelaxedPass<'_>>,
    ) {
        assert_eq!(grads.layers.len(), self.layers.len(), "backward: grads belong to another net");
        let Grads { layers, scratch } = grads;
        self.backprop(&tape.record, grad_out, Some(layers), grad_input, scratch, relaxed);
    }

    /// d loss / d input only, into `grad_input`: the parameter gradients are not computed,
    /// which saves about a third of [`Mlp::backward`]'s work. For a loss that flows through
    /// this net into its input only (SAC's policy loss through Q).
    ///
    /// # Panics
    /// As [`Mlp::backward`].
    pub fn backward_input(&self, tape: &mut Tape, grad_out: &Matrix, grad_input: &mut Matrix) {
        assert!(!tape.record.relaxed, "backward_input: a pass with relaxed masks has no input-only backward");
        let Tape { record, blocks, .. } = tape;
        self.backprop(record, grad_out, None, Some(grad_input), blocks, None);
    }

    /// Reverse pass: `dz` of layer `l` gives `dW_l += dzᵀ · a_{l-1}`, `db_l += Σ_rows dz` and
    /// `dh_{l-1} = dz · W_l`, then ReLU/mask turn `dh_{l-1}` into the `dz` of layer `l-1`.
    fn backprop(
        &self,
        tape: &Record,
        grad_out: &Matrix,
        mut params: Option<&mut Vec<Linear>>,
        mut grad_input: Option<&mut Matrix>,
        scratch: &mut [Matrix; 2],
        mut relaxed: Option<RelaxedPass<'_>>,
    ) {
        let n_layers = self.layers.len();
        let rows = tape.input.rows;
        let operands = &self.backward_operands().layers;
        assert_eq!(tape.hidden.len() + 1, n_layers, "backward: tape was recorded by another net");
        assert_eq!(tape.input.cols, self.input_dim(), "backward: tape was recorded by another net");
        assert_eq!(grad_out.shape(), tape.output.shape(), "backward: grad_out must match the output's shape");
        let [dz, dh] = scratch;
        if let Some(p) = params.as_deref_mut() {
            add_col_sums(grad_out, &mut p[n_layers - 1].bias);
        }
        for l in (0..n_layers).rev() {
            let dz_view = if l == n_layers - 1 { View::of(grad_out) } else { View::of(dz) };
            let a_prev = if l == 0 { &tape.input } else { &tape.hidden[l - 1] };
            let weight = &self.layers[l].weight;
            // The view `operands[l]` was prepared from (the fp32 path multiplies it directly).
            let rhs = self.layers[l].backward_rhs();
            if let Some(p) = params.as_deref_mut() {
                assert_eq!(p[l].weight.shape(), weight.shape(), "backward: grads belong to another net");
                let dw = &mut p[l].weight.data;
                matmul_at(self.precision, dz_view.t(), View::of(a_prev), 1.0, dw);
            }
            if l > 0 {
                dh.resize(rows, weight.cols);
                operands[l].matmul(dz_view, rhs, 0.0, &mut dh.data);
                let bias_grad = params.as_deref_mut().map(|p| p[l - 1].bias.as_mut_slice());
                // A relaxed layer (mask and dlog = (d mask / d logit) / mask) also yields its
                // logit's gradient; every other layer scaled its kept units by one value.
                let relaxed_layer = relaxed.as_mut().and_then(|r| {
                    let (masks, dlogs) = (r.masks, r.dlogs);
                    Some((masks.layer(l - 1)?, dlogs.get(l - 1)?.as_ref()?, &mut *r.grad_logit))
                });
                match relaxed_layer {
                    Some((mask, dlog, grad_logit)) => {
                        grad_logit(l - 1, relu_backward_relaxed(dh, a_prev, mask, dlog, bias_grad));
                    }
                    None => relu_backward_scaled(dh, a_prev, tape.scales[l - 1], bias_grad),
                }
                mem::swap(dz, dh);
            } else if let Some(gi) = grad_input.as_deref_mut() {
                gi.resize(rows, weight.cols);
                operands[l].matmul(dz_view, rhs, 0.0, &mut gi.data);
            }
        }
    }

    /// Inference without keeping what backward needs: `out` becomes `x.rows × output_dim()`.
    ///
    /// Rows go through all layers in blocks that stay in cache, so batches of 10⁵ rows need only
    /// a few hundred kB of scratch. Same results as [`Mlp::forward`] (same kernels).
    ///
    /// # Panics
    /// As [`Mlp::forward`].
    pub fn predict(&self, x: &Matrix, dropout: Option<&DropoutMasks>, out: &mut Matrix, scratch: &mut Tape) {
        self.check_input(x, dropout);
        out.resize(x.rows, self.output_dim());
        self.predict_rows(x, 0..x.rows, dropout, &self.forward_operands().layers, &mut out.data, &mut scratch.blocks);
    }

    /// [`Mlp::predict`] with the rows split into contiguous parts run on rayon's threads (at
    /// least [`PAR_MIN_ROWS`] rows a part). Bit-identical to `predict`.
    /// Use it for the large batches of the design search when the other cores are free.
    ///
    /// # Panics
    /// As [`Mlp::forward`].
    pub fn predict_par(&self, x: &Matrix, dropout: Option<&DropoutMasks>, out: &mut Matrix, scratch: &mut Tape) {
        self.check_input(x, dropout);
        out.resize(x.rows, self.output_dim());
        let parts = rayon::current_num_threads().min(x.rows / PAR_MIN_ROWS).max(1);
        let forward = self.forward_operands();
        let prepared = &forward.layers;
        let Tape { blocks, workers, .. } = scratch;
        if parts == 1 {
            return self.predict_rows(x, 0..x.rows, dropout, prepared, &mut out.data, blocks);
        }
        // Parts are whole numbers of blocks, so every block is the one `predict` would compute
        // and the results are bit-identical.
        let part_rows = x.rows.div_ceil(parts).next_multiple_of(PREDICT_CHUNK);
        workers.resize_with(parts, Default::default);
        out.data.par_chunks_mut(part_rows * self.output_dim()).zip(workers.par_iter_mut()).enumerate().for_each(
            |(i, (out_part, blocks))| {
                let rows = i * part_rows..((i + 1) * part_rows).min(x.rows);
                self.predict_rows(x, rows, dropout, prepared, out_part, blocks);
            },
        );
    }

    /// [`Mlp::predict`] for `rows` of `x` only, into `out` (those rows' outputs), with the
    /// layers' operands in `prepared`.
    fn predict_rows(
        &self,
        x: &Matrix,
        rows: Range<usize>,
        dropout: Option<&DropoutMasks>,
        prepared: &[Prepared],
        out: &mut [f32],
        blocks: &mut [Matrix; 2],
    ) {
        let n_layers = self.layers.len();
        let out_dim = self.output_dim();
        let [cur, next] = blocks;
        for start in rows.clone().step_by(PREDICT_CHUNK) {
            let end = (start + PREDICT_CHUNK).min(rows.end);
            let n = end - start;
            let block_in = View::new(&x.data[start * x.cols..end * x.cols], n, x.cols);
            for (l, layer) in self.layers.iter().enumerate() {
                let input = if l == 0 { block_in } else { View::of(cur) };
                if l == n_layers - 1 {
                    let o = (start - rows.start) * out_dim;
                    layer.apply(input, &prepared[l], &mut out[o..o + n * out_dim], Act::Linear);
                } else {
                    next.resize(n, layer.output_dim());
                    let mask = group_mask(dropout, l, x.rows, start);
                    layer.apply(input, &prepared[l], &mut next.data, Act::Relu(mask));
                    mem::swap(cur, next);
                }
            }
        }
    }

    /// Exact copy of `src`'s parameters into `self`, reusing `self`'s allocations.
    pub fn copy_from(&mut self, src: &Mlp) {
        self.operands.stale();
        self.layers.clone_from(&src.layers);
    }

    /// Polyak averaging, as rlkit: `theta <- tau * src + (1 - tau) * theta`.
    ///
    /// # Panics
    /// When the two nets have different shapes.
    pub fn soft_update_from(&mut self, src: &Mlp, tau: f32) {
        let keep = (1.0 - f64::from(tau)) as f32;
        for (dst, src) in self.layers_mut().iter_mut().zip(&src.layers) {
            assert_eq!(dst.weight.shape(), src.weight.shape(), "soft_update_from: nets differ in shape");
            for (d, s) in dst.params_mut().into_iter().zip(src.params()) {
                d.iter_mut().zip(s).for_each(|(d, s)| *d = *d * keep + s * tau);
            }
        }
    }

    /// Tensors named for checkpoints (rlkit's names): `"{prefix}.fc{i}.weight"`/`".bias"` for
    /// hidden layer `i`, `"{prefix}.last_fc.weight"`/`".bias"` for the output layer.
    pub fn named_tensors(&self, prefix: &str) -> Vec<NamedTensor<'_>> {
        linear_tensors(&self.layers, prefix)
    }

    /// Loads parameters named as by [`Mlp::named_tensors`]; every shape is checked before any
    /// value is written, so on error the net is unchanged.
    pub fn load_named(&mut self, prefix: &str, tensors: &TensorMap) -> Result<(), NnError> {
        load_linears(self.layers_mut(), prefix, tensors)
    }

    fn check_input(&self, x: &Matrix, dropout: Option<&DropoutMasks>) {
        assert_eq!(x.cols, self.input_dim(), "Mlp: input has {} columns, net takes {}", x.cols, self.input_dim());
        if let Some(d) = dropout {
            assert_eq!(d.layer_count(), self.layers.len() - 1, "Mlp: dropout masks were sampled for another net");
            assert!(x.rows.is_multiple_of(d.groups()), "Mlp: {} rows do not split into {} mask groups", x.rows, d.groups());
            for (l, layer) in self.layers.iter().take(self.layers.len() - 1).enumerate() {
                if let Some(m) = d.layer(l) {
                    assert_eq!(m.cols, layer.output_dim(), "Mlp: dropout masks were sampled for another net");
                }
            }
        }
    }
}

/// The mask of hidden layer `l` for a block starting at batch row `first_row`.
fn group_mask(dropout: Option<&DropoutMasks>, l: usize, batch_rows: usize, first_row: usize) -> Option<GroupMask<'_>> {
    let d = dropout?;
    let mask = d.layer(l)?;
    Some(GroupMask { mask, group_rows: (batch_rows / d.groups()).max(1), first_row })
}

/// Named weight/bias tensors of a layer stack (shared by [`Mlp`] and Adam's moments).
pub(crate) fn linear_tensors<'a>(layers: &'a [Linear], prefix: &str) -> Vec<NamedTensor<'a>> {
    let n = layers.len();
    layers
        .iter()
        .enumerate()
        .flat_map(|(l, layer)| {
            let base = join_key(prefix, &layer_name(l, n));
            [
                NamedTensor { name: format!("{base}.weight"), shape: layer.weight.shape().to_vec(), data: &layer.weight.data },
                NamedTensor { name: format!("{base}.bias"), shape: vec![layer.bias.len()], data: &layer.bias },
            ]
        })
        .collect()
}

/// Loads a layer stack named as by [`linear_tensors`], checking all shapes first.
pub(crate) fn load_linears(layers: &mut [Linear], prefix: &str, tensors: &TensorMap) -> Result<(), NnError> {
    let found: Vec<&[f32]> = linear_tensors(layers, prefix).iter().map(|t| lookup(tensors, &t.name, &t.shape)).collect::<Result<_, _>>()?;
    let dst = layers.iter_mut().flat_map(Linear::params_mut);
    dst.zip(found).for_each(|(d, s)| d.copy_from_slice(s));
    Ok(())
}
