//! Every shipped method config runs end to end under the `smoke` budget, and Q′ runs (fixed and
//! learned dropout rates) resume exactly, their extra critic included.

mod common;

use coadapt::{Config, RunState, session};
use std::path::Path;

/// `configs/{name}.toml` with smoke's sizes (designs, buffers, networks, swarm, start states,
/// checkpoints): the method (source, objectives, schedule, passes, Q′ / ensemble) is the file's.
fn shipped_at_smoke_size(name: &str) -> Config {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs").join(format!("{name}.toml"));
    let mut cfg = Config::load(path.to_str().unwrap()).unwrap();
    let smoke = Config::load("smoke").unwrap();
    cfg.designs = smoke.designs;
    cfg.buffers = smoke.buffers;
    // The method's own SAC knobs (the probabilistic critic) stay; sizes are smoke's.
    cfg.sac = coadapt_sac::SacParams { dropout: cfg.sac.dropout.clone(), hard_target_every: cfg.sac.hard_target_every, ..smoke.sac };
    cfg.checkpoint = smoke.checkpoint;
    cfg.method.pso = smoke.method.pso;
    cfg.method.start_states = smoke.method.start_states;
    cfg
}

/// σ at every design decision that had start states to estimate on.
fn sigmas(state: &RunState) -> Vec<f32> {
    state.history.iter().filter_map(|r| r.sigma).collect()
}

#[test]
fn every_shipped_method_config_runs_at_smoke_size() {
    let shipped = [
        "baseline",
        "qprime-p0.2",
        "qprime-p0",
        "qprime-2to1",
        "ensemble-3",
        "explore-only",
        "probcritic",
        "start-state-variance",
        "concrete",
        "ensemble-prior",
        "trust-region",
        "trust-region-alternate",
        "bo",
        "bo-hybrid",
    ];
    for name in shipped {
        let tmp = tempfile::tempdir().unwrap();
        let cfg = shipped_at_smoke_size(name);
        assert_eq!(cfg.name, name);
        let (total, has_q_prime, has_ensemble) = (cfg.designs.total, cfg.q_prime.is_some(), cfg.ensemble.is_some());
        let learns_rates = cfg.q_prime.as_ref().is_some_and(|q| q.concrete.is_some());
        let state = common::run_to_end(cfg, tmp.path());
        assert_eq!(state.history.len(), total, "{name}");
        let metrics = String::from_utf8(common::read(tmp.path(), "metrics.jsonl")).unwrap();
        assert_eq!(metrics.contains("\"losses/q_prime\""), has_q_prime, "{name}");
        assert_eq!(metrics.contains("\"losses/ensemble\""), has_ensemble, "{name}");
        assert!(metrics.contains("\"design/mu\"") && metrics.contains("\"design/sigma\""), "{name}");
        assert_eq!(learned_rates(&metrics).len(), if learns_rates { total } else { 0 }, "{name}: one rate line per design");
        let sigma = sigmas(&state);
        assert!(!sigma.is_empty(), "{name}");
        match name {
            // The trust region and BO read the baseline's deterministic Q_pop (σ logged for it).
            "baseline" | "qprime-p0" | "trust-region" | "trust-region-alternate" | "bo" | "bo-hybrid" => {
                assert!(sigma.iter().all(|&s| s == 0.0), "{name}: σ must be exactly 0: {sigma:?}")
            }
            // Q′'s dropout stays on after every pop→ind copy, and ensemble members disagree.
            _ => assert!(sigma.iter().all(|&s| s > 0.0), "{name}: σ {sigma:?}"),
        }
    }
}

/// Q′'s learned rates of every design decision (`charts/q_prime_p/fc0`, `fc1`), in order.
fn learned_rates(metrics: &str) -> Vec<[f64; 2]> {
    let lines = metrics.lines().map(|l| serde_json::from_str::<serde_json::Value>(l).unwrap());
    let rate = |line: &serde_json::Value, l: usize| line.get(format!("charts/q_prime_p/fc{l}")).and_then(serde_json::Value::as_f64);
    lines.filter_map(|line| Some([rate(&line, 0)?, rate(&line, 1)?])).collect()
}

/// The concrete config learns its rates: they start at p = 0.2, move, stay inside (0, 1).
#[test]
fn the_concrete_config_logs_its_learned_rates_per_design() {
    let tmp = tempfile::tempdir().unwrap();
    common::run_to_end(shipped_at_smoke_size("concrete"), tmp.path());
    let rates = learned_rates(&String::from_utf8(common::read(tmp.path(), "metrics.jsonl")).unwrap());
    assert!(rates[0].iter().all(|p| (p - 0.2).abs() < 1e-6), "{rates:?}");
    assert!(rates.iter().flatten().all(|p| p.is_finite() && *p > 0.0 && *p < 1.0), "{rates:?}");
    assert_ne!(rates.first(), rates.last(), "the rates never moved");
}

#[test]
fn concrete_settings_are_validated_with_dotted_field_names() {
    let cfg = shipped_at_smoke_size("concrete");
    let refused = |edit: fn(&mut Config)| {
        let mut cfg = cfg.clone();
        edit(&mut cfg);
        cfg.check().expect_err("must be refused").to_string()
    };
    let err = refused(|c| c.q_prime.as_mut().unwrap().concrete.as_mut().unwrap().temperature = 0.0);
    assert!(err.contains("q_prime.concrete.temperature"), "{err}");
    let err = refused(|c| c.q_prime.as_mut().unwrap().concrete.as_mut().unwrap().weight_regularizer = -1.0);
    assert!(err.contains("q_prime.concrete.weight_regularizer"), "{err}");
    let err = refused(|c| c.q_prime.as_mut().unwrap().p = 0.0);
    assert!(err.contains("q_prime.p") && err.contains("concrete"), "{err}");
    let text = include_str!("../../../configs/concrete.toml").replace("temperature = 0.1", "temprature = 0.1");
    let err = Config::from_toml(&text).expect_err("must be refused").to_string();
    assert!(err.contains("q_prime.concrete") && err.contains("temperature"), "{err}");
}

#[test]
fn source_without_its_critic_is_a_config_error() {
    let mut cfg = shipped_at_smoke_size("qprime-p0.2");
    cfg.q_prime = None;
    let err = cfg.check().expect_err("must be refused").to_string();
    assert!(err.contains("method.source") && err.contains("[q_prime]"), "{err}");
    let mut cfg = shipped_at_smoke_size("ensemble-3");
    cfg.ensemble.as_mut().unwrap().members = cfg.buffers.pop_batch + 1;
    let err = cfg.check().expect_err("must be refused").to_string();
    assert!(err.contains("ensemble.members"), "{err}");
}

/// Stops after a design boundary of a Q′ run and resumes: Q′, its target and Adam come back
/// from the checkpoint, so the results are bit-identical to the uninterrupted run.
#[test]
fn a_q_prime_run_resumes_exactly() {
    resumes_exactly(
        "qprime-p0.2",
        &["q_prime.fc0.weight", "q_prime_target.last_fc.bias", "adam.q_prime.exp_avg.fc0.weight", "adam.q_prime.step"],
    );
}

/// The same with learned rates: the logits and their Adam come back too.
#[test]
fn a_concrete_q_prime_run_resumes_exactly() {
    resumes_exactly(
        "concrete",
        &[
            "q_prime.fc0.dropout_logit",
            "q_prime.fc1.dropout_logit",
            "adam.q_prime.dropout_logit.exp_avg",
            "adam.q_prime.dropout_logit.step",
        ],
    );
}

fn resumes_exactly(name: &str, keys: &[&str]) {
    let (full, cut) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    common::run_to_end(shipped_at_smoke_size(name), full.path());

    let mut cfg = shipped_at_smoke_size(name);
    let total = cfg.designs.total;
    cfg.designs.total = 2;
    common::run_to_end(cfg, cut.path());
    std::fs::remove_file(cut.path().join("DONE")).unwrap();
    let mut resumed = shipped_at_smoke_size(name);
    resumed.designs.total = total;
    let s = session::resume(cut.path(), Some(resumed), true).unwrap();
    let (cfg, mut dir, state) = (s.cfg, s.dir, s.state);
    coadapt::run(&cfg, &mut dir, state, &mut ()).unwrap();
    for name in ["designs.csv", "best/policy.safetensors"] {
        assert_eq!(common::read(full.path(), name), common::read(cut.path(), name), "{name} differs after resume");
    }
    let ckpt = |dir: &Path| {
        let root = dir.join("checkpoints");
        let mut names: Vec<_> = std::fs::read_dir(&root).unwrap().map(|e| e.unwrap().path()).collect();
        names.sort();
        common::read(names.last().unwrap(), "pop.safetensors")
    };
    let final_pop = ckpt(full.path());
    assert_eq!(final_pop, ckpt(cut.path()), "final population nets (incl. Q′) differ");
    let map = coadapt_nn::from_safetensors_bytes(&final_pop).unwrap();
    for key in keys {
        assert!(map.contains_key(*key), "{key} missing from the checkpoint");
    }
}

/// Regression: Q′'s updates drew their masks and a′ from the population's stream, so adding Q′
/// shifted SAC's batches and a baseline and a Q′ run of one seed already differed on the first
/// preset (the cpu-compare sweep's presets differed by method, pure noise in a paired
/// comparison). The extra critics now have their own stream: the presets train identically.
/// This holds for every critic that nothing bootstraps from: Q′, concrete Q′, and an ensemble
/// beside SAC's twin (it used to leave the ensemble out, quietly: by default π_pop reads one of
/// its members, as the last assertion shows).
#[test]
fn extra_critics_leave_sac_training_untouched() {
    let presets_only = |name: &str, cfg: Option<coadapt::Config>| {
        let mut cfg = cfg.unwrap_or_else(|| shipped_at_smoke_size(name));
        (cfg.designs.presets, cfg.designs.total) = (2, 2);
        let tmp = tempfile::tempdir().unwrap();
        let state = common::run_to_end(cfg, tmp.path());
        let returns: Vec<Vec<f32>> = state.history.iter().map(|r| r.returns.clone()).collect();
        (returns, common::read(tmp.path(), "best/policy.safetensors"))
    };
    let (baseline, baseline_policy) = presets_only("baseline", None);
    assert!(baseline.iter().flatten().all(|r| r.is_finite()), "{baseline:?}");
    let beside = |name: &str| {
        let mut cfg = shipped_at_smoke_size(name);
        let ensemble = cfg.ensemble.as_mut().expect("an ensemble preset");
        (ensemble.role, ensemble.policy_critic) = (coadapt_sac::EnsembleRole::Beside, coadapt_sac::PolicyCritic::TwinQ);
        cfg
    };
    for (name, cfg) in [("qprime-p0.2", None), ("concrete", None), ("ensemble-3 beside twin-q", Some(beside("ensemble-3")))] {
        let (returns, policy) = presets_only(name, cfg);
        assert_eq!(returns, baseline, "{name}: the presets' eval returns differ from the baseline's");
        assert_eq!(policy, baseline_policy, "{name}: the best policy differs from the baseline's");
    }
    let (replacing, _) = presets_only("ensemble-3", None);
    assert_ne!(replacing, baseline, "an ensemble that replaces Q_pop trains π_pop against a member");
}
