//! Shared presets (issue 12 §2): the methods of a seed trained together on their presets, then
//! each alone, end exactly as each run from scratch.

mod common;

use coadapt::presets::{self, Shared};
use coadapt::{Config, Observer, RunError, session};
use std::path::Path;

/// A change to every member's config: none, [`walker_min_steps`] or [`median_score`].
type Edit = fn(&mut Config);

/// Designs ranked by their median evaluation return, which decides `best/` at each design's end.
fn median_score(cfg: &mut Config) {
    cfg.designs.score = coadapt::config::Score::Median;
}

/// The walker with a minimum of steps (200 a preset: at least 4 of its episodes of up to 50
/// steps, more as it falls) and updates per step.
fn walker_min_steps(cfg: &mut Config) {
    cfg.env = coadapt_env::EnvKind::Walker2d;
    (cfg.designs.min_steps_init, cfg.designs.min_steps) = (200, 100);
    cfg.designs.updates = coadapt::config::UpdateSchedule::PerStep;
}

/// The three methods of the CPU comparison at smoke size: 2 presets of 3 episodes (a
/// checkpoint every 2 episodes), then 2 chosen designs.
fn member(name: &str) -> Config {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs").join(format!("{name}.toml"));
    let mut cfg = Config::load(path.to_str().unwrap()).unwrap();
    let smoke = Config::load("smoke").unwrap();
    (cfg.designs, cfg.buffers, cfg.sac) = (smoke.designs, smoke.buffers, smoke.sac);
    (cfg.designs.presets, cfg.designs.total) = (2, 4);
    (cfg.method.pso, cfg.method.start_states) = (smoke.method.pso, smoke.method.start_states);
    cfg.checkpoint.every_episodes = 2;
    cfg.seed = 3;
    cfg
}

const METHODS: [&str; 3] = ["baseline", "qprime-p0.2", "qprime-p0"];

/// Asks to stop after `after` episodes, as Ctrl-C does.
struct StopAfter {
    after: usize,
    seen: usize,
}

impl Observer for StopAfter {
    fn episode_finished(&mut self, _design: usize, _episode: usize, _steps: usize, _eval_return: f32) {
        self.seen += 1;
    }
    fn stop_requested(&mut self) -> bool {
        self.seen == self.after
    }
}

/// Each member's run, its presets trained together with the others' (stopped in the middle of
/// the second preset and resumed there), then run alone to its end, equals the same run from
/// scratch: designs (μ and σ included), every metric, the best policy and the last checkpoint.
#[test]
fn a_forked_run_ends_as_the_same_run_from_scratch() {
    fork_and_compare(from_scratch(|_| {}).path(), 4, |_| {});
}

/// The same where a preset trains for a minimum of steps: the stop after 4 episodes falls past
/// the first preset's 3 episodes, short of its steps.
#[test]
fn a_forked_run_with_a_minimum_of_steps_ends_as_from_scratch() {
    let scratch = from_scratch(walker_min_steps);
    let csv = String::from_utf8(common::read(&scratch.path().join("baseline"), "designs.csv")).unwrap();
    let column = csv.lines().next().unwrap().split(',').position(|c| c == "episodes").unwrap();
    let first: usize = csv.lines().nth(1).unwrap().split(',').nth(column).unwrap().parse().unwrap();
    assert!(first > 4, "the first preset took {first} episodes: the stop must fall inside it");
    fork_and_compare(scratch.path(), 4, walker_min_steps);
}

/// The same under the median score.
#[test]
fn a_forked_run_under_the_median_score_ends_as_from_scratch() {
    fork_and_compare(from_scratch(median_score).path(), 4, median_score);
}

/// Members whose scores differ share their presets (the score changes no training), and each
/// keeps its `best/` by its own score, not the lead's: the lead (reference score) the policy
/// of its best evaluation, the others the preset of the highest median, named with it.
#[test]
fn members_keep_best_by_their_own_score() {
    let shared = tempfile::tempdir().unwrap();
    let start = |(i, n): (usize, &&str)| {
        let cfg = if i == 0 { member(n) } else { edited(n, median_score) };
        session::start(cfg, &shared.path().join(n)).unwrap()
    };
    let mut members: Vec<session::Session> = METHODS.iter().enumerate().map(start).collect();
    assert_eq!(presets::run_shared(&mut members, &mut ()).unwrap(), Shared::Done);
    let best = |m: &session::Session| -> coadapt::rundir::BestDesign {
        serde_json::from_slice(&common::read(m.dir.root(), "best/design.json")).unwrap()
    };
    let returns: Vec<&[f32]> = members[0].state.history.iter().map(|r| r.returns.as_slice()).collect();
    let lead = best(&members[0]);
    let top_eval = returns.iter().flat_map(|r| r.iter()).copied().fold(f32::NAN, f32::max);
    assert_eq!((lead.eval_return, lead.median_return), (top_eval, None));
    let medians: Vec<f32> = returns.iter().map(|r| coadapt::rundir::median_return(r)).collect();
    let top = if medians[1] > medians[0] { 1 } else { 0 };
    for m in &members[1..] {
        let kept = best(m);
        assert_eq!((kept.index, kept.median_return), (top, Some(medians[top])), "{}: medians {medians:?}", m.dir.root().display());
    }
}

/// Bug: a stop in a preset's last episode checkpointed before the end-of-design steps, so the
/// resumed members skipped that preset's robust return and μ/σ after training for good (and
/// Q′'s assessment draws, shifting its later designs). The stop now comes after them.
#[test]
fn a_fork_stopped_in_a_presets_last_episode_ends_as_from_scratch() {
    let scratch = from_scratch(|_| {});
    let episodes = member("baseline").designs.episodes_init;
    // The first preset's last episode, and the last preset's (the phase's last).
    for after in [episodes, 2 * episodes] {
        fork_and_compare(scratch.path(), after, |_| {});
    }
}

/// Each of [`METHODS`] (its config edited by `edit`) run alone from scratch, in a folder of
/// its name.
fn from_scratch(edit: Edit) -> tempfile::TempDir {
    let scratch = tempfile::tempdir().unwrap();
    for name in METHODS {
        common::run_to_end(edited(name, edit), &scratch.path().join(name));
    }
    scratch
}

/// [`member`] `name`, edited.
fn edited(name: &str, edit: Edit) -> Config {
    let mut cfg = member(name);
    edit(&mut cfg);
    cfg
}

/// Trains the presets of [`METHODS`] shared, stopped after `after` episodes and resumed, then
/// each run alone to its end, and asserts each equals its run from scratch in `scratch`.
fn fork_and_compare(scratch: &Path, after: usize, edit: Edit) {
    let shared = tempfile::tempdir().unwrap();
    let mut members: Vec<session::Session> =
        METHODS.iter().map(|n| session::start(edited(n, edit), &shared.path().join(n)).unwrap()).collect();
    let stopped = presets::run_shared(&mut members, &mut StopAfter { after, seen: 0 });
    assert!(matches!(stopped, Err(RunError::Interrupted { .. })), "{stopped:?}");
    drop(members);

    let mut members: Vec<session::Session> =
        METHODS.iter().map(|n| session::resume(&shared.path().join(n), None, false).unwrap()).collect();
    assert_eq!(members[0].state.global_episode, after as u64, "resumed at the stop");
    let budget = member("baseline").designs;
    let rest = presets::run_shared(&mut members, &mut ()).unwrap();
    if after < budget.presets * budget.episodes_init {
        assert_eq!(rest, Shared::Done);
    } else {
        assert_eq!(rest, Shared::Past("baseline".into()));
    }
    // The last preset has had its budget (3 episodes, and its steps where it has a minimum).
    let finished = |m: &session::Session| m.cfg.designs().for_design(1).reached(m.state.episode, m.state.design_steps);
    assert!(members.iter().all(|m| m.state.history.len() == 2 && finished(m)), "stops after the last preset");
    drop(members);

    for name in METHODS {
        let s = session::resume(&shared.path().join(name), None, false).unwrap();
        let (cfg, mut dir) = (s.cfg, s.dir);
        coadapt::run(&cfg, &mut dir, s.state, &mut ()).unwrap();
        let (a, b) = (scratch.join(name), shared.path().join(name));
        for file in ["designs.csv", "best/policy.safetensors", "best/design.json", "DONE"] {
            assert!(common::read(&a, file) == common::read(&b, file), "{name}: {file} differs");
        }
        assert_eq!(common::metrics_without_timing(&a), common::metrics_without_timing(&b), "{name}: metrics");
        let (ca, cb) = (common::newest_checkpoint(&a), common::newest_checkpoint(&b));
        assert_eq!(ca.file_name(), cb.file_name());
        for file in ["pop.safetensors", "ind.safetensors", "buffers.bin", "start_states.bin"] {
            assert!(common::read(&ca, file) == common::read(&cb, file), "{name}: checkpoint {file} differs");
        }
        // The state without the logs' byte lengths, which count the digits of `charts/sps`.
        let state = |dir: &Path| {
            let mut v: serde_json::Value = serde_json::from_slice(&common::read(dir, "state.json")).unwrap();
            v.as_object_mut().unwrap().remove("logs");
            v
        };
        assert_eq!(state(&ca), state(&cb), "{name}: checkpoint state");
    }
    let q = String::from_utf8(common::read(&shared.path().join("qprime-p0.2"), "metrics.jsonl")).unwrap();
    assert!(q.contains("\"losses/q_prime\""), "the member's own critic is trained and logged in the shared phase");
}

/// Members whose preset phases differ, or that stand at different points, train alone: the
/// shared phase touches nothing of theirs.
#[test]
fn members_that_cannot_share_are_left_alone() {
    let tmp = tempfile::tempdir().unwrap();
    let start = |name: &str, cfg: Config| session::start(cfg, &tmp.path().join(name)).unwrap();
    let mut longer = member("qprime-p0.2");
    longer.designs.episodes_init += 1;
    let mut members = vec![start("a", member("baseline")), start("b", longer)];
    assert!(matches!(presets::run_shared(&mut members, &mut ()).unwrap(), Shared::NotShareable(why) if why.contains("other presets")));
    assert_eq!(members[0].state.global_episode, 0);

    let mut ensemble = member("ensemble-3");
    ensemble.name = "ensemble-3".into();
    let mut members = vec![start("c", member("baseline")), start("d", ensemble)];
    assert!(matches!(presets::run_shared(&mut members, &mut ()).unwrap(), Shared::NotShareable(why) if why.contains("ensemble")));

    // A member stopped after 2 episodes of its own stands at another point than a fresh one.
    let s = start("f", member("qprime-p0"));
    let (cfg, mut dir) = (s.cfg, s.dir);
    assert!(coadapt::run(&cfg, &mut dir, s.state, &mut StopAfter { after: 2, seen: 0 }).is_err());
    let mut members = vec![start("e", member("baseline")), session::resume(&tmp.path().join("f"), None, false).unwrap()];
    let shared = presets::run_shared(&mut members, &mut ()).unwrap();
    assert!(matches!(&shared, Shared::NotShareable(why) if why.contains("another point")), "{shared:?}");
    assert_eq!(members[0].state.global_episode, 0);
}

/// When a member's divergence guard fires in the shared phase, the members part: each then
/// resumes alone from its last checkpoint and meets the divergence as its own run does (here
/// `guard.action = "log"` on a limit every episode crosses), ending as that run from scratch.
#[test]
fn members_part_where_a_guard_fires_and_end_as_their_own_runs() {
    let (scratch, shared) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    let logging = |name: &str| {
        let mut cfg = member(name);
        cfg.guard.action = coadapt::guard::GuardAction::Log;
        cfg.guard.max_abs_q = 1e-9;
        cfg
    };
    let names = ["baseline", "qprime-p0.2"];
    let mut members: Vec<session::Session> = names.iter().map(|n| session::start(logging(n), &shared.path().join(n)).unwrap()).collect();
    let parted = presets::run_shared(&mut members, &mut ()).unwrap();
    assert!(matches!(&parted, Shared::Parted(why) if why.contains("charts/q1_mean")), "{parted:?}");
    drop(members);
    for name in names {
        common::run_to_end(logging(name), &scratch.path().join(name));
        let s = session::resume(&shared.path().join(name), None, false).unwrap();
        let (cfg, mut dir) = (s.cfg, s.dir);
        coadapt::run(&cfg, &mut dir, s.state, &mut ()).unwrap();
        let (a, b) = (scratch.path().join(name), shared.path().join(name));
        assert!(common::read(&a, "designs.csv") == common::read(&b, "designs.csv"), "{name}: designs differ");
        let metrics = common::metrics_without_timing(&a);
        assert!(metrics.iter().any(|m| m.get("guard/diverged_value").is_some()), "the guard logged");
        assert_eq!(metrics, common::metrics_without_timing(&b), "{name}: metrics");
    }
}
