//! The fidelity protocol on the `smoke` budget: its short training of a design is the loop's
//! training of that design, bit for bit, and it is reproducible.

mod common;

use coadapt::fidelity::{self, Origin};
use coadapt::{Config, RunState};

fn smoke() -> Config {
    let mut cfg = Config::load("smoke").unwrap();
    cfg.seed = 2;
    cfg.designs.robust_evals = 2;
    cfg
}

/// The state at the end of the preset phase, as `coadapt fidelity` trains it.
fn preset_phase(out: &std::path::Path) -> RunState {
    let mut presets = smoke();
    presets.designs.total = presets.designs.presets;
    common::run_to_end(presets, out)
}

/// The claim the protocol rests on: from the end of the preset phase, its first
/// `designs.episodes` on a design are the loop's own training of the first chosen design
/// (same returns, same robust return), so the short budget measures what a run would see and
/// the long one only trains on from there. Twice the same gives the same.
#[test]
fn the_short_training_is_the_loops_training_of_that_design() {
    let (full, phase) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    let run = common::run_to_end(smoke(), full.path());
    let cfg = smoke().check().unwrap();
    let chosen = &run.history[cfg.designs().presets];
    let base = preset_phase(phase.path());
    let designs = [(Origin::Random, chosen.xi.clone())];
    let measure = || fidelity::measure(&cfg, &base, &designs, 3, &|_, _| (), &|| false).unwrap().unwrap();
    let measured = measure();
    let d = &measured[0];
    let episodes = cfg.designs().episodes;
    assert_eq!(d.returns.len(), 3 * episodes);
    assert_eq!(d.returns[..episodes], chosen.returns[..], "the short training is the loop's");
    assert_eq!(d.short.robust, chosen.robust_return);
    assert_eq!(d.short.best, chosen.best());
    assert_eq!(d.long.best, d.returns.iter().copied().fold(f32::NAN, f32::max));
    assert_eq!(measure(), measured, "reproducible");
}

/// The fixed set is the run's presets, then random designs inside the bounds, the same for
/// the same seed; a stop request ends the measurement with nothing kept.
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
    let base = preset_phase(phase.path());
    assert_eq!(fidelity::measure(&cfg, &base, &set[..1], 2, &|_, _| (), &|| true).unwrap(), None);
}
