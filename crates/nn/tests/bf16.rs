//! `Precision::Bf16`: every product in bf16 stays within a bf16 tolerance of the fp32 path
//! (tests/oracle.rs checks the same against candle), inference is bit-identical to training's
//! forward and independent of the thread count, and fp32 nets are untouched.
//!
//! The tolerances ([`OUTPUT`], [`GRADIENT`] in tests/common), relative to the fp32 result's rms. bf16 keeps 8 significant bits, so rounding
//! an operand moves it by at most 2⁻⁹ ≈ 2e-3 relative (rms ≈ 1.1e-3); the products accumulate
//! in fp32, which adds nothing visible (src/gemm.rs checks that to 1e-6). Both operands of each
//! of the 3 bf16 layers are rounded, so the output errs by ≈ 2e-3 rms on average and ≈ 1e-2 at
//! the largest of 256 values: [`OUTPUT`] allows 5e-3 and 2e-2 (measured: 1.4e-3, 5.7e-3).
//! Gradients err more, and unevenly: a hidden unit whose pre-activation lies within the
//! forward's error of 0 switches its ReLU on or off, which adds or drops that unit's whole
//! share of the gradient. Such flips are rare but each costs O(1) of an element, and backward
//! compounds them layer by layer, so gradients are held to the norm of their error, ≤ 1e-1 of
//! the reference's (measured ≤ 4.2e-2), and to ≤ 1 rms for any one element (measured ≤ 0.58).
//! A wrong layout or an fp32 value read as bf16 errs by O(1) of the norm.

mod common;

use coadapt_nn::{
    Adam, DropoutMasks, DropoutSpec, Grads, Matrix, Mlp, MlpSpec, Precision, Tape, bf16_kernel, from_safetensors_bytes,
    to_safetensors_bytes,
};
use common::*;

/// Output, every parameter gradient and the input gradient of one forward and backward.
fn pass(net: &Mlp, x: &Matrix, g: &Matrix, masks: Option<&DropoutMasks>) -> Vec<(String, Vec<f32>)> {
    let (mut tape, mut grads, mut grad_x) = (Tape::new(), Grads::zeros_like(net), Matrix::default());
    let out = net.forward(x, masks, &mut tape).data.clone();
    net.backward(&tape, g, &mut grads, Some(&mut grad_x));
    let mut all = vec![("output".to_owned(), out), ("input grad".to_owned(), grad_x.data)];
    for (l, layer) in grads.layers.iter().enumerate() {
        all.push((format!("layer {l} weight grad"), layer.weight.data.clone()));
        all.push((format!("layer {l} bias grad"), layer.bias.clone()));
    }
    all
}

fn check_against_fp32(net: &Mlp, masks: Option<&DropoutMasks>, seed: u64) {
    let mut r = rng(seed);
    let x = random_matrix(256, net.input_dim(), 1.0, &mut r);
    let g = random_matrix(256, net.output_dim(), 1.0, &mut r);
    let reference = pass(net, &x, &g, masks);
    let bf16 = pass(&net.clone().with_precision(Precision::Bf16), &x, &g, masks);
    let mut total = 0.0;
    for (i, ((what, got), (_, want))) in bf16.iter().zip(&reference).enumerate() {
        total += assert_bf16_close(what, got, want, if i == 0 { &OUTPUT } else { &GRADIENT });
    }
    if bf16_kernel().is_some() {
        assert!(total > 0.0, "bf16 gave the fp32 results exactly: it did not run");
    } else {
        assert_eq!(bf16, reference, "without a bf16 kernel, Bf16 must be the fp32 path exactly");
    }
}

#[test]
fn q_net_forward_and_backward_stay_within_bf16_tolerance_of_fp32() {
    check_against_fp32(&Mlp::new(&MlpSpec::rlkit(29, vec![200; 3], 1), &mut rng(1)), None, 2);
}

#[test]
fn policy_with_per_sample_dropout_stays_within_bf16_tolerance_of_fp32() {
    let net = small_net(23, &[200, 200, 200], 12, 3);
    let spec = DropoutSpec { p: 0.1, last_hidden: true };
    let masks = DropoutMasks::sample(&spec, &net, 256, &mut rng(4));
    check_against_fp32(&net, Some(&masks), 5);
}

#[test]
fn precision_is_an_engine_setting_kept_by_copies_and_out_of_the_parameters() {
    let net = small_net(29, &[64, 64], 1, 6);
    let bf16 = net.clone().with_precision(Precision::Bf16);
    assert_eq!(bf16.layers(), net.layers());
    assert_eq!(net.precision(), Precision::F32);
    let expected = if bf16_kernel() == Some(coadapt_nn::Bf16Kernel::Amx) { Precision::Bf16 } else { Precision::F32 };
    assert_eq!(net.clone().with_precision(Precision::Auto).precision(), expected);
    // copy_from takes the parameters only: the destination keeps its own precision.
    let mut dst = small_net(29, &[64, 64], 1, 7).with_precision(Precision::Bf16);
    dst.copy_from(&net);
    assert_eq!(dst, bf16);
}

#[test]
fn bf16_inference_matches_forward_and_is_bit_identical_on_any_thread_count() {
    let net = small_net(29, &[200, 200, 200], 3, 8).with_precision(Precision::Bf16);
    let spec = DropoutSpec { p: 0.2, last_hidden: false };
    for rows in [1, 7, 1300, 2 * coadapt_nn::PAR_MIN_ROWS + 3] {
        let x = random_matrix(rows, 29, 1.0, &mut rng(rows as u64));
        let masks = DropoutMasks::sample(&spec, &net, 1, &mut rng(9));
        let mut tape = Tape::new();
        let forward = net.forward(&x, Some(&masks), &mut tape).clone();
        let (mut out, mut scratch) = (Matrix::default(), Tape::new());
        net.predict(&x, Some(&masks), &mut out, &mut scratch);
        // The bf16 layers give the same bits in blocks; the fp32 output layer (3 wide) may
        // round differently for another row count, as at fp32 (tests/predict.rs).
        for (a, b) in out.data.iter().zip(&forward.data) {
            assert!((a - b).abs() <= 1e-6 * (1.0 + b.abs()), "predict, {rows} rows: {a} vs {b}");
        }
        for threads in [1, 2, 3] {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
            let mut par = Matrix::default();
            pool.install(|| net.predict_par(&x, Some(&masks), &mut par, &mut Tape::new()));
            assert!(par == out, "predict_par, {rows} rows, {threads} threads");
        }
    }
}

/// A net keeps its weights packed between weight changes, so every way of changing them must
/// mark the packing stale: after each change, one forward and backward give the bits of a net
/// built from the same parameters that never packed anything. A change that kept stale packed
/// weights would give the results of the old weights (far outside any rounding).
#[test]
fn every_weight_change_reaches_the_next_pass_at_bf16() {
    let mut net = small_net(29, &[64, 64], 3, 10).with_precision(Precision::Bf16);
    let other = small_net(29, &[64, 64], 3, 11);
    let mut r = rng(12);
    let (x, g) = (random_matrix(32, 29, 1.0, &mut r), random_matrix(32, 3, 1.0, &mut r));
    let unpacked = |net: &Mlp| Mlp::from_layers(net.layers().to_vec()).with_precision(net.precision());
    let check = |net: &mut Mlp, change: &str, f: &dyn Fn(&mut Mlp)| {
        let before = pass(net, &x, &g, None);
        f(net);
        let after = pass(net, &x, &g, None);
        assert!(after == pass(&unpacked(net), &x, &g, None), "{change}: the next pass used stale operands");
        assert!(after != before, "{change}: the check would be vacuous, nothing changed");
    };
    check(&mut net, "layers_mut", &|n| n.layers_mut()[1].weight.data[5] += 0.5);
    check(&mut net, "copy_from", &|n| n.copy_from(&other));
    check(&mut net, "soft_update_from", &|n| n.soft_update_from(&small_net(29, &[64, 64], 3, 13), 0.5));
    let bytes = to_safetensors_bytes(&small_net(29, &[64, 64], 3, 14).named_tensors("q")).unwrap();
    check(&mut net, "load_named", &|n| n.load_named("q", &from_safetensors_bytes(&bytes).unwrap()).unwrap());
    check(&mut net, "Adam::step", &|n| {
        let mut grads = Grads::zeros_like(n);
        let mut tape = Tape::new();
        n.forward(&x, None, &mut tape);
        n.backward(&tape, &g, &mut grads, None);
        Adam::new(n, 1e-2).step(n, &grads);
    });
    if bf16_kernel().is_some() {
        check(&mut net, "set_precision", &|n| n.set_precision(Precision::F32));
    }
}
