//! Real learning, asserted: a short HalfCheetah run must beat random actions by a clear margin.

use coadapt::{Config, session};
use coadapt_env::{EnvKind, random_policy, rollout};

/// Mean return of uniformly random actions on the default cheetah (the reward max(vx/10, 0)
/// pays for jitter, so this is not zero: ~12 per 1000 steps).
fn random_return(episodes: u64) -> f32 {
    let mut env = EnvKind::HalfCheetah.build();
    let total: f32 =
        (0..episodes).map(|seed| rollout(env.as_mut(), seed, 1000, random_policy(seed)).expect("rollout").episode_return).sum();
    total / episodes as f32
}

/// One design, 30 episodes of 1000 steps with one update per step on 2×64 networks: about
/// 30 s of CPU. Measured with this seed: the evaluation return passes 100 after ~16 episodes and
/// ends above 200 (random: ~12).
#[test]
fn a_short_cheetah_run_beats_random_actions() {
    let mut cfg = Config::load("smoke").unwrap();
    cfg.seed = 1;
    cfg.designs.total = 1;
    cfg.designs.presets = 1;
    cfg.designs.episodes_init = 30;
    cfg.designs.initial_episodes = 2;
    cfg.designs.steps_per_episode = 1000;
    cfg.designs.ind_updates = 1000;
    cfg.designs.pop_updates = 0;
    cfg.buffers.ind_batch_from_individual = 230;
    cfg.buffers.ind_batch_from_population = 26;
    cfg.sac.q_hidden = vec![64, 64];
    cfg.sac.policy_hidden = vec![64, 64];

    let dir = tempfile::tempdir().unwrap();
    let s = session::start(cfg, dir.path()).unwrap();
    let (cfg, mut run_dir, state) = (s.cfg, s.dir, s.state);
    let state = coadapt::run(&cfg, &mut run_dir, state, &mut ()).unwrap();

    let returns = &state.history[0].returns;
    let last5 = returns[returns.len() - 5..].iter().sum::<f32>() / 5.0;
    let random = random_return(5);
    assert!(
        last5 > 4.0 * random && last5 > random + 50.0,
        "mean eval return of the last 5 episodes {last5:.1} vs random {random:.1}; all: {returns:?}"
    );
}
