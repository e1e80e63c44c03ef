//! Concrete dropout: finite-difference checks of the gradients of weights, biases and dropout
//! logits (through the relaxed masks and the regulariser), the relaxed masks' statistics, a toy
//! regression on which the learned rates move and stay inside (0, 1), and checkpoints.
//!
//! The finite differences are taken, as in `gradients.rs`, on an independent f64 forward pass at
//! the net's f32 parameters with the engine's own noise `L` fixed (`RelaxedMasks::noise`), so
//! the masks are recomputed in f64 from the perturbed logit: `m = (1 − σ((θ + L)/t)) / (1 − σ(θ))`.

mod common;

use coadapt_nn::{
    Adam, ConcreteDropout, ConcreteSpec, DropoutMasks, DropoutRates, FlatAdam, Grads, Matrix, Mlp, MlpSpec, RelaxedMasks, Tape,
    from_safetensors_bytes, to_safetensors_bytes,
};
use common::*;

fn sigmoid(x: f64) -> f64 {
    1.0 / (1.0 + (-x).exp())
}

/// The loss `data · sum(out ⊙ G) + Σ_l R_l` in f64, at parameters `p` and logits `theta`
/// (one per layer of `c.layers()`), with the noise of `masks`.
fn loss64(p: &Params64, theta: &[f64], x: &[Vec<f64>], c: &ConcreteDropout, masks: &RelaxedMasks, g: &Matrix, data: f64) -> f64 {
    let t = f64::from(c.spec().temperature);
    let theta_of = |l: usize| c.layers().iter().position(|&d| d == l).map(|i| theta[i]);
    let out = forward64_with(p, x, |l, r, j| {
        let th = theta_of(l)?;
        let noise = f64::from(masks.noise(l)?.row(r)[j]);
        Some((1.0 - sigmoid((th + noise) / t)) / (1.0 - sigmoid(th)))
    });
    let (wr, dr) = (f64::from(c.spec().weight_regularizer), f64::from(c.spec().dropout_regularizer));
    let reg: f64 = c
        .layers()
        .iter()
        .zip(theta)
        .map(|(&l, &th)| {
            // Dropout on the output of hidden layer l feeds layer l + 1: its weights, its width.
            let w = &p[l + 1].0;
            let sq: f64 = w.iter().flatten().map(|v| v * v).sum();
            let k = w[0].len() as f64;
            let q = sigmoid(th);
            wr * sq / (1.0 - q) + dr * k * (q * q.ln() + (1.0 - q) * (1.0 - q).ln())
        })
        .sum();
    data * weighted_sum(&out, g) + reg
}

/// Largest |analytic − numeric| and the gradient scale, for one group of parameters.
#[derive(Default)]
struct Errors {
    err: f64,
    scale: f64,
}

impl Errors {
    fn add(&mut self, analytic: f32, numeric: f64) {
        self.err = self.err.max((f64::from(analytic) - numeric).abs());
        self.scale = self.scale.max(numeric.abs());
    }

    fn assert_close(&self, what: &str) {
        assert!(self.scale > 1e-4, "{what}: gradients vanished; the check would be vacuous");
        assert!(self.err < 2e-4 * self.scale, "{what}: max |analytic - numeric| = {:e}, gradient scale {:e}", self.err, self.scale);
    }
}

/// Compares the engine's gradients of `data · sum(out ⊙ G) + R` (weights, biases, logits) with
/// f64 central differences; weights, biases and logits are checked at their own scales.
fn check_gradients(net: &Mlp, c: &ConcreteDropout, rows: usize, data: f32, seed: u64) {
    let mut r = rng(seed);
    let x = random_matrix(rows, net.input_dim(), 1.0, &mut r);
    let g = random_matrix(rows, net.output_dim(), data, &mut r);
    let mut masks = RelaxedMasks::new();
    c.sample(net, rows, &mut r, &mut masks);
    let mut tape = Tape::new();
    let mut grads = Grads::zeros_like(net);
    let mut grad_logits = vec![0.0; c.logits().len()];
    c.forward(net, &x, &masks, &mut tape);
    c.backward(net, &tape, &masks, &g, &mut grads, &mut grad_logits);
    let reg = c.regularizer(net, &mut grads, &mut grad_logits);

    let p = params64(net);
    let x64 = rows64(&x);
    let theta: Vec<f64> = c.logits().iter().map(|&t| f64::from(t)).collect();
    let loss = |p: &Params64, theta: &[f64]| loss64(p, theta, &x64, c, &masks, &g, 1.0);

    // The reference must agree with the engine before its differences mean anything.
    let reg64 = loss64(&p, &theta, &x64, c, &masks, &g, 0.0);
    assert!((f64::from(reg) - reg64).abs() < 1e-5 * (1.0 + reg64.abs()), "regulariser {reg} vs {reg64}");
    let t = f64::from(c.spec().temperature);
    for (i, &l) in c.layers().iter().enumerate() {
        let m = masks.masks().layer(l).expect("a layer with dropout has a mask");
        for (&v, &noise) in m.data.iter().zip(&masks.noise(l).unwrap().data) {
            let m64 = (1.0 - sigmoid((theta[i] + f64::from(noise)) / t)) / (1.0 - sigmoid(theta[i]));
            assert!((f64::from(v) - m64).abs() < 1e-5 * (1.0 + m64), "mask {v} vs {m64}");
        }
    }
    let out64 = forward64_with(&p, &x64, |l, r, j| masks.masks().layer(l).map(|m| f64::from(m.row(r)[j])));
    assert_matches_reference(tape.output(), &out64);

    let (mut weights, mut biases, mut logits) = (Errors::default(), Errors::default(), Errors::default());
    param_differences(
        &grads,
        &p,
        |q| loss(q, &theta),
        |is_bias, analytic, numeric| {
            if is_bias { biases.add(analytic, numeric) } else { weights.add(analytic, numeric) }
        },
    );
    for (i, &analytic) in grad_logits.iter().enumerate() {
        let numeric = central_difference(|h| {
            let mut th = theta.clone();
            th[i] += h;
            loss(&p, &th)
        });
        logits.add(analytic, numeric);
    }
    weights.assert_close("weights");
    logits.assert_close("logits");
    if data > 0.0 {
        biases.assert_close("biases");
    } else {
        assert_eq!(biases.err, 0.0, "biases are not regularised");
    }
}

fn concrete(net: &Mlp, spec: ConcreteSpec, logits: &[f32], last_hidden: bool) -> ConcreteDropout {
    let mut c = ConcreteDropout::new(spec, net, 0.2, last_hidden).unwrap();
    c.logits_mut().copy_from_slice(logits);
    c
}

/// Regularisers large enough that their gradients are of the data term's order.
fn strong(temperature: f32) -> ConcreteSpec {
    ConcreteSpec { temperature, weight_regularizer: 0.05, dropout_regularizer: 0.02 }
}

#[test]
fn gradients_match_finite_differences_at_the_default_temperature() {
    let net = small_net(5, &[8, 7, 6], 3, 1);
    let c = concrete(&net, strong(0.1), &[-1.4, -0.3, -2.0], true);
    check_gradients(&net, &c, 7, 1.0, 10);
}

#[test]
fn gradients_match_finite_differences_at_a_high_temperature_without_last_layer_dropout() {
    let net = small_net(4, &[9, 8, 6], 2, 2);
    let c = concrete(&net, strong(0.7), &[0.4, -1.0], false);
    assert_eq!(c.layers(), &[0, 1]);
    check_gradients(&net, &c, 6, 1.0, 11);
}

#[test]
fn gradients_of_the_regulariser_alone_match_finite_differences() {
    let net = small_net(3, &[6, 5], 2, 3);
    let c = concrete(&net, strong(0.1), &[-0.8, 1.1], true);
    check_gradients(&net, &c, 4, 0.0, 12);
}

/// A unit counts as dropped when its relaxed mask is below half the kept value, i.e. z > 0.5,
/// which happens with probability exactly p (θ + L > 0); at t = 0.1 most masks are near 0 or
/// near 1/(1 − p).
#[test]
fn relaxed_masks_drop_a_fraction_p_and_are_nearly_binary() {
    let net = small_net(4, &[50, 50], 1, 4);
    let c = ConcreteDropout::new(ConcreteSpec::default(), &net, 0.3, true).unwrap();
    let mut masks = RelaxedMasks::new();
    c.sample(&net, 400, &mut rng(5), &mut masks);
    let kept = 1.0 / (1.0 - 0.3f32);
    let values: Vec<f32> = (0..2).flat_map(|l| masks.masks().layer(l).unwrap().data.clone()).collect();
    let n = values.len() as f64;
    let dropped = values.iter().filter(|&&m| m < 0.5 * kept).count() as f64 / n;
    let sd = (0.3 * 0.7 / n).sqrt();
    assert!((dropped - 0.3).abs() < 4.0 * sd, "dropped fraction {dropped}");
    let binary = values.iter().filter(|&&m| m < 0.05 * kept || m > 0.95 * kept).count() as f64 / n;
    assert!(binary > 0.8, "only {binary} of the masks are near 0 or 1/(1-p)");
    assert!(values.iter().all(|&m| (0.0..=kept).contains(&m)));
}

/// A toy 1-D regression: y = sin(2x) + noise, fitted with concrete dropout from p = 0.2.
/// Returns the learned rates, the mean loss of the first and last 50 steps, and every rate
/// seen along the way.
fn fit_toy(dropout_regularizer: f32, steps: usize) -> (Vec<f32>, f32, f32, Vec<f32>) {
    let mut r = rng(6);
    let mut net = Mlp::new(&MlpSpec { last_init: 0.1, ..MlpSpec::rlkit(1, vec![32, 32], 1) }, &mut r);
    let spec = ConcreteSpec { dropout_regularizer, ..ConcreteSpec::default() };
    let mut c = ConcreteDropout::new(spec, &net, 0.2, true).unwrap();
    let mut adam = Adam::new(&net, 3e-3);
    let mut logit_adam = FlatAdam::new(c.logits().len(), 3e-3);
    let (mut tape, mut grads, mut masks) = (Tape::new(), Grads::zeros_like(&net), RelaxedMasks::new());
    let mut grad_logits = vec![0.0; c.logits().len()];
    let (mut losses, mut seen) = (Vec::new(), Vec::new());
    let rows = 64;
    let mut grad_out = Matrix::zeros(rows, 1);
    for _ in 0..steps {
        let x = random_matrix(rows, 1, 2.0, &mut r);
        let noise = random_matrix(rows, 1, 0.2, &mut r);
        c.sample(&net, rows, &mut r, &mut masks);
        let out = c.forward(&net, &x, &masks, &mut tape);
        let mut loss = 0.0;
        for i in 0..rows {
            let e = out.data[i] - ((2.0 * x.data[i]).sin() + noise.data[i]);
            loss += e * e / rows as f32;
            grad_out.data[i] = 2.0 * e / rows as f32;
        }
        losses.push(loss);
        grads.zero();
        grad_logits.fill(0.0);
        c.backward(&net, &tape, &masks, &grad_out, &mut grads, &mut grad_logits);
        c.regularizer(&net, &mut grads, &mut grad_logits);
        adam.step(&mut net, &grads);
        logit_adam.step(c.logits_mut(), &grad_logits);
        seen.extend(c.rates().iter().map(|r| r.1));
    }
    let mean = |v: &[f32]| v.iter().sum::<f32>() / v.len() as f32;
    let rates = c.rates().iter().map(|r| r.1).collect();
    (rates, mean(&losses[..50]), mean(&losses[steps - 50..]), seen)
}

/// The test: concrete dropout moves p inside (0, 1) on a toy and stays finite, while
/// the fit improves.
#[test]
fn concrete_dropout_moves_p_inside_the_unit_interval_on_a_toy_and_stays_finite() {
    let (rates, first, last, seen) = fit_toy(1e-5, 1500);
    assert!(seen.iter().all(|p| p.is_finite() && *p > 0.0 && *p < 1.0), "a rate left (0, 1)");
    assert!(rates.iter().all(|p| (p - 0.2).abs() > 0.02), "rates did not move from 0.2: {rates:?}");
    assert!(last.is_finite() && last < 0.5 * first, "loss {first} -> {last}");
}

/// The entropy term pulls the rates toward 0.5: a strong dropout regulariser ends with higher
/// rates than a weak one, from the same start and data.
#[test]
fn a_stronger_dropout_regulariser_gives_higher_rates() {
    let (weak, ..) = fit_toy(1e-5, 600);
    let (strong, ..) = fit_toy(1e-2, 600);
    for (w, s) in weak.iter().zip(&strong) {
        assert!(s > w, "weak {weak:?}, strong {strong:?}");
    }
    assert!(strong.iter().all(|&p| p > 0.2 && p < 0.5 + 1e-3), "strong {strong:?}");
}

/// For MC inference the learned rates give ordinary Bernoulli masks, layer by layer.
#[test]
fn learned_rates_drive_bernoulli_masks_per_layer() {
    let net = small_net(3, &[40, 40, 40], 1, 7);
    let c = concrete(&net, ConcreteSpec::default(), &[-2.0, 0.0], false);
    let mut rates = DropoutRates::PerLayer(Vec::new());
    c.write_rates(&mut rates);
    let p0 = sigmoid(-2.0) as f32;
    assert_eq!(rates, DropoutRates::PerLayer(vec![Some(p0), Some(0.5), None]));
    let masks = DropoutMasks::sample_rates(&rates, &net, 300, &mut rng(8));
    assert!(masks.layer(2).is_none());
    for (l, p) in [(0, p0), (1, 0.5)] {
        let m = masks.layer(l).unwrap();
        let scale = masks.layer_scale(l);
        assert_eq!(scale, 1.0 / (1.0 - p));
        assert!(m.data.iter().all(|&v| v == 0.0 || v == scale));
        let dropped = m.data.iter().filter(|&&v| v == 0.0).count() as f64 / m.data.len() as f64;
        let sd = (f64::from(p) * (1.0 - f64::from(p)) / m.data.len() as f64).sqrt();
        assert!((dropped - f64::from(p)).abs() < 4.0 * sd, "layer {l}: dropped {dropped}, p {p}");
    }
}

#[test]
fn logits_and_their_optimiser_round_trip_through_safetensors() {
    let net = small_net(3, &[6, 5], 1, 9);
    let mut c = concrete(&net, ConcreteSpec::default(), &[-0.7, 0.9], true);
    let mut adam = FlatAdam::new(2, 1e-2);
    adam.step(c.logits_mut(), &[0.3, -0.2]);
    let mut tensors = c.named_tensors("q");
    tensors.extend(adam.named_tensors("adam.q.dropout_logit"));
    let names: Vec<&str> = tensors.iter().map(|t| t.name.as_str()).collect();
    assert_eq!(
        names,
        [
            "q.fc0.dropout_logit",
            "q.fc1.dropout_logit",
            "adam.q.dropout_logit.exp_avg",
            "adam.q.dropout_logit.exp_avg_sq",
            "adam.q.dropout_logit.step"
        ]
    );
    let map = from_safetensors_bytes(&to_safetensors_bytes(&tensors).unwrap()).unwrap();
    let mut c2 = concrete(&net, ConcreteSpec::default(), &[0.0, 0.0], true);
    let mut adam2 = FlatAdam::new(2, 1e-2);
    c2.load_named("q", &map).unwrap();
    adam2.load_named("adam.q.dropout_logit", &map).unwrap();
    assert_eq!((&c2, &adam2), (&c, &adam));
    // A missing logit is an error that leaves the logits as they were.
    let mut partial = map.clone();
    partial.remove("q.fc1.dropout_logit");
    let mut c3 = concrete(&net, ConcreteSpec::default(), &[0.0, 0.0], true);
    assert!(c3.load_named("q", &partial).is_err());
    assert_eq!(c3.logits(), &[0.0, 0.0]);
}

#[test]
fn invalid_settings_name_the_field() {
    let net = small_net(3, &[6], 1, 10);
    let field = |spec: ConcreteSpec, p: f32| match ConcreteDropout::new(spec, &net, p, true) {
        Err(coadapt_nn::NnError::Invalid(invalid)) => invalid.field,
        other => panic!("expected an error, got {other:?}"),
    };
    let d = ConcreteSpec::default();
    assert_eq!(field(ConcreteSpec { temperature: 0.0, ..d }, 0.2), "concrete.temperature");
    assert_eq!(field(ConcreteSpec { weight_regularizer: -1.0, ..d }, 0.2), "concrete.weight_regularizer");
    assert_eq!(field(ConcreteSpec { dropout_regularizer: f32::NAN, ..d }, 0.2), "concrete.dropout_regularizer");
    assert_eq!(field(d, 0.0), "concrete.init_p");
    assert_eq!(field(d, 1.0), "concrete.init_p");
}

/// The plain backward assumes one scale per layer, which relaxed masks do not have.
#[test]
#[should_panic(expected = "relaxed masks")]
fn plain_backward_refuses_a_pass_with_relaxed_masks() {
    let net = small_net(3, &[6], 1, 11);
    let c = ConcreteDropout::new(ConcreteSpec::default(), &net, 0.2, true).unwrap();
    let mut masks = RelaxedMasks::new();
    c.sample(&net, 4, &mut rng(12), &mut masks);
    let mut tape = Tape::new();
    c.forward(&net, &Matrix::zeros(4, 3), &masks, &mut tape);
    net.backward(&tape, &Matrix::zeros(4, 1), &mut Grads::zeros_like(&net), None);
}
