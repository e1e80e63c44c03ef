//! The fidelity protocol on the `smoke` budget: its short training of a design is the loop's
//! training of that design, bit for bit, it is reproducible, and a stopped measurement keeps
//! the designs that had finished.

mod common;

use coadapt::fidelity::{self, DesignFidelity, DesignStore, Origin};
use coadapt::{Config, RunState};
use std::sync::atomic::{AtomicUsize, Ordering};

fn smoke() -> Config {
    let mut cfg = Config::load("smoke").unwrap();
    cfg.seed = 2;
    cfg.designs.robust_evals = 2;
    cfg
}

/// The walker on the smoke budget, its designs trained for a minimum of steps with updates
/// per step (its random policy falls within 50 steps, so the episodes alone would be short).
fn walker_min_steps() -> Config {
    let mut cfg = smoke();
    cfg.env = coadapt_env::EnvKind::Walker2d;
    (cfg.designs.min_steps_init, cfg.designs.min_steps) = (400, 250);
    cfg.designs.updates = coadapt::config::UpdateSchedule::PerStep;
    cfg
}

/// The state at the end of `cfg`'s preset phase, as `coadapt fidelity` trains it.
fn preset_phase(cfg: &Config, out: &std::path::Path) -> RunState {
    let mut presets = cfg.clone();
    presets.designs = presets.designs.preset_phase();
    common::run_to_end(presets, out)
}

/// `fidelity::measure` with no design stopping it, saving to a store under `out`.
fn measure_all(cfg: &coadapt::ValidConfig, base: &RunState, designs: &[(Origin, Vec<f32>)], out: &std::path::Path) -> Vec<DesignFidelity> {
    fidelity::measure(cfg, base, designs, 2, &DesignStore::new(out, cfg, 2), &|_, _, _| (), &|| false).unwrap().unwrap()
}

/// The claim the protocol rests on: from the end of the preset phase, its first
/// `designs.episodes` on a design are the loop's own training of the first chosen design
/// (same returns, same robust return), so the short budget measures what a run would see and
/// the long one only trains on from there. Twice the same gives the same.
#[test]
fn the_short_training_is_the_loops_training_of_that_design() {
    short_training_is_the_loops(smoke());
}

/// The same where a design's budget is a minimum of steps with updates per step: the short
/// training ends where the loop's does, however many episodes that took.
#[test]
fn the_short_training_is_the_loops_under_a_minimum_of_steps() {
    let run = short_training_is_the_loops(walker_min_steps());
    let chosen = &run.history[walker_min_steps().designs.presets];
    assert!(chosen.returns.len() > walker_min_steps().designs.episodes, "the steps, not the episodes, ended the design");
}

/// Asserts the claim above for `cfg`; returns the loop's run.
fn short_training_is_the_loops(config: Config) -> RunState {
    let (full, phase) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    let run = common::run_to_end(config.clone(), full.path());
    let cfg = config.clone().check().unwrap();
    let chosen = &run.history[cfg.designs().presets];
    let base = preset_phase(&config, phase.path());
    let designs = [(Origin::Random, chosen.xi.clone())];
    // A new store for each call, so that the second one trains again.
    let measure = || {
        let out = tempfile::tempdir().unwrap();
        fidelity::measure(&cfg, &base, &designs, 3, &DesignStore::new(out.path(), &cfg, 3), &|_, _, _| (), &|| false).unwrap().unwrap()
    };
    let measured = measure();
    let d = &measured[0];
    let episodes = chosen.returns.len();
    // Each training ends at the first episode that meets its budget: the short one where the
    // loop's did, the long one at 3 times the budget.
    let budget = coadapt::fidelity::chosen_budget(&cfg);
    let ends = |b: coadapt::config::Budget| (1..=d.steps.len()).find(|&k| b.reached(k, d.steps[..k].iter().sum()));
    assert_eq!(d.steps.len(), d.returns.len());
    assert_eq!((ends(budget), ends(budget.times(3))), (Some(episodes), Some(d.returns.len())));
    assert_eq!(d.returns[..episodes], chosen.returns[..], "the short training is the loop's");
    assert_eq!(d.short.robust, chosen.robust_return);
    assert_eq!(d.short.best, chosen.best());
    assert_eq!(d.long.best, d.returns.iter().copied().fold(f32::NAN, f32::max));
    assert_eq!(measure(), measured, "reproducible");
    run
}

/// The fixed set is the run's presets, then random designs inside the bounds, the same for
/// the same seed; a stop request before any design has finished ends the measurement with
/// nothing kept.
#[test]
fn the_design_set_is_fixed_by_the_seed_and_a_stop_keeps_nothing() {
    let cfg = smoke().check().unwrap();
    let params = fidelity::FidelityParams { random: 4, factor: 2 };
    let set = fidelity::designs(&cfg, &params);
    assert_eq!(set.len(), cfg.designs().presets + 4);
    assert_eq!(set[0], (Origin::Preset, cfg.env().presets()[0].clone()));
    let space = cfg.env().design_space();
    assert!(set[1..].iter().all(|(o, xi)| *o == Origin::Random && space.check(xi).is_ok()));
    assert_eq!(set, fidelity::designs(&cfg, &params));
    assert_ne!(set[1], set[2]);
    let phase = tempfile::tempdir().unwrap();
    let base = preset_phase(&smoke(), phase.path());
    let out = tempfile::tempdir().unwrap();
    let store = DesignStore::new(out.path(), &cfg, 2);
    assert_eq!(fidelity::measure(&cfg, &base, &set[..1], 2, &store, &|_, _, _| (), &|| true).unwrap(), None);
    assert_eq!(store.load(0, set[0].0, &set[0].1).unwrap(), None);
}

/// A measurement stopped once its first design has finished keeps the designs that finished;
/// the next call trains only the others and ends with what an unstopped measurement gives,
/// bit for bit (the saved returns read back exactly).
#[test]
fn a_stopped_measurement_keeps_its_finished_designs() {
    let cfg = smoke().check().unwrap();
    let set = fidelity::designs(&cfg, &fidelity::FidelityParams { random: 3, factor: 2 });
    let (phase, whole, parts) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    let base = preset_phase(&smoke(), phase.path());
    let expected = measure_all(&cfg, &base, &set, whole.path());
    let store = DesignStore::new(parts.path(), &cfg, 2);
    let finished = AtomicUsize::new(0);
    let count = |_: usize, _: &DesignFidelity, _: bool| {
        finished.fetch_add(1, Ordering::SeqCst);
    };
    let stopped = fidelity::measure(&cfg, &base, &set, 2, &store, &count, &|| finished.load(Ordering::SeqCst) > 0).unwrap();
    assert_eq!(stopped, None);
    let kept = finished.load(Ordering::SeqCst);
    assert!((1..set.len()).contains(&kept), "{kept} of {} designs finished", set.len());
    let trained = AtomicUsize::new(0);
    let count_trained = |_: usize, _: &DesignFidelity, was_kept: bool| {
        trained.fetch_add(usize::from(!was_kept), Ordering::SeqCst);
    };
    let resumed = fidelity::measure(&cfg, &base, &set, 2, &store, &count_trained, &|| false).unwrap().unwrap();
    assert_eq!(resumed, expected);
    assert_eq!(trained.load(Ordering::SeqCst), set.len() - kept, "the kept designs are not trained again");
}
