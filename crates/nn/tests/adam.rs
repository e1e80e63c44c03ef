//! Adam against hand-computed steps of torch's formulas, reset, and checkpoint round-trips.

mod common;

use coadapt_nn::{Adam, FlatAdam, Grads, Mlp, NnError, from_safetensors_bytes, to_safetensors_bytes};
use common::*;

/// Two steps of torch's Adam, written out in f64 for one parameter.
fn adam_by_hand(p0: f64, g: [f64; 2], lr: f64) -> f64 {
    let (b1, b2, eps) = (0.9, 0.999, 1e-8);
    let (mut p, mut m, mut v) = (p0, 0.0, 0.0);
    for (t, g) in g.iter().enumerate() {
        let t = (t + 1) as i32;
        m = b1 * m + (1.0 - b1) * g;
        v = b2 * v + (1.0 - b2) * g * g;
        let m_hat = m / (1.0 - b1.powi(t));
        let v_hat = v / (1.0 - b2.powi(t));
        p -= lr * m_hat / (v_hat.sqrt() + eps);
    }
    p
}

/// Fills the gradients with distinct values spanning several magnitudes and both signs.
fn set_grads(grads: &mut Grads, step: usize) {
    let mut k = 0;
    for layer in &mut grads.layers {
        for v in layer.weight.data.iter_mut().chain(layer.bias.iter_mut()) {
            k += 1;
            *v = ((k * 7 + step * 3) % 11) as f32 * 10f32.powi((k % 5) as i32 - 3) * if k % 2 == 0 { 1.0 } else { -1.0 };
        }
    }
}

fn values(net: &Mlp) -> Vec<f32> {
    net.layers().iter().flat_map(|l| l.weight.data.iter().chain(&l.bias).copied()).collect()
}

#[test]
fn two_adam_steps_match_hand_computed_formulas() {
    let mut net = small_net(3, &[4], 2, 1);
    let start = values(&net);
    let mut adam = Adam::new(&net, 3e-4);
    let mut g1 = Grads::zeros_like(&net);
    let mut g2 = Grads::zeros_like(&net);
    set_grads(&mut g1, 1);
    set_grads(&mut g2, 2);
    adam.step(&mut net, &g1);
    adam.step(&mut net, &g2);
    assert_eq!(adam.step_count(), 2);
    let g1v: Vec<f32> = values_of(&g1);
    let g2v: Vec<f32> = values_of(&g2);
    for (i, got) in values(&net).iter().enumerate() {
        let want = adam_by_hand(f64::from(start[i]), [f64::from(g1v[i]), f64::from(g2v[i])], 3e-4);
        // f32 parameters: one rounding of p (~6e-8 relative) plus the step's own error.
        let tol = 1e-7 * want.abs() + 1e-9;
        assert!((f64::from(*got) - want).abs() <= tol, "param {i}: {got} vs hand {want}");
        assert_ne!(*got, start[i], "param {i} did not move");
    }
}

fn values_of(g: &Grads) -> Vec<f32> {
    g.layers.iter().flat_map(|l| l.weight.data.iter().chain(&l.bias).copied()).collect()
}

#[test]
fn reset_makes_the_next_step_a_first_step() {
    let net0 = small_net(3, &[4], 2, 2);
    let mut grads = Grads::zeros_like(&net0);
    set_grads(&mut grads, 5);
    let mut fresh_net = net0.clone();
    Adam::new(&net0, 1e-3).step(&mut fresh_net, &grads);

    let mut net = net0.clone();
    let mut adam = Adam::new(&net, 1e-3);
    adam.step(&mut net, &grads);
    adam.step(&mut net, &grads);
    adam.reset();
    assert_eq!(adam.step_count(), 0);
    let mut reset_net = net0.clone();
    adam.step(&mut reset_net, &grads);
    assert_eq!(values(&reset_net), values(&fresh_net));
}

#[test]
fn adam_state_round_trips_through_safetensors_exactly() {
    let mut net = small_net(3, &[5, 4], 2, 3);
    let mut adam = Adam::new(&net, 3e-4);
    let mut grads = Grads::zeros_like(&net);
    for s in 0..3 {
        set_grads(&mut grads, s);
        adam.step(&mut net, &grads);
    }
    let bytes = to_safetensors_bytes(&adam.named_tensors("qf1_optimizer")).unwrap();
    let map = from_safetensors_bytes(&bytes).unwrap();
    assert!(map.contains_key("qf1_optimizer.exp_avg.fc0.weight"));
    assert!(map.contains_key("qf1_optimizer.exp_avg_sq.last_fc.bias"));
    let mut loaded = Adam::new(&net, 3e-4);
    loaded.load_named("qf1_optimizer", &map).unwrap();
    assert_eq!(loaded, adam);

    // Continuing from the loaded state is the same as continuing from the original.
    let (mut a, mut b) = (net.clone(), net.clone());
    adam.step(&mut a, &grads);
    loaded.step(&mut b, &grads);
    assert_eq!(a, b);
}

#[test]
fn adam_step_count_beyond_f32_precision_is_stored_exactly() {
    let net = small_net(2, &[], 1, 4);
    let adam = Adam::new(&net, 1e-3);
    let mut map = from_safetensors_bytes(&to_safetensors_bytes(&adam.named_tensors("opt")).unwrap()).unwrap();
    // 2^24 + 1 = 16 777 217 is not representable in one f32; as [hi, lo] words it is.
    map.insert("opt.step".into(), (vec![2], vec![1.0, 1.0]));
    let mut loaded = Adam::new(&net, 1e-3);
    loaded.load_named("opt", &map).unwrap();
    assert_eq!(loaded.step_count(), (1 << 24) + 1);
}

#[test]
fn adam_load_rejects_bad_step_words_and_wrong_shapes_without_changing_state() {
    let net = small_net(2, &[3], 1, 5);
    let adam = Adam::new(&net, 1e-3);
    let good = from_safetensors_bytes(&to_safetensors_bytes(&adam.named_tensors("opt")).unwrap()).unwrap();

    let mut bad_step = good.clone();
    bad_step.insert("opt.step".into(), (vec![2], vec![0.0, -3.5]));
    let mut target = Adam::new(&net, 1e-3);
    assert!(matches!(target.load_named("opt", &bad_step), Err(NnError::Invalid(e)) if e.field == "adam.step"));

    let mut bad_shape = good.clone();
    bad_shape.insert("opt.exp_avg_sq.fc0.weight".into(), (vec![2, 3], vec![0.5; 6]));
    bad_shape.insert("opt.exp_avg.fc0.weight".into(), (vec![3, 2], vec![0.5; 6]));
    assert!(matches!(target.load_named("opt", &bad_shape), Err(NnError::Shape { .. })));
    assert_eq!(target, adam, "a failed load must leave the optimiser unchanged");
}

/// `FlatAdam` (concrete dropout's logits) is Adam's update on a flat vector, bit for bit.
#[test]
fn flat_adam_steps_exactly_as_adam() {
    let mut net = small_net(3, &[4], 2, 2);
    let mut flat = values(&net);
    let mut adam = Adam::new(&net, 1e-3);
    let mut flat_adam = FlatAdam::new(flat.len(), 1e-3);
    let mut g = Grads::zeros_like(&net);
    for step in 1..=5 {
        set_grads(&mut g, step);
        adam.step(&mut net, &g);
        flat_adam.step(&mut flat, &values_of(&g));
    }
    assert_eq!(values(&net), flat);
    assert_eq!(flat_adam.step_count(), 5);
}
