//! Shared test helpers: random inputs and an independent f64 reference of the MLP.
#![allow(dead_code)]

use coadapt_nn::{DropoutMasks, Grads, Matrix, Mlp, MlpSpec, Tape};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Seeded RNG for tests.
pub fn rng(seed: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(seed)
}

/// A `rows × cols` matrix of uniform values in `±scale`.
pub fn random_matrix(rows: usize, cols: usize, scale: f32, rng: &mut impl Rng) -> Matrix {
    Matrix::from_vec(rows, cols, (0..rows * cols).map(|_| (2.0 * rng.random::<f32>() - 1.0) * scale).collect())
}

/// A small net whose last layer is not tiny, so gradients through it are well-scaled.
pub fn small_net(input: usize, hidden: &[usize], output: usize, seed: u64) -> Mlp {
    let spec = MlpSpec { input, hidden: hidden.to_vec(), output, hidden_bias: 0.1, last_init: 0.3 };
    Mlp::new(&spec, &mut rng(seed))
}

/// Parameters of a net in f64, layer by layer: (weight [out][in], bias [out]).
pub type Params64 = Vec<(Vec<Vec<f64>>, Vec<f64>)>;

/// The net's parameters widened to f64.
pub fn params64(net: &Mlp) -> Params64 {
    net.layers()
        .iter()
        .map(|l| {
            let w = (0..l.weight.rows).map(|r| l.weight.row(r).iter().map(|&v| f64::from(v)).collect()).collect();
            (w, l.bias.iter().map(|&v| f64::from(v)).collect())
        })
        .collect()
}

/// Independent f64 forward pass, written from the definition (loops, no shared code with the
/// engine): h = relu(W h + b) * mask[group(row)] for hidden layers, linear output.
pub fn forward64(p: &Params64, x: &[Vec<f64>], masks: Option<&DropoutMasks>) -> Vec<Vec<f64>> {
    let rows = x.len();
    let group_rows = masks.map_or(rows, |m| rows / m.groups());
    forward64_with(p, x, |l, r, j| {
        let m = masks?.layer(l)?;
        Some(f64::from(m.row(r / group_rows)[j]))
    })
}

/// [`forward64`] with the mask value of hidden layer `l`, row `r`, unit `j` given by `mask`
/// (`None`: not masked).
pub fn forward64_with(p: &Params64, x: &[Vec<f64>], mask: impl Fn(usize, usize, usize) -> Option<f64>) -> Vec<Vec<f64>> {
    x.iter()
        .enumerate()
        .map(|(r, xr)| {
            let mut h = xr.clone();
            for (l, (w, b)) in p.iter().enumerate() {
                let mut z: Vec<f64> = w.iter().zip(b).map(|(wr, bi)| wr.iter().zip(&h).map(|(a, c)| a * c).sum::<f64>() + bi).collect();
                if l + 1 < p.len() {
                    for (j, v) in z.iter_mut().enumerate() {
                        *v = v.max(0.0) * mask(l, r, j).unwrap_or(1.0);
                    }
                }
                h = z;
            }
            h
        })
        .collect()
}

/// Rows of a matrix as f64 vectors.
pub fn rows64(m: &Matrix) -> Vec<Vec<f64>> {
    (0..m.rows).map(|r| m.row(r).iter().map(|&v| f64::from(v)).collect()).collect()
}

/// loss = sum(output ⊙ weights), in f64.
pub fn weighted_sum(out: &[Vec<f64>], weights: &Matrix) -> f64 {
    out.iter().enumerate().map(|(r, o)| o.iter().zip(weights.row(r)).map(|(a, &b)| a * f64::from(b)).sum::<f64>()).sum()
}

/// Step of the finite-difference checks: in f64 at the nets' scales, truncation and rounding
/// errors are ~1e-10, far below the f32 error of the analytic gradients.
pub const STEP: f64 = 1e-6;

/// `(f(h) - f(-h)) / 2h` at `h = STEP`.
pub fn central_difference(f: impl Fn(f64) -> f64) -> f64 {
    (f(STEP) - f(-STEP)) / (2.0 * STEP)
}

/// Every weight and bias gradient of `grads` with the central difference of `loss` at `p` in
/// that parameter: `visit(is_bias, analytic, numeric)`, layer by layer, each output unit's
/// weights before its bias.
pub fn param_differences(grads: &Grads, p: &Params64, loss: impl Fn(&Params64) -> f64, mut visit: impl FnMut(bool, f32, f64)) {
    for (l, layer) in grads.layers.iter().enumerate() {
        for o in 0..layer.weight.rows {
            for i in 0..layer.weight.cols {
                let numeric = central_difference(|h| {
                    let mut q = p.clone();
                    q[l].0[o][i] += h;
                    loss(&q)
                });
                visit(false, layer.weight.row(o)[i], numeric);
            }
            let numeric = central_difference(|h| {
                let mut q = p.clone();
                q[l].1[o] += h;
                loss(&q)
            });
            visit(true, layer.bias[o], numeric);
        }
    }
}

/// The engine's forward output must agree with the f64 reference's before finite differences
/// of the reference mean anything.
pub fn assert_matches_reference(out: &Matrix, out64: &[Vec<f64>]) {
    for (a, b) in out.data.iter().zip(out64.iter().flatten()) {
        assert!((f64::from(*a) - b).abs() < 1e-5 * (1.0 + b.abs()), "forward {a} vs reference {b}");
    }
}

/// The engine's pass on random inputs, drawn from `seed`: the inputs `x`, a random output
/// gradient `g` (of `L = sum(out ⊙ g)`), the tape, and the parameter and input gradients.
pub struct EnginePass {
    pub x: Matrix,
    pub g: Matrix,
    pub tape: Tape,
    pub grads: Grads,
    pub grad_x: Matrix,
}

/// [`EnginePass`] of `net` on `rows` random rows, with `masks` when given.
pub fn engine_pass(net: &Mlp, rows: usize, masks: Option<&DropoutMasks>, seed: u64) -> EnginePass {
    let mut r = rng(seed);
    let x = random_matrix(rows, net.input_dim(), 1.0, &mut r);
    let g = random_matrix(rows, net.output_dim(), 1.0, &mut r);
    let (mut tape, mut grads, mut grad_x) = (Tape::new(), Grads::zeros_like(net), Matrix::default());
    net.forward(&x, masks, &mut tape);
    net.backward(&tape, &g, &mut grads, Some(&mut grad_x));
    EnginePass { x, g, tape, grads, grad_x }
}

/// Error bounds of a bf16 result, relative to the fp32 result's rms (tests/bf16.rs derives them).
pub struct Tolerance {
    /// Root mean square error (the error's norm over the reference's).
    pub rms: f64,
    /// Largest error of one element.
    pub max: f64,
}

/// The forward output at bf16: each of the 3 bf16 layers rounds both operands by ≤ 2⁻⁹.
pub const OUTPUT: Tolerance = Tolerance { rms: 5e-3, max: 2e-2 };
/// Every gradient at bf16: ReLU flips make them uneven (see tests/bf16.rs).
pub const GRADIENT: Tolerance = Tolerance { rms: 1e-1, max: 1.0 };

/// Asserts `got` is within `tol` of `want`; returns the rms error over the reference's rms.
pub fn assert_bf16_close(what: &str, got: &[f32], want: &[f32], tol: &Tolerance) -> f64 {
    let n = want.len() as f64;
    let ms = |v: &mut dyn Iterator<Item = f64>| v.map(|e| e * e).sum::<f64>() / n;
    let scale = ms(&mut want.iter().map(|&v| f64::from(v))).sqrt();
    assert!(scale > 0.0, "{what}: the reference is all zeros; the check would be vacuous");
    let errs: Vec<f64> = got.iter().zip(want).map(|(a, b)| f64::from(a - b).abs() / scale).collect();
    let rms = ms(&mut errs.iter().copied()).sqrt();
    let max = errs.iter().fold(0.0f64, |m, &e| m.max(e));
    assert!(rms <= tol.rms && max <= tol.max, "{what}: rms error {rms:e}, max {max:e} of rms");
    rms
}

/// Says where CI's log shows it (the stderr handle, which the test harness does not capture as
/// it captures `eprintln!`) that a test's bf16 case did not run on this CPU.
pub fn not_run(what: &str) {
    use std::io::Write;
    let _ = std::io::stderr().write_all(format!("NOT RUN: {what}: this CPU has no bf16 kernel\n").as_bytes());
}
