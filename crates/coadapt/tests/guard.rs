//! The divergence guard end to end: an exploding critic or NaN data in a batch is rolled back
//! to the last checkpoint with a smaller step, and a run that keeps diverging stops with a
//! clear error; `guard.action` = "log" records a divergence and trains on, "stop" ends the run.

use coadapt::guard::{self, GuardAction, GuardParams};
use coadapt::{Config, EpisodeLosses, RunError, session};
use std::path::Path;

/// `smoke` with a checkpoint after every episode, so that there is always one to go back to.
fn smoke() -> Config {
    let mut cfg = Config::load("smoke").unwrap();
    cfg.checkpoint.every_episodes = 1;
    cfg
}

fn run(cfg: Config, out: &Path) -> Result<coadapt::RunState, RunError> {
    let s = session::start(cfg, out).unwrap();
    let (cfg, mut dir, state) = (s.cfg, s.dir, s.state);
    coadapt::run(&cfg, &mut dir, state, &mut ())
}

/// `guard/rollbacks` values logged in metrics.jsonl.
fn rollbacks_logged(dir: &Path) -> Vec<f64> {
    let text = std::fs::read_to_string(dir.join("metrics.jsonl")).unwrap();
    text.lines().filter_map(|l| serde_json::from_str::<serde_json::Value>(l).unwrap().get("guard/rollbacks")?.as_f64()).collect()
}

/// Adam at lr 50 throws the critics' weights far off in one episode (losses ≫ 1e4); at
/// 50 × 1e-4 = 5e-3 they learn. The guard must go back and finish the run at the smaller step.
#[test]
fn an_exploding_critic_is_rolled_back_with_a_smaller_step() {
    let tmp = tempfile::tempdir().unwrap();
    let mut cfg = smoke();
    cfg.sac.q_lr = 50.0;
    cfg.sac.policy_lr = 50.0;
    cfg.guard.lr_factor = 1e-4;
    let state = run(cfg.clone(), tmp.path()).expect("the guard recovers the run");
    assert_eq!(state.history.len(), cfg.designs.total);
    assert!(state.guard.rollbacks >= 1, "the critics did not diverge at lr 50?");
    assert_eq!(state.guard.lr_scale, 1e-4f32.powi(state.guard.rollbacks as i32));
    let logged = rollbacks_logged(tmp.path());
    assert_eq!(logged.len(), state.guard.rollbacks as usize, "each rollback is logged once: {logged:?}");
    assert!(tmp.path().join("DONE").is_file());
}

/// A limit no loss can stay under: every training episode diverges, so after
/// `max_rollbacks` rollbacks the run stops with an error naming the loss, and its last
/// checkpoint still loads (it can be resumed with other settings).
#[test]
fn a_run_that_keeps_diverging_stops_after_max_rollbacks() {
    let tmp = tempfile::tempdir().unwrap();
    let mut cfg = smoke();
    cfg.guard = GuardParams { max_critic_loss: 1e-30, max_rollbacks: 2, ..GuardParams::default() };
    let Err(err) = run(cfg.clone(), tmp.path()) else { panic!("a run under an impossible limit finished") };
    let message = err.to_string();
    assert!(matches!(err, RunError::Diverged { .. }), "{message}");
    assert!(message.contains("losses/q1") && message.contains("after 2 rollbacks"), "{message}");
    assert_eq!(rollbacks_logged(tmp.path()), [1.0, 2.0]);
    let mut dir = coadapt::RunDir::open(tmp.path()).unwrap();
    let restored = coadapt::checkpoint::load_latest(&mut dir, &cfg.check().unwrap()).unwrap();
    assert!(restored.is_some(), "the last good checkpoint survives");
}

/// NaN or ±inf anywhere in an episode's losses is a divergence, as are values over the limits;
/// healthy values are not.
#[test]
fn non_finite_and_exploding_values_are_divergences() {
    let params = GuardParams::default();
    let healthy = EpisodeLosses { ind: Some(Default::default()), pop: Some(Default::default()), ..Default::default() };
    assert_eq!(guard::check(&params, &healthy), None);
    type Poison = fn(&mut EpisodeLosses);
    let cases: [(Poison, &str); 5] = [
        (|l| l.pop.as_mut().unwrap().q1 = f32::NAN, "losses/pop_q1"),
        (|l| l.ind.as_mut().unwrap().q2 = 2e4, "losses/q2"),
        (|l| l.ind.as_mut().unwrap().policy = f32::INFINITY, "losses/policy"),
        (|l| l.critics = coadapt::CriticLosses(vec![("losses/q_prime", f32::NAN)]), "losses/q_prime"),
        (|l| l.pop.as_mut().unwrap().q1_mean = -1e6, "charts/pop_q1_mean"),
    ];
    for (poison, what) in cases {
        let mut l = healthy.clone();
        poison(&mut l);
        assert_eq!(guard::check(&params, &l).map(|d| d.what), Some(what));
    }
}

/// A run of `cfg` cut after its second design and loaded back, about to choose its third: the
/// session, ready to run on.
fn cut_after_two_designs(mut cfg: Config, out: &Path) -> session::Session {
    let total = cfg.designs.total;
    cfg.designs.total = 2;
    run(cfg.clone(), out).unwrap();
    std::fs::remove_file(out.join("DONE")).unwrap();
    cfg.designs.total = total;
    session::resume(out, Some(cfg), true).unwrap()
}

/// [`cut_after_two_designs`] of `smoke` without checkpoints inside designs: the newest one is
/// the boundary's, clean of whatever is stored after it.
fn cut_at_the_boundary_checkpoint(out: &Path) -> session::Session {
    let mut cfg = smoke();
    cfg.checkpoint.every_episodes = 0;
    cut_after_two_designs(cfg, out)
}

/// Stores `n` transitions of the current design whose reward is NaN in the buffers, as a
/// memory fault or a bug upstream of the buffers would (the envs never emit one).
fn poison(state: &mut coadapt::RunState, n: usize) {
    let starts = state.buffers.start_states();
    let (obs, _) = starts.get(starts.len() - 1).unwrap();
    let obs = obs.to_vec();
    let action = vec![0.0; state.pop.policy.act_dim()];
    for _ in 0..n {
        let t = coadapt_sac::Transition { obs: &obs, action: &action, reward: f32::NAN, next_obs: &obs, terminal: false };
        state.buffers.push(&t).unwrap();
    }
}

/// Every tensor of the newest checkpoint's networks is finite.
fn newest_checkpoint_is_finite(dir: &Path) -> bool {
    let mut ckpts: Vec<_> = std::fs::read_dir(dir.join("checkpoints")).unwrap().map(|e| e.unwrap().path()).collect();
    ckpts.sort();
    ["pop.safetensors", "ind.safetensors"].iter().all(|file| {
        let bytes = std::fs::read(ckpts.last().unwrap().join(file)).unwrap();
        coadapt_nn::from_safetensors_bytes(&bytes).unwrap().values().all(|(_, v)| v.iter().all(|x| x.is_finite()))
    })
}

/// Fault injection: NaN rewards reach the batches after the last checkpoint (the design
/// boundary: no checkpoints inside designs here, else the next one would store them). The
/// losses turn NaN, the guard rolls back to that clean checkpoint, and the run finishes with
/// finite networks.
#[test]
fn a_nan_in_a_batch_is_rolled_back_and_the_run_finishes() {
    let tmp = tempfile::tempdir().unwrap();
    let s = cut_at_the_boundary_checkpoint(tmp.path());
    let (cfg, mut dir, mut state) = (s.cfg, s.dir, s.state);
    poison(&mut state, 500);
    let state = coadapt::run(&cfg, &mut dir, state, &mut ()).expect("the guard recovers the run");
    assert_eq!(state.guard.rollbacks, 1);
    assert_eq!(rollbacks_logged(tmp.path()), [1.0]);
    assert!(tmp.path().join("DONE").is_file());
    assert!(newest_checkpoint_is_finite(tmp.path()));
}

/// Bug: a rollback restored the state's best design but left `best/` as the discarded stretch
/// had written it, so `best/design.json` and its policy named an evaluation the run no longer
/// had. Checkpoints now hold best/'s policy, and loading one puts `best/` back with the state.
#[test]
fn a_rollback_puts_best_back_as_its_checkpoint_held_it() {
    let tmp = tempfile::tempdir().unwrap();
    let s = cut_at_the_boundary_checkpoint(tmp.path());
    let (cfg, mut dir, mut state) = (s.cfg, s.dir, s.state);
    // A best at the checkpoint that no later episode beats (smoke learns nothing to speak of).
    let mut best_at_checkpoint = state.best.clone().expect("two designs evaluated");
    best_at_checkpoint.eval_return = 1e9;
    state.best = Some(best_at_checkpoint.clone());
    coadapt::checkpoint::save(&mut dir, &cfg, &mut state).unwrap();
    let policy_at_checkpoint = std::fs::read(tmp.path().join("best/policy.safetensors")).unwrap();
    // The third design's first episode only collects and evaluates: with no best known, it
    // writes best/; its second, training on NaN, is rolled back to the boundary.
    state.best = None;
    poison(&mut state, 500);
    let state = coadapt::run(&cfg, &mut dir, state, &mut ()).expect("the guard recovers the run");
    assert_eq!(state.guard.rollbacks, 1);
    assert_eq!(state.best.as_ref(), Some(&best_at_checkpoint));
    let on_disk: coadapt::rundir::BestDesign =
        serde_json::from_slice(&std::fs::read(tmp.path().join("best/design.json")).unwrap()).unwrap();
    assert_eq!(on_disk, best_at_checkpoint);
    assert!(std::fs::read(tmp.path().join("best/policy.safetensors")).unwrap() == policy_at_checkpoint);
}

/// The same NaN rewards inside the newest checkpoint: each rollback restores them, so every
/// retry diverges again and the run stops after `max_rollbacks` with an error naming the NaN
/// loss, its networks never written non-finite.
#[test]
fn a_nan_in_the_checkpointed_data_stops_the_run_after_max_rollbacks() {
    let tmp = tempfile::tempdir().unwrap();
    let s = cut_after_two_designs(smoke(), tmp.path());
    let (cfg, mut dir, mut state) = (s.cfg, s.dir, s.state);
    poison(&mut state, 500);
    coadapt::checkpoint::save(&mut dir, &cfg, &mut state).unwrap();
    let Err(err) = coadapt::run(&cfg, &mut dir, state, &mut ()) else { panic!("a run on NaN data finished") };
    let message = err.to_string();
    assert!(matches!(err, RunError::Diverged { .. }), "{message}");
    assert!(message.contains("NaN") && message.contains(&format!("after {} rollbacks", cfg.guard().max_rollbacks)), "{message}");
    assert!(newest_checkpoint_is_finite(tmp.path()));
}

/// Lines of metrics.jsonl that carry `key`.
fn lines_with(dir: &Path, key: &str) -> Vec<serde_json::Value> {
    let text = std::fs::read_to_string(dir.join("metrics.jsonl")).unwrap();
    text.lines().map(|l| serde_json::from_str::<serde_json::Value>(l).unwrap()).filter(|v| v.get(key).is_some()).collect()
}

/// `guard.action = "log"` under a limit no loss stays under: every training episode is a
/// divergence, recorded in the episode it happened in, and the run trains on to the end with
/// its losses logged as they were (before, every divergence was rolled back, so a
/// reproduction could not show a blow-up as it happened).
#[test]
fn a_logged_divergence_is_recorded_and_training_goes_on() {
    let tmp = tempfile::tempdir().unwrap();
    let mut cfg = smoke();
    cfg.guard = GuardParams { max_critic_loss: 1e-30, action: GuardAction::Log, ..GuardParams::default() };
    let state = run(cfg.clone(), tmp.path()).expect("a logged divergence does not stop the run");
    assert!(tmp.path().join("DONE").is_file());
    assert_eq!(state.guard, coadapt::guard::GuardState::default(), "nothing rolled back, no learning rate cut");
    assert!(rollbacks_logged(tmp.path()).is_empty());
    let trained: Vec<u64> = lines_with(tmp.path(), "losses/q1").iter().map(|v| v["step"].as_u64().unwrap()).collect();
    let logged: Vec<u64> = lines_with(tmp.path(), "guard/diverged_at").iter().map(|v| v["step"].as_u64().unwrap()).collect();
    assert!(!trained.is_empty());
    assert_eq!(logged, trained, "one divergence per training episode, at its step");
}

/// `guard.action = "stop"`: the first divergence ends the run with the error naming the
/// loss, no rollback tried.
#[test]
fn a_divergence_stops_the_run_when_the_action_is_stop() {
    let tmp = tempfile::tempdir().unwrap();
    let mut cfg = smoke();
    cfg.guard = GuardParams { max_critic_loss: 1e-30, action: GuardAction::Stop, ..GuardParams::default() };
    let Err(err) = run(cfg, tmp.path()) else { panic!("a run under an impossible limit finished") };
    let message = err.to_string();
    assert!(matches!(err, RunError::Diverged { .. }), "{message}");
    assert!(message.contains("losses/q1") && message.contains("guard.action = \"stop\""), "{message}");
    assert!(rollbacks_logged(tmp.path()).is_empty());
    assert!(!tmp.path().join("DONE").exists());
}

/// The action reads from a config file, "rollback" when absent; another word is refused
/// with the field named.
#[test]
fn the_action_reads_from_the_guard_section() {
    assert_eq!(Config::load("smoke").unwrap().guard.action, GuardAction::Rollback);
    let cfg = Config::from_toml("base = \"smoke\"\n[guard]\naction = \"log\"\n").unwrap();
    assert_eq!(cfg.guard.action, GuardAction::Log);
    let err = Config::from_toml("base = \"smoke\"\n[guard]\naction = \"repair\"\n").unwrap_err().to_string();
    assert!(err.contains("guard.action (line 3)") && err.contains("rollback"), "{err}");
}
