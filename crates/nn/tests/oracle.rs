//! Oracle: the same MLP forward and backward computed by candle's autograd must agree with the
//! engine to ~1e-5 relative, at the hot shape of coadapt (3×200 ReLU, batch 256), with and
//! without per-sample dropout masks; and to [`BF16_TOL`] at `Precision::Bf16` (tests/bf16.rs
//! holds bf16 to tighter, per-result bounds against the fp32 path).

mod common;

use candle_core::{Device, Tensor, Var};
use coadapt_nn::{DropoutMasks, DropoutSpec, Matrix, Mlp, MlpSpec, Precision};
use common::*;

fn tensor(m: &Matrix) -> Tensor {
    Tensor::from_vec(m.data.clone(), (m.rows, m.cols), &Device::Cpu).unwrap()
}

fn flat(t: &Tensor) -> Vec<f32> {
    t.flatten_all().unwrap().to_vec1::<f32>().unwrap()
}

/// The mask of layer `l`, expanded to one row per batch row.
fn expanded_mask(masks: &DropoutMasks, l: usize, rows: usize) -> Option<Tensor> {
    let m = masks.layer(l)?;
    let group_rows = rows / masks.groups();
    let data: Vec<f32> = (0..rows).flat_map(|r| m.row(r / group_rows).to_vec()).collect();
    Some(Tensor::from_vec(data, (rows, m.cols), &Device::Cpu).unwrap())
}

/// `max |a - b| <= tol * max |b|`, with a readable message.
fn assert_close(what: &str, a: &[f32], b: &[f32], tol: f32) {
    assert_eq!(a.len(), b.len(), "{what}: lengths differ");
    let scale = b.iter().fold(0.0f32, |s, v| s.max(v.abs()));
    let err = a.iter().zip(b).fold(0.0f32, |e, (x, y)| e.max((x - y).abs()));
    assert!(scale > 0.0, "{what}: oracle is all zeros; the comparison would be vacuous");
    assert!(err <= tol * scale, "{what}: max error {err:e} vs scale {scale:e}");
}

/// Largest error allowed at bf16, relative to the largest value of each result. tests/bf16.rs
/// derives the bounds: ≤ 2e-2 of the rms for the output, but up to 1 rms for one gradient
/// element where a ReLU flips; the largest value of a result is ≥ 2 rms at these sizes.
const BF16_TOL: f32 = 0.5;

fn check_against_candle(net: &Mlp, rows: usize, masks: Option<&DropoutMasks>, seed: u64, tol: f32) {
    let EnginePass { x, g, tape, grads, grad_x } = engine_pass(net, rows, masks, seed);

    let xv = Var::from_tensor(&tensor(&x)).unwrap();
    let params: Vec<(Var, Var)> = net
        .layers()
        .iter()
        .map(|l| {
            let w = Var::from_tensor(&tensor(&l.weight)).unwrap();
            let b = Var::from_tensor(&Tensor::new(l.bias.as_slice(), &Device::Cpu).unwrap()).unwrap();
            (w, b)
        })
        .collect();
    let mut h = xv.as_tensor().clone();
    for (l, (w, b)) in params.iter().enumerate() {
        h = h.matmul(&w.as_tensor().t().unwrap()).unwrap().broadcast_add(b.as_tensor()).unwrap();
        if l + 1 < params.len() {
            h = h.relu().unwrap();
            if let Some(m) = masks.and_then(|m| expanded_mask(m, l, rows)) {
                h = (h * m).unwrap();
            }
        }
    }
    let loss = (&h * tensor(&g)).unwrap().sum_all().unwrap();
    let store = loss.backward().unwrap();

    assert_close("output", &tape.output().data, &flat(&h), tol);
    for (l, (w, b)) in params.iter().enumerate() {
        assert_close(&format!("layer {l} weight grad"), &grads.layers[l].weight.data, &flat(store.get(w).unwrap()), tol);
        assert_close(&format!("layer {l} bias grad"), &grads.layers[l].bias, &flat(store.get(b).unwrap()), tol);
    }
    assert_close("input grad", &grad_x.data, &flat(store.get(&xv).unwrap()), tol);
}

fn q_net(seed: u64) -> Mlp {
    Mlp::new(&MlpSpec::rlkit(29, vec![200; 3], 1), &mut rng(seed))
}

#[test]
fn mlp_forward_and_backward_agree_with_candle() {
    check_against_candle(&q_net(1), 256, None, 2, 1e-5);
}

#[test]
fn bf16_forward_and_backward_agree_with_candle_within_bf16_tolerance() {
    let net = q_net(1).with_precision(Precision::Bf16);
    check_against_candle(&net, 256, None, 2, BF16_TOL);
}

#[test]
fn mlp_with_per_sample_dropout_agrees_with_candle() {
    let net = Mlp::new(&MlpSpec { last_init: 1e-3, ..MlpSpec::rlkit(23, vec![200; 3], 12) }, &mut rng(3));
    let masks = DropoutMasks::sample(&DropoutSpec { p: 0.1, last_hidden: true }, &net, 256, &mut rng(4));
    check_against_candle(&net, 256, Some(&masks), 5, 1e-5);
}

#[test]
fn mlp_with_grouped_dropout_agrees_with_candle() {
    let net = q_net(6);
    let masks = DropoutMasks::sample(&DropoutSpec { p: 0.3, last_hidden: false }, &net, 8, &mut rng(7));
    check_against_candle(&net, 256, Some(&masks), 8, 1e-5);
}
