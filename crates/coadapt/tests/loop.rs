//! The co-adaptation loop end to end on the `smoke` budget: it completes, it is deterministic,
//! and a resumed run continues exactly.

mod common;

use coadapt::Config;
use coadapt::session;

fn smoke(seed: u64) -> Config {
    let mut cfg = Config::load("smoke").unwrap();
    cfg.seed = seed;
    cfg
}

fn smoke_at(seed: u64, precision: coadapt_nn::Precision) -> Config {
    let mut cfg = smoke(seed);
    cfg.sac.precision = precision;
    cfg
}

#[test]
fn a_smoke_run_writes_every_result_file() {
    let tmp = tempfile::tempdir().unwrap();
    let cfg = smoke(0);
    let total = cfg.designs.total;
    let state = common::run_to_end(cfg, tmp.path());
    assert_eq!(state.history.len(), total);
    for name in ["config.toml", "designs.csv", "metrics.jsonl", "DONE", "best/design.json", "best/policy.safetensors"] {
        assert!(tmp.path().join(name).is_file(), "{name} missing");
    }
    let csv = String::from_utf8(common::read(tmp.path(), "designs.csv")).unwrap();
    assert_eq!(csv.lines().count(), total + 1, "{csv}");
    let kinds: Vec<&str> = csv.lines().skip(1).map(|l| l.split(',').nth(1).unwrap()).collect();
    assert_eq!(kinds, ["preset", "exploit", "explore"], "presets first, then exploit at even steps");
    let resolved = Config::from_toml(&String::from_utf8(common::read(tmp.path(), "config.toml")).unwrap()).unwrap();
    assert_eq!(resolved, smoke(0), "the resolved config reads back as the config that ran");
    let metrics = String::from_utf8(common::read(tmp.path(), "metrics.jsonl")).unwrap();
    let episodes: usize = state.history.iter().map(|r| r.returns.len()).sum();
    assert_eq!(metrics.lines().filter(|l| l.contains("\"charts/eval_return\"")).count(), episodes);
    let decisions = state.history.iter().filter(|r| r.mu.is_some()).count();
    assert_eq!(metrics.lines().filter(|l| l.contains("\"design/mu\"") && l.contains("\"design/sigma\"")).count(), decisions);
    assert!(metrics.contains("\"losses/q1\"") && metrics.contains("\"charts/eval_return\""));
}

#[test]
fn one_seed_gives_an_identical_run() {
    let (a, b, c) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    common::run_to_end(smoke(3), a.path());
    common::run_to_end(smoke(3), b.path());
    common::run_to_end(smoke(4), c.path());
    assert_eq!(common::read(a.path(), "designs.csv"), common::read(b.path(), "designs.csv"));
    assert_eq!(common::read(a.path(), "best/policy.safetensors"), common::read(b.path(), "best/policy.safetensors"));
    assert_ne!(common::read(a.path(), "designs.csv"), common::read(c.path(), "designs.csv"), "the seed must matter");
}

/// The robust evaluations that close each design read no stream of the run: with and without
/// them, every design, return, metric and policy is the same; only the column differs. The K
/// reset seeds are distinct, and the first k of them do not depend on K.
#[test]
fn robust_evaluations_change_nothing_else() {
    let (with, without) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    let mut cfg = smoke(5);
    cfg.designs.robust_evals = 3;
    let a = common::run_to_end(cfg.clone(), with.path());
    cfg.designs.robust_evals = 0;
    let b = common::run_to_end(cfg, without.path());
    assert!(a.history.iter().all(|r| r.robust_return.is_some_and(f32::is_finite)), "{:?}", a.history);
    assert!(b.history.iter().all(|r| r.robust_return.is_none()));
    let strip =
        |h: &[coadapt::DesignRecord]| h.iter().cloned().map(|r| coadapt::DesignRecord { robust_return: None, ..r }).collect::<Vec<_>>();
    assert_eq!(strip(&a.history), b.history);
    assert_eq!(common::metrics_without_timing(with.path()), common::metrics_without_timing(without.path()));
    assert_eq!(common::read(with.path(), "best/policy.safetensors"), common::read(without.path(), "best/policy.safetensors"));
    let seeds = coadapt::state::robust_eval_seeds(5, 3);
    assert_eq!(seeds, coadapt::state::robust_eval_seeds(5, 5)[..3], "the first k seeds do not depend on k");
    assert!(seeds[0] != seeds[1] && seeds[1] != seeds[2]);
}

/// Stopping after any design boundary and resuming gives the same results, bit for bit.
#[test]
fn resume_from_a_design_boundary_is_exact() {
    resume_from_a_design_boundary_is_exact_at(coadapt_nn::Precision::F32);
}

/// The same at bf16, whose setting the run's config.toml records.
#[test]
fn resume_from_a_design_boundary_is_exact_in_bf16() {
    let Some(kernel) = coadapt_nn::bf16_kernel() else {
        use std::io::Write;
        let _ = std::io::stderr().write_all(b"NOT RUN: resume_from_a_design_boundary_is_exact_in_bf16: this CPU has no bf16 kernel\n");
        return;
    };
    let dir = resume_from_a_design_boundary_is_exact_at(coadapt_nn::Precision::Bf16);
    let config = String::from_utf8(common::read(dir.path(), "config.toml")).unwrap();
    assert!(config.contains("precision = \"bf16\""), "{config}");
    let records = coadapt::arithmetic::read(dir.path()).unwrap();
    assert!(records.len() == 2 && records.iter().all(|r| r.products == format!("bf16 ({})", kernel.name())), "{records:?}");
}

/// Runs `smoke` whole and cut after design 2 then resumed, at `precision`; returns the latter.
fn resume_from_a_design_boundary_is_exact_at(precision: coadapt_nn::Precision) -> tempfile::TempDir {
    let (full, cut) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    common::run_to_end(smoke_at(5, precision), full.path());

    let mut cfg = smoke_at(5, precision);
    let total = cfg.designs.total;
    cfg.designs.total = 2;
    common::run_to_end(cfg, cut.path());
    // Pretend the run was cut off after design 2 of 3: drop DONE and restore the real budget.
    std::fs::remove_file(cut.path().join("DONE")).unwrap();
    let mut resumed_cfg = smoke_at(5, precision);
    resumed_cfg.designs.total = total;
    let s = session::resume(cut.path(), Some(resumed_cfg), true).unwrap();
    assert_eq!(s.state.history.len(), 2);
    let (cfg, mut dir, state) = (s.cfg, s.dir, s.state);
    coadapt::run(&cfg, &mut dir, state, &mut ()).unwrap();

    for name in ["designs.csv", "best/policy.safetensors", "best/design.json"] {
        assert_eq!(common::read(full.path(), name), common::read(cut.path(), name), "{name} differs after resume");
    }
    assert_eq!(common::metrics_without_timing(full.path()), common::metrics_without_timing(cut.path()));
    cut
}

/// Checkpoints hold fp32 whatever the precision: a run cut at a design boundary at one
/// precision resumes at the other, and goes on at the new one. Its first designs are the cut
/// run's; where a bf16 kernel runs, what follows differs from a run that stayed at fp32.
#[test]
fn a_checkpoint_resumes_under_either_precision() {
    use coadapt_nn::Precision;
    for (before, after) in [(Precision::F32, Precision::Bf16), (Precision::Bf16, Precision::F32)] {
        let (cut, stayed_dir) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
        let mut cfg = smoke_at(5, before);
        let total = cfg.designs.total;
        cfg.designs.total = 2;
        let first = common::run_to_end(cfg, cut.path()).history;
        std::fs::remove_file(cut.path().join("DONE")).unwrap();
        let mut resumed = smoke_at(5, after);
        resumed.designs.total = total;
        let s = session::resume(cut.path(), Some(resumed), true).unwrap();
        let (cfg, mut dir, state) = (s.cfg, s.dir, s.state);
        let end = coadapt::run(&cfg, &mut dir, state, &mut ()).unwrap();
        assert_eq!(end.history[..2], first[..], "{before:?} -> {after:?}: the designs before the cut changed");
        assert_eq!(end.history.len(), total);
        let config = String::from_utf8(common::read(cut.path(), "config.toml")).unwrap();
        assert!(config.contains(&format!("precision = \"{}\"", format!("{after:?}").to_lowercase())), "{config}");
        let mut same = smoke_at(5, before);
        same.designs.total = total;
        let stayed = common::run_to_end(same, stayed_dir.path());
        if coadapt_nn::bf16_kernel().is_some() {
            assert_ne!(end.history, stayed.history, "{before:?} -> {after:?}: the new precision did not run");
        }
    }
}

#[test]
fn resuming_with_a_changed_config_is_refused_with_a_diff() {
    let tmp = tempfile::tempdir().unwrap();
    let mut cfg = smoke(0);
    cfg.designs.total = 1;
    common::run_to_end(cfg, tmp.path());
    std::fs::remove_file(tmp.path().join("DONE")).unwrap();
    let err = session::resume(tmp.path(), Some(smoke(9)), false).err().expect("must refuse");
    let text = err.to_string();
    assert!(text.contains("seed: 0 -> 9"), "{text}");
    assert!(err.is_usage());
}

/// Stops after `after` episodes, as SIGINT does in the CLI.
struct StopAfter {
    after: usize,
    seen: usize,
}

impl coadapt::Observer for StopAfter {
    fn episode_finished(&mut self, _design: usize, _episode: usize, _steps: usize, _eval_return: f32) {
        self.seen += 1;
    }
    fn stop_requested(&mut self) -> bool {
        self.seen >= self.after
    }
}

/// Runs `smoke(6)` in `cut`, stopped after `after` episodes; asserts it resumes at
/// `(designs, episode)`, runs it to its end and asserts it equals the run from scratch in `full`.
fn stop_and_resume(full: &std::path::Path, cut: &std::path::Path, after: usize, resumes_at: (usize, usize)) {
    stop_and_resume_run(smoke(6), full, cut, after, resumes_at);
}

/// [`stop_and_resume`] of a run of `cfg`.
fn stop_and_resume_run(cfg: Config, full: &std::path::Path, cut: &std::path::Path, after: usize, resumes_at: (usize, usize)) {
    let s = session::start(cfg, cut).unwrap();
    let (cfg, mut dir, state) = (s.cfg, s.dir, s.state);
    let err = coadapt::run(&cfg, &mut dir, state, &mut StopAfter { after, seen: 0 }).err().expect("stops");
    assert!(matches!(err, coadapt::RunError::Interrupted { .. }), "{err}");
    drop(dir);
    let s = session::resume(cut, None, false).unwrap();
    assert_eq!((s.state.history.len(), s.state.episode), resumes_at, "stopped after {after} episodes");
    let (cfg, mut dir, state) = (s.cfg, s.dir, s.state);
    coadapt::run(&cfg, &mut dir, state, &mut ()).unwrap();

    for name in ["designs.csv", "best/policy.safetensors", "best/design.json"] {
        assert_eq!(common::read(full, name), common::read(cut, name), "{name} differs after resume");
    }
    assert_eq!(common::metrics_without_timing(full), common::metrics_without_timing(cut));
}

/// A stop in the middle of a design checkpoints there; resuming continues exactly, with the
/// individual networks, the individual buffer and every random stream where they were.
#[test]
fn a_stop_inside_a_design_resumes_exactly() {
    let (full, cut) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    common::run_to_end(smoke(6), full.path());
    stop_and_resume(full.path(), cut.path(), 4, (2, 1));
}

/// Bug: a stop in a design's last episode checkpointed before the end-of-design steps (robust
/// return, μ/σ after training, designs.csv) and the resumed run skipped them for good, leaving
/// that design's `robust_return` empty. The stop now comes after them, at the boundary.
#[test]
fn a_stop_in_a_designs_last_episode_finishes_the_design_first() {
    let full = tempfile::tempdir().unwrap();
    common::run_to_end(smoke(6), full.path());
    let (init, later) = (smoke(6).designs.episodes_init, smoke(6).designs.episodes);
    // The preset's last episode, the first chosen design's last one, the run's last one
    // (the resumed run then only finishes).
    for (after, at) in [(init, (1, init)), (init + later, (2, later)), (init + 2 * later, (3, later))] {
        let cut = tempfile::tempdir().unwrap();
        stop_and_resume(full.path(), cut.path(), after, at);
    }
}

/// The walker on the smoke budget with a minimum of steps per design and updates per step:
/// its random policy falls within 50 steps, and a preset's 400 steps take at least 8 episodes
/// where its budget is 3 (a chosen design's 250, at least 5 where it is 2).
fn walker_min_steps(seed: u64) -> Config {
    let mut cfg = smoke(seed);
    cfg.env = coadapt_env::EnvKind::Walker2d;
    (cfg.designs.min_steps_init, cfg.designs.min_steps) = (400, 250);
    cfg.designs.updates = coadapt::config::UpdateSchedule::PerStep;
    cfg
}

/// Steps of each training episode of a run, per design, from its metrics.
fn steps_per_design(dir: &std::path::Path) -> Vec<Vec<usize>> {
    let mut designs: Vec<Vec<usize>> = Vec::new();
    for line in common::metrics_without_timing(dir) {
        let (Some(design), Some(steps)) = (line.get("charts/design"), line.get("charts/steps")) else { continue };
        let (design, steps) = (design.as_f64().unwrap() as usize, steps.as_f64().unwrap() as usize);
        designs.resize_with(designs.len().max(design + 1), Vec::new);
        designs[design].push(steps);
    }
    designs
}

/// A design trains on past its episodes until they took its minimum of steps, and stops at the
/// first episode that reaches both.
#[test]
fn a_design_trains_until_its_minimum_of_steps() {
    let tmp = tempfile::tempdir().unwrap();
    let cfg = walker_min_steps(1);
    let state = common::run_to_end(cfg.clone(), tmp.path());
    each_design_ends_at_its_budget(&cfg, &state, tmp.path());
}

/// A divergence rolled back inside a design with a minimum of steps (Adam at lr 50, as in
/// `tests/guard.rs`; 2 collect-only episodes, so that the checkpoint it goes back to is from
/// before any update): the checkpoint brings the design's step count back with it, so every
/// design still ends at the first episode that meets its budget.
#[test]
fn a_rollback_under_a_minimum_of_steps_keeps_the_designs_count() {
    let tmp = tempfile::tempdir().unwrap();
    let mut cfg = walker_min_steps(5);
    (cfg.checkpoint.every_episodes, cfg.designs.initial_episodes) = (1, 2);
    (cfg.sac.q_lr, cfg.sac.policy_lr, cfg.guard.lr_factor) = (50.0, 50.0, 1e-4);
    let state = common::run_to_end(cfg.clone(), tmp.path());
    assert!(state.guard.rollbacks >= 1, "the critics did not diverge at lr 50?");
    each_design_ends_at_its_budget(&cfg, &state, tmp.path());
}

/// Asserts that each design of the run in `dir` ended at the first episode that met its
/// budget, and that the steps decided (more episodes than its `episodes`).
fn each_design_ends_at_its_budget(cfg: &Config, state: &coadapt::RunState, dir: &std::path::Path) {
    let steps = steps_per_design(dir);
    assert_eq!(steps.len(), cfg.designs.total);
    for (index, (design, record)) in steps.iter().zip(&state.history).enumerate() {
        let budget = cfg.designs.for_design(index);
        let total: usize = design.iter().sum();
        assert_eq!(design.len(), record.returns.len());
        assert!(budget.reached(design.len(), total), "design {index}: {design:?}");
        assert!(!budget.reached(design.len() - 1, total - design.last().unwrap()), "design {index} went on past its budget: {design:?}");
        assert!(design.len() > budget.episodes, "design {index}: the steps must have decided, {design:?}");
    }
}

/// Runs `cfg` with updates per episode, then per step, each in a directory of its own.
fn under_both_schedules(cfg: &Config) -> [tempfile::TempDir; 2] {
    use coadapt::config::UpdateSchedule;
    [UpdateSchedule::PerEpisode, UpdateSchedule::PerStep].map(|updates| {
        let (dir, mut cfg) = (tempfile::tempdir().unwrap(), cfg.clone());
        cfg.designs.updates = updates;
        common::run_to_end(cfg, dir.path());
        dir
    })
}

/// Where every episode runs its full length (the cheetah never ends one early), updates per
/// step are the updates per episode: the same run, bit for bit.
#[test]
fn updates_per_step_are_per_episode_where_episodes_run_full_length() {
    let [a, b] = under_both_schedules(&smoke(2));
    for name in ["designs.csv", "best/policy.safetensors"] {
        assert_eq!(common::read(a.path(), name), common::read(b.path(), name), "{name}");
    }
    assert_eq!(common::metrics_without_timing(a.path()), common::metrics_without_timing(b.path()));
}

/// Where episodes end early the schedules differ: per step, a 20-step episode of a 50-step
/// budget is followed by 2/5 of the updates, so the walker's run is another run.
#[test]
fn updates_per_step_change_a_run_whose_episodes_end_early() {
    let [a, b] = under_both_schedules(&walker_min_steps(3));
    assert_ne!(common::read(a.path(), "best/policy.safetensors"), common::read(b.path(), "best/policy.safetensors"));
}

/// A stop past a design's episodes but short of its steps checkpoints there (its step count
/// with it); the resumed run ends the design where the uninterrupted one does, bit for bit.
#[test]
fn a_stop_short_of_a_designs_minimum_of_steps_resumes_exactly() {
    let (full, cut) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    let state = common::run_to_end(walker_min_steps(6), full.path());
    let first = state.history[0].returns.len();
    let after = first - 1;
    assert!(after > walker_min_steps(6).designs.episodes_init, "the stop must fall past the preset's episodes: {first}");
    stop_and_resume_run(walker_min_steps(6), full.path(), cut.path(), after, (1, after));
}

/// Bug: a config names a spec file by path, and a spec edited after a run started made its
/// resumed run another run, silently. The run directory now records the body (`body/`), and
/// a resume with another spec or model is refused (exit 2) naming the record that differs;
/// with the spec restored it resumes; every shipped body records and reads back.
#[test]
fn resuming_after_the_body_spec_changed_is_refused() {
    let bodies = tempfile::tempdir().unwrap();
    let examples = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../examples/bodies");
    for file in ["crawler.toml", "crawler.xml"] {
        std::fs::copy(examples.join(file), bodies.path().join(file)).unwrap();
    }
    let spec = bodies.path().join("crawler.toml");
    let mut cfg = smoke(1);
    cfg.env = coadapt_env::EnvKind::from_spec(&spec).unwrap();
    cfg.designs.total = 1;
    let run = tempfile::tempdir().unwrap();
    common::run_to_end(cfg, run.path());
    std::fs::remove_file(run.path().join("DONE")).unwrap();
    let original = std::fs::read_to_string(&spec).unwrap();
    let xml = bodies.path().join("crawler.xml");
    let model = std::fs::read_to_string(&xml).unwrap();
    for (file, edit) in [("body/spec.toml", &spec), ("body/model.xml", &xml)] {
        let text = std::fs::read_to_string(edit).unwrap();
        let changed = if edit == &spec {
            text.replace("ctrl_cost = 0.01", "ctrl_cost = 0.02")
        } else {
            text.replace("density=\"500\"", "density=\"600\"")
        };
        assert_ne!(changed, text, "the edit of {file} must change something");
        std::fs::write(edit, changed).unwrap();
        let err = session::resume(run.path(), None, false).err().expect("refused");
        assert!(err.is_usage() && err.to_string().contains(file), "{err}");
        std::fs::write(&spec, &original).unwrap();
        std::fs::write(&xml, &model).unwrap();
    }
    assert!(session::resume(run.path(), None, false).is_ok(), "the spec restored, the run resumes");
    // The record is compared as data: another TOML layout of the same spec is the same body.
    let record = run.path().join("body/spec.toml");
    let spec_text = std::fs::read_to_string(&record).unwrap();
    std::fs::write(&record, format!("# laid out anew\n\n{spec_text}")).unwrap();
    assert!(session::resume(run.path(), None, false).is_ok(), "a layout change is no change");
    for kind in coadapt_env::EnvKind::SHIPPED {
        let (dir, mut cfg) = (tempfile::tempdir().unwrap(), smoke(1));
        cfg.env = kind.clone();
        drop(session::start(cfg, dir.path()).unwrap());
        let model = String::from_utf8(common::read(dir.path(), "body/model.xml")).unwrap();
        assert_eq!(model, kind.mjcf(kind.design_space().default_design()).unwrap(), "{kind}");
        assert!(session::resume(dir.path(), None, false).is_ok(), "{kind}");
    }
}

/// Bug: with updates per step, a short episode whose share of the population updates rounds
/// to 0 logged `losses/pop_*` of 0, as if the critics fitted perfectly. A side that runs no
/// update now logs nothing. 1 population update per 50 steps: a walker episode of 10–40 steps
/// that crosses no multiple of 50 gets none.
#[test]
fn a_side_with_no_updates_logs_no_losses() {
    let tmp = tempfile::tempdir().unwrap();
    let mut cfg = walker_min_steps(4);
    cfg.designs.pop_updates = 1;
    common::run_to_end(cfg, tmp.path());
    let trained: Vec<serde_json::Value> =
        common::metrics_without_timing(tmp.path()).into_iter().filter(|m| m.get("losses/q1").is_some()).collect();
    let with_pop = trained.iter().filter(|m| m.get("losses/pop_q1").is_some()).count();
    assert!(with_pop > 0 && with_pop < trained.len(), "{with_pop} of {} trained episodes log population losses", trained.len());
    assert!(trained.iter().all(|m| m.get("losses/pop_q1").is_none_or(|v| v.as_f64() != Some(0.0))));
}

/// Under `designs.score = "median"`, `best/` holds the trained design of the highest median
/// evaluation return (the first of equals), named with that median, and its final policy: that
/// policy, replayed from the run's robust reset seeds, scores the design's robust return.
#[test]
fn under_the_median_score_best_is_the_highest_median_design_with_its_final_policy() {
    use coadapt::config::Score;
    use coadapt::rundir::{BestDesign, median_return};
    let tmp = tempfile::tempdir().unwrap();
    let mut cfg = smoke(2);
    cfg.designs.score = Score::Median;
    let state = common::run_to_end(cfg.clone(), tmp.path());
    let medians: Vec<f32> = state.history.iter().map(|r| median_return(&r.returns)).collect();
    let top = (0..medians.len()).fold(0, |top, i| if medians[i] > medians[top] { i } else { top });
    let best: BestDesign = serde_json::from_slice(&common::read(tmp.path(), "best/design.json")).unwrap();
    let record = &state.history[top];
    assert_eq!(best.index, top, "medians {medians:?}");
    assert_eq!(best.median_return, Some(medians[top]));
    assert_eq!((best.episode, best.eval_return), (record.returns.len() - 1, *record.returns.last().unwrap()));
    assert_eq!(state.best.as_ref(), Some(&best), "the state holds what best/ says");

    let (policy, xi) = coadapt_sac::Policy::load(&tmp.path().join("best/policy.safetensors")).unwrap();
    assert_eq!(xi, record.xi);
    let mut env = cfg.env.build_with(&xi).unwrap();
    let seeds = coadapt::state::robust_eval_seeds(cfg.seed, cfg.designs.robust_evals);
    let (mut obs, mut actions, mut scratch) = (coadapt_nn::Matrix::default(), coadapt_nn::Matrix::default(), Default::default());
    let mut total = 0.0;
    for &seed in &seeds {
        let played = coadapt_env::rollout(env.as_mut(), seed, cfg.designs.steps_per_episode, |o, a| {
            obs.resize(1, o.len());
            obs.data.copy_from_slice(o);
            policy.deterministic(&obs, &mut actions, &mut scratch);
            a.copy_from_slice(&actions.data);
        })
        .unwrap();
        total += played.episode_return;
    }
    let robust = record.robust_return.expect("smoke measures robust returns");
    let replayed = total / seeds.len() as f32;
    assert!((replayed - robust).abs() <= 1e-4 * robust.abs().max(1.0), "replayed {replayed}, robust return {robust}");
}
