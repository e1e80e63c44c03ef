//! Oracle: the same MLP forward and backward computed by candle's autograd must agree with the
//! engine to ~1e-5 relative, at the hot shape of coadapt (3×200 ReLU, batch 256), with and
//! without per-sample dropout masks; and at `Precision::Bf16` within bf16's error bounds for
//! these shapes ([`OUTPUT`], [`GRADIENT`]: the ones tests/bf16.rs derives against the fp32 path).

mod common;

use candle_core::{Device, Tensor, Var};
use coadapt_nn::{DropoutMasks, DropoutSpec, Matrix, Mlp, MlpSpec, Precision, bf16_kernel};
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

/// How a result is compared with candle's: to a relative tolerance (fp32), or within bf16's
/// bounds of the rms, the output's and the gradients' own.
#[derive(Clone, Copy)]
enum Bound {
    Relative(f32),
    Bf16,
}

impl Bound {
    fn check(self, what: &str, got: &[f32], want: &[f32], gradient: bool) {
        match self {
            Self::Relative(tol) => assert_close(what, got, want, tol),
            Self::Bf16 => {
                assert_bf16_close(what, got, want, if gradient { &GRADIENT } else { &OUTPUT });
            }
        }
    }
}

fn check_against_candle(net: &Mlp, rows: usize, masks: Option<&DropoutMasks>, seed: u64, bound: Bound) {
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

    bound.check("output", &tape.output().data, &flat(&h), false);
    for (l, (w, b)) in params.iter().enumerate() {
        bound.check(&format!("layer {l} weight grad"), &grads.layers[l].weight.data, &flat(store.get(w).unwrap()), true);
        bound.check(&format!("layer {l} bias grad"), &grads.layers[l].bias, &flat(store.get(b).unwrap()), true);
    }
    bound.check("input grad", &grad_x.data, &flat(store.get(&xv).unwrap()), true);
}

fn q_net(seed: u64) -> Mlp {
    Mlp::new(&MlpSpec::rlkit(29, vec![200; 3], 1), &mut rng(seed))
}

#[test]
fn mlp_forward_and_backward_agree_with_candle() {
    check_against_candle(&q_net(1), 256, None, 2, Bound::Relative(1e-5));
}

#[test]
fn bf16_forward_and_backward_agree_with_candle_within_bf16_tolerance() {
    if bf16_kernel().is_none() {
        return not_run("the bf16 oracle against candle");
    }
    let net = q_net(1).with_precision(Precision::Bf16);
    check_against_candle(&net, 256, None, 2, Bound::Bf16);
}

#[test]
fn mlp_with_per_sample_dropout_agrees_with_candle() {
    let net = Mlp::new(&MlpSpec { last_init: 1e-3, ..MlpSpec::rlkit(23, vec![200; 3], 12) }, &mut rng(3));
    let masks = DropoutMasks::sample(&DropoutSpec { p: 0.1, last_hidden: true }, &net, 256, &mut rng(4));
    check_against_candle(&net, 256, Some(&masks), 5, Bound::Relative(1e-5));
}

#[test]
fn mlp_with_grouped_dropout_agrees_with_candle() {
    let net = q_net(6);
    let masks = DropoutMasks::sample(&DropoutSpec { p: 0.3, last_hidden: false }, &net, 8, &mut rng(7));
    check_against_candle(&net, 256, Some(&masks), 8, Bound::Relative(1e-5));
}
