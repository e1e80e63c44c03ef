//! rlkit initialisation: bounds, moments, biases, last layer, determinism.

mod common;

use coadapt_nn::{Mlp, MlpSpec};
use coadapt_params::Check;
use common::*;

/// Checks that `values` look uniform in `±bound`: inside it, reaching near it, mean ~0 and
/// variance ~bound²/3 (tolerances are ~6 standard errors for these sample sizes).
fn assert_uniform(what: &str, values: &[f32], bound: f32) {
    let n = values.len() as f64;
    let b = f64::from(bound);
    assert!(values.iter().all(|v| v.abs() <= bound), "{what}: value outside ±{bound}");
    let max = values.iter().fold(0.0f32, |m, v| m.max(v.abs()));
    assert!(f64::from(max) > b * (1.0 - 20.0 / n), "{what}: max |v| = {max}, bound {bound}");
    let mean = values.iter().map(|&v| f64::from(v)).sum::<f64>() / n;
    let var = values.iter().map(|&v| (f64::from(v) - mean).powi(2)).sum::<f64>() / n;
    assert!(mean.abs() < 6.0 * b / (3.0 * n).sqrt(), "{what}: mean {mean}");
    assert!((var / (b * b / 3.0) - 1.0).abs() < 6.0 * (0.8 / n).sqrt(), "{what}: variance {var}");
}

#[test]
fn q_net_initialises_as_rlkit() {
    let net = Mlp::new(&MlpSpec::rlkit(29, vec![200; 3], 1), &mut rng(1));
    assert_eq!(net.layers().len(), 4);
    assert_eq!((net.input_dim(), net.output_dim(), net.hidden_dims()), (29, 1, vec![200; 3]));
    for l in 0..3 {
        // rlkit's fanin_init takes fan = weight.size(0) = the layer's output width.
        assert_uniform(&format!("fc{l}.weight"), &net.layers()[l].weight.data, 1.0 / 200f32.sqrt());
        assert!(net.layers()[l].bias.iter().all(|&b| b == 0.1), "fc{l}.bias must be 0.1");
    }
    let last = &net.layers()[3];
    assert_eq!(last.weight.shape(), [1, 200]);
    assert_uniform("last_fc.weight", &last.weight.data, 3e-3);
    assert!(last.bias[0].abs() <= 3e-3 && last.bias[0] != 0.0, "last_fc.bias uniform in ±3e-3");
}

#[test]
fn policy_net_last_layer_uses_its_own_bound() {
    let spec = MlpSpec { last_init: 1e-3, ..MlpSpec::rlkit(23, vec![200; 3], 12) };
    let net = Mlp::new(&spec, &mut rng(2));
    let last = &net.layers()[3];
    let all: Vec<f32> = last.weight.data.iter().chain(&last.bias).copied().collect();
    assert_uniform("policy last layer", &all, 1e-3);
}

#[test]
fn same_seed_gives_the_same_net_and_another_seed_does_not() {
    let spec = MlpSpec::rlkit(7, vec![16, 16], 3);
    assert_eq!(Mlp::new(&spec, &mut rng(9)), Mlp::new(&spec, &mut rng(9)));
    assert_ne!(Mlp::new(&spec, &mut rng(9)), Mlp::new(&spec, &mut rng(10)));
}

#[test]
fn spec_check_names_the_bad_field() {
    let ok = MlpSpec::rlkit(3, vec![4], 1);
    assert!(ok.validate().is_ok());
    let field = |s: MlpSpec| s.check().expect_err("expected Invalid").field;
    assert_eq!(field(MlpSpec { input: 0, ..ok.clone() }), "mlp.input");
    assert_eq!(field(MlpSpec { output: 0, ..ok.clone() }), "mlp.output");
    assert_eq!(field(MlpSpec { hidden: vec![4, 0], ..ok.clone() }), "mlp.hidden");
    assert_eq!(field(MlpSpec { last_init: -1.0, ..ok.clone() }), "mlp.last_init");
    assert_eq!(field(MlpSpec { hidden_bias: f32::NAN, ..ok }), "mlp.hidden_bias");
}
