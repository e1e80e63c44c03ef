//! The PSO on functions with a known maximum, its update rule, its early stop and its settings.

use coadapt_design::{BoundsError, EarlyStop, Pso, PsoParams, PsoResult};
use coadapt_nn::Matrix;
use coadapt_params::Invalid;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::f32::consts::TAU;

fn reference() -> Pso {
    PsoParams::default().check().expect("reference settings are valid")
}

/// Maximises a per-row function `f` with `pso` from `seed`.
fn maximize(pso: &Pso, bounds: &[(f32, f32)], f: impl Fn(&[f32]) -> f32, seed: u64) -> PsoResult {
    let mut objective = |x: &Matrix, scores: &mut Vec<f32>| scores.extend(x.data.chunks_exact(x.cols).map(&f));
    pso.maximize(bounds, &mut objective, &mut ChaCha8Rng::seed_from_u64(seed)).expect("valid bounds")
}

const CENTRE: [f32; 6] = [1.3, -2.1, 0.4, 3.3, -0.7, 2.2];

fn neg_sphere(x: &[f32]) -> f32 {
    -x.iter().zip(&CENTRE).map(|(a, c)| (a - c) * (a - c)).sum::<f32>()
}

/// Negated Rastrigin shifted to `CENTRE`: global maximum 0 there, a local maximum near every
/// integer offset from it (3^6 = 729 of them within ±1 of the centre alone).
fn neg_rastrigin(x: &[f32]) -> f32 {
    -x.iter().zip(&CENTRE).map(|(a, c)| (a - c) * (a - c) + 10.0 * (1.0 - (TAU * (a - c)).cos())).sum::<f32>()
}

#[test]
fn finds_the_shifted_maximum_of_a_negated_sphere() {
    let r = maximize(&reference(), &[(-5.0, 5.0); 6], neg_sphere, 1);
    for (x, c) in r.best.iter().zip(&CENTRE) {
        assert!((x - c).abs() < 1e-3, "best {:?} vs centre {CENTRE:?}", r.best);
    }
    assert!(r.best_score > -1e-5 && r.best_score <= 0.0, "best score {}", r.best_score);
    assert_eq!(r.iterations, 250);
}

/// 11^6 local maxima lie in the bounds. Over 20 seeds the reference swarm must land in the global
/// basin in most runs (measured: 13), and never more than two cells from it (score > −2.5; the
/// best of as many uniform draws scores −20.0).
#[test]
fn finds_the_global_maximum_of_a_6d_rastrigin_among_local_ones() {
    let bounds = [(-5.12, 5.12); 6];
    let runs: Vec<PsoResult> = (0..20).map(|seed| maximize(&reference(), &bounds, neg_rastrigin, seed)).collect();
    let in_global_basin = |r: &PsoResult| r.best.iter().zip(&CENTRE).all(|(x, c)| (x - c).abs() < 0.05);
    let global = runs.iter().filter(|r| in_global_basin(r)).count();
    assert!(global >= 12, "only {global} of 20 runs found the global basin");
    for r in &runs {
        assert!(r.best_score > -2.5, "stuck far from the optimum: {:?} scores {}", r.best, r.best_score);
    }
}

/// Calibrates the Rastrigin test above: uniform draws as many as one search evaluates.
#[test]
fn uniform_draws_do_not_come_close_on_the_rastrigin() {
    use rand::Rng;
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let best = (0..700 * 250)
        .map(|_| neg_rastrigin(&(0..6).map(|_| rng.random_range(-5.12..5.12)).collect::<Vec<f32>>()))
        .fold(f32::NEG_INFINITY, f32::max);
    assert!(best < -5.0, "uniform search scored {best}: the Rastrigin test would not test the swarm");
}

#[test]
fn reaches_a_maximum_that_lies_on_the_bounds_exactly() {
    let bounds = [(0.5, 2.0), (0.5, 2.0), (-1.0, 1.0), (-1.0, 1.0), (0.0, 3.0), (1.0, 1.0)];
    let slope = [1.0, -1.0, 2.0, -0.5, 3.0, 1.0];
    let r = maximize(&reference(), &bounds, |x| x.iter().zip(&slope).map(|(a, s)| a * s).sum(), 2);
    assert_eq!(r.best, vec![2.0, 0.5, 1.0, -1.0, 3.0, 1.0]);
}

#[test]
fn every_evaluated_particle_lies_within_the_bounds() {
    let bounds = [(0.5, 2.0), (-1.0, -0.5), (3.0, 3.0)];
    let pso = PsoParams { particles: 50, iterations: 40, ..PsoParams::default() }.check().unwrap();
    let mut calls = 0;
    let mut objective = |x: &Matrix, scores: &mut Vec<f32>| {
        calls += 1;
        assert_eq!((x.rows, x.cols), (50, 3));
        for row in x.data.chunks_exact(3) {
            for (v, (lo, hi)) in row.iter().zip(bounds) {
                assert!((lo..=hi).contains(v), "{v} outside [{lo}, {hi}]");
            }
        }
        // Push every particle out of the box: the maximum is beyond the upper corner.
        scores.extend(x.data.chunks_exact(3).map(|r| r.iter().sum::<f32>()));
    };
    pso.maximize(&bounds, &mut objective, &mut ChaCha8Rng::seed_from_u64(3)).unwrap();
    assert_eq!(calls, 40, "one swarm evaluation per iteration");
}

/// pyswarms' rules: velocities start in [0, 1) and, with c1 = c2 = 0 and w = 1, a particle
/// keeps moving by its initial velocity.
#[test]
fn initial_velocity_is_uniform_in_unit_interval_and_inertia_carries_it() {
    let pso = PsoParams { particles: 200, iterations: 3, c1: 0.0, c2: 0.0, w: 1.0, early_stop: None }.check().unwrap();
    let mut seen = Vec::new();
    let mut objective = |x: &Matrix, scores: &mut Vec<f32>| {
        seen.push(x.clone());
        scores.resize(x.rows, 0.0);
    };
    pso.maximize(&[(-10.0, 10.0); 2], &mut objective, &mut ChaCha8Rng::seed_from_u64(4)).unwrap();
    let (x0, x1, x2) = (&seen[0].data, &seen[1].data, &seen[2].data);
    let steps: Vec<f32> = x0.iter().zip(x1).map(|(a, b)| b - a).collect();
    assert!(steps.iter().all(|s| (0.0..1.0 + 1e-5).contains(s)), "initial velocities outside [0, 1)");
    let mean = steps.iter().sum::<f32>() / steps.len() as f32;
    assert!((mean - 0.5).abs() < 0.05, "mean initial velocity {mean}");
    for ((a, b), s) in x1.iter().zip(x2).zip(&steps) {
        if a + s < 10.0 {
            assert!((b - a - s).abs() < 1e-5, "inertia w = 1 must repeat the step");
        } else {
            assert_eq!(*b, 10.0, "a step past the bound is clipped to it");
        }
    }
}

/// With w = 0 and c1 = 0, each coordinate moves a random fraction (times c2 = 1) of the way to
/// the swarm's best.
#[test]
fn social_term_pulls_each_coordinate_toward_the_best() {
    let pso = PsoParams { particles: 100, iterations: 2, c1: 0.0, c2: 1.0, w: 0.0, early_stop: None }.check().unwrap();
    let mut seen = Vec::new();
    let mut objective = |x: &Matrix, scores: &mut Vec<f32>| {
        seen.push(x.clone());
        scores.extend(x.data.chunks_exact(2).map(neg_sphere));
    };
    let r = pso.maximize(&[(-5.0, 5.0); 2], &mut objective, &mut ChaCha8Rng::seed_from_u64(5)).unwrap();
    let best0 = seen[0].data.chunks_exact(2).map(|p| p.to_vec()).max_by(|a, b| neg_sphere(a).total_cmp(&neg_sphere(b))).unwrap();
    for (x0, x1) in seen[0].data.chunks_exact(2).zip(seen[1].data.chunks_exact(2)) {
        for j in 0..2 {
            let (lo, hi) = (x0[j].min(best0[j]), x0[j].max(best0[j]));
            assert!(x1[j] >= lo - 1e-5 && x1[j] <= hi + 1e-5, "{} not between {} and {}", x1[j], x0[j], best0[j]);
        }
    }
    assert!(r.best_score >= neg_sphere(&best0));
}

#[test]
fn same_seed_same_search_and_history_is_the_running_best() {
    let pso = PsoParams { particles: 60, iterations: 50, ..PsoParams::default() }.check().unwrap();
    let a = maximize(&pso, &[(-5.12, 5.12); 6], neg_rastrigin, 9);
    assert_eq!(a, maximize(&pso, &[(-5.12, 5.12); 6], neg_rastrigin, 9));
    assert_ne!(a.best, maximize(&pso, &[(-5.12, 5.12); 6], neg_rastrigin, 10).best);
    assert_eq!(a.history.len(), a.iterations);
    assert!(a.history.windows(2).all(|w| w[0] <= w[1]), "history must not decrease");
    assert_eq!(*a.history.last().unwrap(), a.best_score);
    assert_eq!(neg_rastrigin(&a.best), a.best_score);
}

/// A plateau: once a particle scores the cap, nothing can gain, so the search must stop exactly
/// `patience` iterations after the last gain and return the best it saw.
#[test]
fn early_stop_triggers_after_patience_and_returns_the_best_seen() {
    let patience = 7;
    let params = PsoParams { early_stop: Some(EarlyStop { patience, rel_tol: 0.0 }), ..PsoParams::default() };
    let cap = -0.5;
    let mut best_seen = f32::NEG_INFINITY;
    let mut objective = |x: &Matrix, scores: &mut Vec<f32>| {
        scores.extend(x.data.chunks_exact(6).map(|r| neg_sphere(r).min(cap)));
        best_seen = scores.iter().copied().fold(best_seen, f32::max);
    };
    let r = params.check().unwrap().maximize(&[(-5.0, 5.0); 6], &mut objective, &mut ChaCha8Rng::seed_from_u64(6)).unwrap();
    assert!(r.iterations < 250, "the plateau must stop the search early");
    assert_eq!(r.best_score, cap);
    assert_eq!(r.best_score, best_seen);
    assert_eq!(neg_sphere(&r.best).min(cap), cap);
    let last_gain = r.history.windows(2).rposition(|w| w[1] > w[0]).map_or(0, |i| i + 1);
    assert_eq!(r.iterations, last_gain + 1 + patience, "history {:?}", r.history);
}

/// A relative tolerance ends a search whose gains have become tiny, long before the budget.
#[test]
fn early_stop_with_relative_tolerance_ignores_tiny_gains() {
    let stop = |rel_tol| PsoParams { early_stop: Some(EarlyStop { patience: 10, rel_tol }), ..PsoParams::default() };
    let any_gain = maximize(&stop(0.0).check().unwrap(), &[(-5.0, 5.0); 6], neg_sphere, 7);
    let coarse = maximize(&stop(1e-2).check().unwrap(), &[(-5.0, 5.0); 6], neg_sphere, 7);
    assert!(coarse.iterations < any_gain.iterations, "{} vs {}", coarse.iterations, any_gain.iterations);
    assert!(coarse.best_score <= any_gain.best_score);
}

#[test]
fn invalid_settings_name_the_field_and_range() {
    let bad = |p: PsoParams| p.check().unwrap_err();
    let d = PsoParams::default;
    assert_eq!(bad(PsoParams { particles: 0, ..d() }), Invalid::new("pso.particles", 0, "at least 1"));
    assert_eq!(bad(PsoParams { iterations: 0, ..d() }), Invalid::new("pso.iterations", 0, "at least 1"));
    assert_eq!(bad(PsoParams { c2: -0.1, ..d() }).to_string(), "pso.c2 = -0.1: must be finite and >= 0");
    assert_eq!(bad(PsoParams { w: f32::NAN, ..d() }).field, "pso.w");
    let stop = |patience, rel_tol| PsoParams { early_stop: Some(EarlyStop { patience, rel_tol }), ..d() };
    assert_eq!(bad(stop(0, 0.0)), Invalid::new("pso.early_stop.patience", 0, "at least 1"));
    assert_eq!(bad(stop(3, -1.0)), Invalid::new("pso.early_stop.rel_tol", -1.0, "finite and >= 0"));
}

#[test]
fn invalid_bounds_are_errors_not_panics() {
    let pso = reference();
    let mut objective = |x: &Matrix, scores: &mut Vec<f32>| scores.resize(x.rows, 0.0);
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    assert_eq!(pso.maximize(&[], &mut objective, &mut rng), Err(BoundsError::Empty));
    let err = pso.maximize(&[(0.0, 1.0), (2.0, 1.0)], &mut objective, &mut rng).unwrap_err();
    assert_eq!(err, BoundsError::Invalid { index: 1, lower: 2.0, upper: 1.0 });
    assert!(pso.maximize(&[(f32::NAN, 1.0)], &mut objective, &mut rng).is_err());
}

#[test]
fn settings_read_from_toml() {
    let p: PsoParams =
        toml::from_str("particles = 700\niterations = 250\nc1 = 0.5\nc2 = 0.3\nw = 0.9\nearly_stop = { patience = 20, rel_tol = 1e-4 }")
            .unwrap();
    assert_eq!(p, PsoParams { early_stop: Some(EarlyStop { patience: 20, rel_tol: 1e-4 }), ..PsoParams::default() });
    assert_eq!(toml::from_str::<PsoParams>(&toml::to_string(&PsoParams::default()).unwrap()).unwrap(), PsoParams::default());
    assert!(toml::from_str::<PsoParams>("particles = 7\nparticle = 3").is_err(), "unknown keys are rejected");
}
