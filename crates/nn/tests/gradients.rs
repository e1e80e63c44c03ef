//! Finite-difference checks of `Mlp::backward`: parameter and input gradients, with and without
//! dropout masks (per-sample, grouped, shared), on small nets.
//!
//! The loss is `L = sum(out ⊙ G)` for a random `G`, so `d L / d out = G`. Finite differences are
//! taken on an independent f64 re-implementation of the forward pass (`common::forward64`) at the
//! net's f32 parameters, with central steps of 1e-6: truncation and rounding errors are then
//! ~1e-10, far below the f32 error of the engine's analytic gradient (~1e-6 relative), so the
//! tolerance (1e-4 of the gradient scale) checks the maths, not the noise.

mod common;

use coadapt_nn::{DropoutMasks, DropoutSpec, Grads, Matrix, Mlp, Tape};
use common::*;

const STEP: f64 = 1e-6;

/// Compares the engine's gradients of `L = sum(out ⊙ G)` with f64 central differences.
fn check_gradients(net: &Mlp, rows: usize, masks: Option<&DropoutMasks>, seed: u64) {
    let mut r = rng(seed);
    let x = random_matrix(rows, net.input_dim(), 1.0, &mut r);
    let g = random_matrix(rows, net.output_dim(), 1.0, &mut r);
    let mut tape = Tape::new();
    let mut grads = Grads::zeros_like(net);
    let mut grad_x = Matrix::default();
    net.forward(&x, masks, &mut tape);
    net.backward(&tape, &g, &mut grads, Some(&mut grad_x));

    let p = params64(net);
    let x64 = rows64(&x);
    let loss = |p: &Params64, x: &[Vec<f64>]| weighted_sum(&forward64(p, x, masks), &g);

    // The reference forward must agree with the engine's before its differences mean anything.
    let out64 = forward64(&p, &x64, masks);
    for (a, b) in tape.output().data.iter().zip(out64.iter().flatten()) {
        assert!((f64::from(*a) - b).abs() < 1e-5 * (1.0 + b.abs()), "forward {a} vs reference {b}");
    }

    let mut max_err = 0.0f64;
    let mut max_grad = 0.0f64;
    let mut compare = |analytic: f32, numeric: f64| {
        max_err = max_err.max((f64::from(analytic) - numeric).abs());
        max_grad = max_grad.max(numeric.abs());
    };
    for (l, layer) in grads.layers.iter().enumerate() {
        for o in 0..layer.weight.rows {
            for i in 0..layer.weight.cols {
                let numeric = central_difference(|h| {
                    let mut q = p.clone();
                    q[l].0[o][i] += h;
                    loss(&q, &x64)
                });
                compare(layer.weight.row(o)[i], numeric);
            }
            let numeric = central_difference(|h| {
                let mut q = p.clone();
                q[l].1[o] += h;
                loss(&q, &x64)
            });
            compare(layer.bias[o], numeric);
        }
    }
    for rr in 0..rows {
        for c in 0..net.input_dim() {
            let numeric = central_difference(|h| {
                let mut xs = x64.clone();
                xs[rr][c] += h;
                loss(&p, &xs)
            });
            compare(grad_x.row(rr)[c], numeric);
        }
    }
    assert!(max_grad > 1e-3, "gradients vanished; the check would be vacuous");
    assert!(max_err < 1e-4 * max_grad, "max |analytic - numeric| = {max_err:e}, gradient scale {max_grad:e}");
}

fn central_difference(f: impl Fn(f64) -> f64) -> f64 {
    (f(STEP) - f(-STEP)) / (2.0 * STEP)
}

#[test]
fn backward_matches_finite_differences_without_dropout() {
    check_gradients(&small_net(5, &[7, 6, 4], 3, 1), 6, None, 10);
}

#[test]
fn backward_matches_finite_differences_single_hidden_layer_and_one_output() {
    check_gradients(&small_net(3, &[9], 1, 2), 5, None, 11);
}

#[test]
fn backward_matches_finite_differences_linear_net() {
    check_gradients(&small_net(4, &[], 2, 3), 3, None, 12);
}

#[test]
fn backward_matches_finite_differences_with_per_sample_masks() {
    let net = small_net(5, &[8, 8, 6], 2, 4);
    let spec = DropoutSpec { p: 0.3, last_hidden: true };
    let masks = DropoutMasks::sample(&spec, &net, 6, &mut rng(40));
    check_gradients(&net, 6, Some(&masks), 13);
}

#[test]
fn backward_matches_finite_differences_with_grouped_masks_and_plain_last_layer() {
    let net = small_net(4, &[8, 7, 6], 3, 5);
    let spec = DropoutSpec { p: 0.5, last_hidden: false };
    let masks = DropoutMasks::sample(&spec, &net, 3, &mut rng(50));
    check_gradients(&net, 9, Some(&masks), 14);
}

#[test]
fn backward_matches_finite_differences_with_one_shared_mask() {
    let net = small_net(4, &[10, 10], 2, 6);
    let spec = DropoutSpec { p: 0.2, last_hidden: true };
    let masks = DropoutMasks::sample(&spec, &net, 1, &mut rng(60));
    check_gradients(&net, 7, Some(&masks), 15);
}
