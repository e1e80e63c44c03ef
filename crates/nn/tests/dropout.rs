//! Monte-Carlo dropout masks: exact ones at p = 0, keep rate, inverted scale, sharing within a
//! group, independence across groups and layers, determinism.

mod common;

use coadapt_nn::{DropoutMasks, DropoutRates, DropoutSpec, Matrix, Mlp, MlpSpec, Tape};
use coadapt_params::Check;
use common::*;

fn net() -> Mlp {
    Mlp::new(&MlpSpec::rlkit(6, vec![200; 3], 2), &mut rng(1))
}

#[test]
fn p_zero_masks_are_exactly_one_and_change_nothing() {
    let net = net();
    let masks = DropoutMasks::sample(&DropoutSpec { p: 0.0, last_hidden: true }, &net, 4, &mut rng(2));
    for l in 0..3 {
        assert!(masks.layer(l).unwrap().data.iter().all(|&m| m == 1.0));
    }
    let x = random_matrix(8, 6, 1.0, &mut rng(3));
    let (mut a, mut b) = (Tape::new(), Tape::new());
    assert_eq!(net.forward(&x, Some(&masks), &mut a), net.forward(&x, None, &mut b));
}

#[test]
fn keep_rate_and_inverted_scale() {
    let net = net();
    let p = 0.3f32;
    let masks = DropoutMasks::sample(&DropoutSpec { p, last_hidden: true }, &net, 500, &mut rng(4));
    let scale = 1.0 / (1.0 - p);
    assert_eq!(masks.layer_scale(0), scale);
    let values: Vec<f32> = (0..3).flat_map(|l| masks.layer(l).unwrap().data.clone()).collect();
    assert!(values.iter().all(|&m| m == 0.0 || m == scale), "mask values are 0 or 1/(1-p)");
    let n = values.len() as f64;
    let kept = values.iter().filter(|&&m| m != 0.0).count() as f64 / n;
    let sd = (0.3 * 0.7 / n).sqrt();
    assert!((kept - 0.7).abs() < 6.0 * sd, "keep rate {kept}");
    let mean = values.iter().map(|&m| f64::from(m)).sum::<f64>() / n;
    assert!((mean - 1.0).abs() < 6.0 * sd / 0.7, "inverted dropout keeps the mean: {mean}");
}

#[test]
fn last_hidden_false_leaves_the_last_hidden_layer_without_mask() {
    let masks = DropoutMasks::sample(&DropoutSpec { p: 0.5, last_hidden: false }, &net(), 2, &mut rng(5));
    assert_eq!(masks.layer_count(), 3);
    assert!(masks.layer(0).is_some() && masks.layer(1).is_some());
    assert!(masks.layer(2).is_none());
}

#[test]
fn one_mask_per_group_shared_by_its_rows_independent_across_groups() {
    let net = net();
    let groups = 4;
    let masks = DropoutMasks::sample(&DropoutSpec { p: 0.5, last_hidden: true }, &net, groups, &mut rng(6));
    // The same state repeated: rows of one group must agree, rows of different groups differ.
    let state = random_matrix(1, 6, 1.0, &mut rng(7));
    let x = Matrix::from_vec(12, 6, state.data.repeat(12));
    let mut tape = Tape::new();
    let out = net.forward(&x, Some(&masks), &mut tape).clone();
    for g in 0..groups {
        for r in 1..3 {
            assert_eq!(out.row(3 * g), out.row(3 * g + r), "rows of group {g} must share a mask");
        }
    }
    for g in 1..groups {
        assert_ne!(out.row(0), out.row(3 * g), "groups 0 and {g} must use different masks");
    }
    for l in 0..3 {
        assert_eq!(masks.layer(l).unwrap().rows, groups, "layer {l}: one mask row per group");
    }
}

#[test]
fn masks_of_different_groups_and_layers_are_uncorrelated() {
    let net = net();
    let masks = DropoutMasks::sample(&DropoutSpec { p: 0.5, last_hidden: true }, &net, 2, &mut rng(8));
    let a = masks.layer(0).unwrap();
    let b = masks.layer(1).unwrap();
    let pairs: [(&[f32], &[f32]); 3] = [(a.row(0), a.row(1)), (a.row(0), b.row(0)), (a.row(1), b.row(1))];
    for (x, y) in pairs {
        let agree = x.iter().zip(y).filter(|(u, v)| u == v).count() as f64 / x.len() as f64;
        // Independent fair coins agree half the time; 200 units -> sd 0.035.
        assert!((agree - 0.5).abs() < 0.25, "masks agree on {agree} of units");
    }
}

#[test]
fn same_seed_gives_the_same_masks_and_resample_reuses_them() {
    let net = net();
    let spec = DropoutSpec { p: 0.2, last_hidden: true };
    let a = DropoutMasks::sample(&spec, &net, 3, &mut rng(9));
    let mut b = DropoutMasks::sample(&spec, &net, 7, &mut rng(1));
    b.resample(&spec, &net, 3, &mut rng(9));
    for l in 0..3 {
        assert_eq!(a.layer(l), b.layer(l));
    }
    let c = DropoutMasks::sample(&spec, &net, 3, &mut rng(10));
    assert_ne!(a.layer(0), c.layer(0));
}

#[test]
fn spec_check_rejects_p_outside_unit_interval() {
    for p in [1.0, 1.5, -0.1, f32::NAN] {
        let err = DropoutSpec { p, last_hidden: true }.check().expect_err("p outside [0, 1)");
        assert_eq!(err.field, "dropout.p", "p = {p}");
    }
    assert!(DropoutSpec { p: 0.99, last_hidden: false }.check().is_ok());
}

/// Per-layer rates equal to a uniform p draw exactly the masks of that uniform p (so Q′'s
/// fixed-p runs are unchanged by the per-layer path); `None` leaves a layer unmasked.
#[test]
fn per_layer_rates_draw_the_uniform_masks_exactly() {
    let net = net();
    let spec = DropoutSpec { p: 0.25, last_hidden: false };
    let uniform = DropoutMasks::sample(&spec, &net, 7, &mut rng(20));
    let same = DropoutRates::PerLayer(vec![Some(0.25), Some(0.25), None]);
    let per_layer = DropoutMasks::sample_rates(&same, &net, 7, &mut rng(20));
    for l in 0..3 {
        assert_eq!(uniform.layer(l), per_layer.layer(l), "layer {l}");
        assert_eq!(uniform.layer_scale(l), per_layer.layer_scale(l), "layer {l}");
    }
    assert!(per_layer.layer(2).is_none());
    assert_eq!(per_layer.layer_scale(2), 1.0);
    let wrong = DropoutRates::PerLayer(vec![Some(0.25), Some(1.0), None]);
    assert_eq!(wrong.invalid(), Some(1.0));
    assert!(!DropoutRates::PerLayer(vec![Some(0.1)]).fits(&net));
}
