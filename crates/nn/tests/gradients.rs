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

/// Compares the engine's gradients of `L = sum(out ⊙ G)` with f64 central differences.
fn check_gradients(net: &Mlp, rows: usize, masks: Option<&DropoutMasks>, seed: u64) {
    let EnginePass { x, g, tape, grads, grad_x } = engine_pass(net, rows, masks, seed);

    let p = params64(net);
    let x64 = rows64(&x);
    let loss = |p: &Params64, x: &[Vec<f64>]| weighted_sum(&forward64(p, x, masks), &g);

    assert_matches_reference(tape.output(), &forward64(&p, &x64, masks));

    let mut max_err = 0.0f64;
    let mut max_grad = 0.0f64;
    let mut compare = |analytic: f32, numeric: f64| {
        max_err = max_err.max((f64::from(analytic) - numeric).abs());
        max_grad = max_grad.max(numeric.abs());
    };
    param_differences(&grads, &p, |q| loss(q, &x64), |_, analytic, numeric| compare(analytic, numeric));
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

/// `backward_input` must give the same input gradient as `backward`, and no parameter gradient.
fn check_input_only(net: &Mlp, rows: usize, masks: Option<&DropoutMasks>, seed: u64) {
    let mut r = rng(seed);
    let x = random_matrix(rows, net.input_dim(), 1.0, &mut r);
    let g = random_matrix(rows, net.output_dim(), 1.0, &mut r);
    let mut tape = Tape::new();
    net.forward(&x, masks, &mut tape);
    let mut full = Matrix::default();
    net.backward(&tape, &g, &mut Grads::zeros_like(net), Some(&mut full));
    let mut only = Matrix::default();
    net.backward_input(&mut tape, &g, &mut only);
    assert_eq!(only, full);
    // The tape is still valid for a full backward afterwards.
    let mut again = Matrix::default();
    net.backward(&tape, &g, &mut Grads::zeros_like(net), Some(&mut again));
    assert_eq!(again, full);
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

#[test]
fn backward_input_equals_the_input_gradient_of_backward() {
    let net = small_net(6, &[9, 8, 7], 2, 7);
    check_input_only(&net, 5, None, 16);
    let masks = DropoutMasks::sample(&DropoutSpec { p: 0.4, last_hidden: true }, &net, 5, &mut rng(70));
    check_input_only(&net, 5, Some(&masks), 17);
}

#[test]
fn backward_accumulates_over_calls() {
    let net = small_net(4, &[6, 5], 3, 8);
    let mut r = rng(18);
    let x = random_matrix(4, 4, 1.0, &mut r);
    let g = random_matrix(4, 3, 1.0, &mut r);
    let mut tape = Tape::new();
    net.forward(&x, None, &mut tape);
    let (mut once, mut twice) = (Grads::zeros_like(&net), Grads::zeros_like(&net));
    net.backward(&tape, &g, &mut once, None);
    net.backward(&tape, &g, &mut twice, None);
    net.backward(&tape, &g, &mut twice, None);
    twice.scale(0.5);
    // Equal up to f32 rounding: biases are summed row by row into what is already there.
    for (a, b) in once.layers.iter().zip(&twice.layers) {
        for (x, y) in a.weight.data.iter().chain(&a.bias).zip(b.weight.data.iter().chain(&b.bias)) {
            assert!((x - y).abs() <= 1e-6 * x.abs().max(1e-3), "two accumulated passes, halved: {y} vs one pass {x}");
        }
    }
    twice.zero();
    assert!(twice.layers.iter().all(|l| l.weight.data.iter().chain(&l.bias).all(|&v| v == 0.0)));
}

#[test]
fn clamp_limits_every_gradient_elementwise() {
    let net = small_net(3, &[4], 2, 9);
    let mut grads = Grads::zeros_like(&net);
    let values = [-3.0, -1.0, -0.5, 0.0, 0.25, 1.0, 7.0];
    for (i, v) in grads.layers[0].weight.data.iter_mut().enumerate() {
        *v = values[i % values.len()];
    }
    grads.clamp(1.0);
    for (i, v) in grads.layers[0].weight.data.iter().enumerate() {
        assert_eq!(*v, values[i % values.len()].clamp(-1.0, 1.0));
    }
}
