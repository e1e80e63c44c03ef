//! The co-adaptation loop: Alg. 2 (Luck et al. 2019) and Alg. 4 (Q′) of the seed, in one function.

use crate::RunError;
use crate::checkpoint;
use crate::config::{Budget, Score, ValidConfig};
use crate::critics::uncertainty_source;
use crate::guard::{self, GuardAction, GuardState};
use crate::losses::{CriticLosses, EpisodeLosses};
use crate::rundir::{BestDesign, DesignKind, DesignRecord, RunDir, median_return};
use crate::state::{RunState, Streams, robust_eval_seeds};
use coadapt_design::{DesignChoice, Observed, Phase, estimate_at, sample_rows};
use coadapt_env::Env;
use coadapt_nn::Matrix;
use coadapt_sac::{Batch, Losses, PolicySample, ReplayBuffers, Sac, Transition};
use rand::RngCore;
use std::time::Instant;

/// What the loop reports while it runs (progress bars, logs); `()` ignores everything.
pub trait Observer {
    /// A design was chosen and training on it for `budget` starts (or resumes at `episode`).
    fn design_started(&mut self, _record: &DesignRecord, _budget: Budget, _episode: usize) {}
    /// One training episode of `steps` environment steps and its evaluation finished.
    fn episode_finished(&mut self, _design: usize, _episode: usize, _steps: usize, _eval_return: f32) {}
    /// A design's training and its robust evaluation finished, and the design boundary's
    /// checkpoint is written.
    fn design_finished(&mut self, _record: &DesignRecord) {}
    /// Asked after every episode (after the end-of-design steps when it is a design's last):
    /// true makes the loop checkpoint and return [`RunError::Interrupted`] (the CLI answers
    /// SIGINT/SIGTERM this way).
    fn stop_requested(&mut self) -> bool {
        false
    }
}

impl Observer for () {}

/// Runs (or continues) the experiment described by `cfg` in `dir` until every design has been
/// trained, checkpointing at each design boundary. Returns the final state.
pub fn run(cfg: &ValidConfig, dir: &mut RunDir, mut s: RunState, obs: &mut dyn Observer) -> Result<RunState, RunError> {
    crate::arithmetic::record(dir, cfg, s.global_episode)?;
    let mut env = cfg.env().build();
    let mut batches = Batches::default();
    let mut acting = Acting::default();
    'designs: loop {
        // Alg. 2 line 3: a new design once the current one has had all its episodes.
        if s.design_finished(cfg) {
            if s.history.len() == cfg.designs().total {
                break;
            }
            log::debug!("choosing design {}", s.history.len() + 1);
            let choice = choose_next_design(cfg, &mut s)?;
            log_design_choice(dir, &s, &choice)?;
            start_design(&mut s, choice)?; // Alg. 4 lines 5–8
        }
        let index = s.history.len() - 1;
        env.set_design(&s.history[index].xi)?;
        obs.design_started(&s.history[index], cfg.designs().for_design(index), s.episode);
        while !s.design_finished(cfg) {
            log::debug!("design {}, episode {}", index + 1, s.episode + 1);
            let t0 = Instant::now();
            // Per episode, not the env's running count: a resumed run starts a fresh env.
            let unstable_before = env.instabilities();
            let steps = collect_episode(cfg, env.as_mut(), &s.ind, &mut s.buffers, &mut s.streams, &mut acting)?; // lines 10–13
            let updates = s.count_steps(cfg, steps);
            let losses = if s.episode >= cfg.designs().initial_episodes {
                Some(train(&mut s, &mut batches, updates)?) // lines 14–15
            } else {
                None
            };
            if let Some(d) = losses.as_ref().and_then(|l| guard::check(cfg.guard(), l)) {
                match cfg.guard().action {
                    GuardAction::Rollback => {
                        s = roll_back(cfg, dir, s, d)?;
                        continue 'designs;
                    }
                    GuardAction::Log => log_divergence(dir, &s, d)?,
                    GuardAction::Stop => return Err(diverged(dir, &s, d, "(guard.action = \"stop\")".into())),
                }
            }
            let eval_return = evaluate(cfg, env.as_mut(), &s.ind, s.streams.env.next_u64(), &mut acting)?;
            let sps = steps as f32 / t0.elapsed().as_secs_f32();
            let episode = s.episode;
            (s.episode, s.global_episode) = (episode + 1, s.global_episode + 1);
            let log = EpisodeLog { episode, eval_return, losses, steps, sps, instabilities: env.instabilities() - unstable_before };
            record_episode(dir, &mut s, cfg, log)?;
            obs.episode_finished(index, episode, steps, eval_return);
            // A stop in the design's last episode waits for its end-of-design steps below.
            if !s.design_finished(cfg) && obs.stop_requested() {
                checkpoint::save(dir, cfg, &mut s)?;
                return Err(RunError::Interrupted { dir: dir.root().to_path_buf() });
            }
            if cfg.checkpoint().every_episodes > 0 && s.episode.is_multiple_of(cfg.checkpoint().every_episodes) && !s.design_finished(cfg) {
                checkpoint::save(dir, cfg, &mut s)?;
            }
        }
        // The design's steadier measure, from the run's fixed reset seeds (no stream is read).
        s.history[index].robust_return = robust_return(cfg, env.as_mut(), &s.ind, &mut acting)?;
        assess_trained_design(cfg, &mut s)?;
        keep_if_best_median(dir, &mut s, cfg)?;
        dir.write_designs(&s.history)?;
        checkpoint::save(dir, cfg, &mut s)?; // a design boundary
        obs.design_finished(&s.history[index]);
        if obs.stop_requested() {
            return Err(RunError::Interrupted { dir: dir.root().to_path_buf() });
        }
    }
    dir.finish()?;
    Ok(s)
}

/// The guard's answer to a divergence: the last checkpoint, with every learning rate scaled
/// by `guard.lr_factor`, logged as `guard/*` metrics and checkpointed again; an error after
/// `guard.max_rollbacks`.
fn roll_back(cfg: &ValidConfig, dir: &mut RunDir, s: RunState, d: guard::Divergence) -> Result<RunState, RunError> {
    if s.guard.rollbacks >= cfg.guard().max_rollbacks {
        return Err(diverged(dir, &s, d, format!("again after {} rollbacks (guard.max_rollbacks)", s.guard.rollbacks)));
    }
    let guard = GuardState { lr_scale: s.guard.lr_scale * cfg.guard().lr_factor, rollbacks: s.guard.rollbacks + 1 };
    let Some(mut restored) = checkpoint::load_latest(dir, cfg)? else {
        return Err(diverged(dir, &s, d, "before the first checkpoint, so there is nothing to roll back to".into()));
    };
    log::warn!(
        "{} = {} at episode {}: rolling back to episode {} with learning rates × {} (rollback {} of {})",
        d.what,
        d.value,
        s.global_episode,
        restored.global_episode,
        guard.lr_scale,
        guard.rollbacks,
        cfg.guard().max_rollbacks
    );
    restored.guard = guard;
    restored.apply_lr_scale();
    let metrics = [
        ("guard/diverged_value", d.value),
        ("guard/diverged_at", s.global_episode as f32),
        ("guard/rollbacks", guard.rollbacks as f32),
        ("guard/lr_scale", guard.lr_scale),
    ];
    dir.log_metrics(restored.global_episode, &metrics)?;
    // Keeps the event and the smaller step even if an earlier checkpoint is restored later.
    checkpoint::save(dir, cfg, &mut restored)?;
    Ok(restored)
}

/// `guard.action = "log"`: the divergence as `guard/*` metrics of the episode it happened in;
/// the run trains on, its losses logged as they are.
fn log_divergence(dir: &mut RunDir, s: &RunState, d: guard::Divergence) -> Result<(), RunError> {
    log::warn!("{} = {} at episode {}: logged, training goes on (guard.action = \"log\")", d.what, d.value, s.global_episode);
    // At the step the episode's own metrics get (the loop counts it before recording it).
    dir.log_metrics(s.global_episode + 1, &[("guard/diverged_value", d.value), ("guard/diverged_at", s.global_episode as f32)])?;
    Ok(())
}

/// The error that ends a diverged run: the value, where, and `why` the guard gave up.
fn diverged(dir: &RunDir, s: &RunState, d: guard::Divergence, why: String) -> RunError {
    RunError::Diverged { dir: dir.root().to_path_buf(), what: d.what, value: d.value, episode: s.global_episode, why }
}

/// The design at position `history.len()`: a preset, else the method's choice (Alg. 2 line 16:
/// PSO on Q_pop for exploitation, a random design for exploration; Alg. 4: μ ± σ of Q′).
pub(crate) fn choose_next_design(cfg: &ValidConfig, s: &mut RunState) -> Result<DesignChoiceRecord, RunError> {
    let index = s.history.len();
    let pool = s.buffers.start_state_pool();
    let mut source = uncertainty_source(cfg, &s.pop, &s.critics)?;
    if index < cfg.designs().presets {
        let xi = cfg.env().presets()[index].to_vec();
        // μ, σ of a preset, for the before/after comparison (none before the first episode).
        let (states, mu, sigma) = if pool.rows == 0 {
            (Matrix::default(), None, None)
        } else {
            let states = sample_rows(&pool, cfg.selection().params().start_states, &mut s.streams.design);
            let (mu, sigma) = estimate_at(source.as_mut(), &xi, &states, &mut s.streams.design);
            (states, Some(mu), Some(sigma))
        };
        return Ok(DesignChoiceRecord { kind: DesignKind::Preset, objective: "preset".into(), xi, mu, sigma, states, search_best: None });
    }
    let space = cfg.env().design_space();
    let bounds: Vec<(f32, f32)> = space.lower().iter().zip(space.upper()).map(|(&l, &u)| (l, u)).collect();
    let step = index - cfg.designs().presets;
    let history: Vec<Observed> = s.history.iter().map(|record| observed(record, cfg.designs().score)).collect();
    let choice: DesignChoice = cfg.selection().select_design(step, source.as_mut(), &bounds, &pool, &history, &mut s.streams.design)?;
    Ok(DesignChoiceRecord {
        kind: match choice.phase {
            Phase::Explore => DesignKind::Explore,
            Phase::Exploit => DesignKind::Exploit,
        },
        objective: choice.objective.name(),
        mu: Some(choice.mu),
        sigma: Some(choice.sigma),
        search_best: choice.search.as_ref().map(|search| search.best_score),
        xi: choice.xi,
        states: choice.start_states,
    })
}

/// `design/mu` and `design/sigma` of a design decision, at the episode count it was made at
/// (none for a preset chosen before any start state was seen), `design/search_best` (the
/// swarm's best score, on the draws it searched with: above the fresh μ ± σ by the winner's
/// curse) where a search chose it, and Q′'s learned dropout rates.
pub(crate) fn log_design_choice(dir: &mut RunDir, s: &RunState, choice: &DesignChoiceRecord) -> Result<(), RunError> {
    let rates = s.critics.rate_metrics();
    let mut metrics: Vec<(&str, f32)> = rates.iter().map(|(name, p)| (name.as_str(), *p)).collect();
    if let (Some(mu), Some(sigma)) = (choice.mu, choice.sigma) {
        metrics.extend([("design/mu", mu), ("design/sigma", sigma)]);
    }
    metrics.extend(choice.search_best.map(|best| ("design/search_best", best)));
    if !metrics.is_empty() {
        dir.log_metrics(s.global_episode, &metrics)?;
    }
    Ok(())
}

/// μ and σ of the design just trained on, on the start states it was chosen with: did training
/// on it shrink its uncertainty (the seed's Fig. 4.13)?
pub(crate) fn assess_trained_design(cfg: &ValidConfig, s: &mut RunState) -> Result<(), RunError> {
    if s.design_states.rows == 0 {
        return Ok(());
    }
    let record = s.history.last_mut().expect("a design was trained");
    let mut source = uncertainty_source(cfg, &s.pop, &s.critics)?;
    let (mu, sigma) = estimate_at(source.as_mut(), &record.xi, &s.design_states, &mut s.streams.design);
    (record.mu_after, record.sigma_after) = (Some(mu), Some(sigma));
    Ok(())
}

/// A trained design as the rules that read the history see it: ξ and, under the reference
/// score, its robust return (the policy a user takes away), or its best evaluation return
/// where the run measures no robust return (`designs.robust_evals = 0`); under the median
/// score, its median evaluation return (the protocol's steady measure).
fn observed(record: &DesignRecord, score: Score) -> Observed {
    let value = match score {
        Score::Best => record.robust_return.unwrap_or_else(|| record.best()),
        Score::Median => median_return(&record.returns),
    };
    Observed { xi: record.xi.clone(), value }
}

/// A chosen design with what the run directory logs about its choice.
pub(crate) struct DesignChoiceRecord {
    kind: DesignKind,
    objective: String,
    xi: Vec<f32>,
    mu: Option<f32>,
    sigma: Option<f32>,
    /// The start states μ and σ were computed on (none before the first episode).
    states: Matrix,
    /// The swarm's best score, where a search chose the design.
    search_best: Option<f32>,
}

/// Alg. 4 lines 5–8: the individual networks start as copies of the population ones (with
/// fresh optimisers; Q_ind from an ensemble member where the ensemble replaces Q_pop), and the
/// individual buffer is emptied for the new design.
pub(crate) fn start_design(s: &mut RunState, choice: DesignChoiceRecord) -> Result<(), RunError> {
    start_individual(&s.pop, &s.critics, &mut s.ind, &mut s.buffers, &choice.xi)?;
    s.history.push(DesignRecord {
        index: s.history.len(),
        kind: choice.kind,
        objective: choice.objective,
        xi: choice.xi,
        mu: choice.mu,
        sigma: choice.sigma,
        mu_after: None,
        sigma_after: None,
        returns: Vec::new(),
        robust_return: None,
    });
    s.design_states = choice.states;
    (s.episode, s.design_steps) = (0, 0);
    Ok(())
}

/// The individual side of [`start_design`]: `ind` becomes a copy of the population (its
/// optimisers fresh), and the individual buffer is emptied for design `xi`.
pub(crate) fn start_individual(
    pop: &Sac,
    critics: &crate::PopCritics,
    ind: &mut Sac,
    buffers: &mut ReplayBuffers,
    xi: &[f32],
) -> Result<(), RunError> {
    ind.copy_from(pop);
    if let Some((net, target)) = critics.individual_critic() {
        ind.copy_critics_from(net, target);
    }
    buffers.start_design(xi)?;
    Ok(())
}

/// Scratch of single-observation policy passes during rollouts.
#[derive(Default)]
pub(crate) struct Acting {
    obs: Matrix,
    actions: Matrix,
    sample: PolicySample,
}

impl Acting {
    /// A sample of the stochastic policy at `obs` (exploration).
    fn sample(&mut self, policy: &coadapt_sac::Policy, obs: &[f32], rng: &mut rand_chacha::ChaCha8Rng) -> &[f32] {
        self.set_obs(obs);
        policy.act(&self.obs, rng, &mut self.sample);
        &self.sample.actions.data
    }

    /// tanh(mean) of the policy at `obs` (evaluation): draws no random number.
    fn deterministic(&mut self, policy: &coadapt_sac::Policy, obs: &[f32]) -> &[f32] {
        self.set_obs(obs);
        policy.deterministic(&self.obs, &mut self.actions, &mut self.sample);
        &self.actions.data
    }

    fn set_obs(&mut self, obs: &[f32]) {
        self.obs.resize(1, obs.len());
        self.obs.data.copy_from_slice(obs);
    }
}

/// Alg. 2 lines 10–13: one episode with the stochastic individual policy; every transition
/// goes to the individual and population buffers, the first state to the start states.
/// Returns the number of steps taken.
pub(crate) fn collect_episode(
    cfg: &ValidConfig,
    env: &mut dyn Env,
    ind: &Sac,
    buffers: &mut ReplayBuffers,
    streams: &mut Streams,
    acting: &mut Acting,
) -> Result<usize, RunError> {
    let mut obs = env.reset(streams.env.next_u64());
    buffers.push_start_state(&obs)?;
    let mut next_obs = vec![0.0; obs.len()];
    let mut steps = 0;
    while steps < cfg.designs().steps_per_episode {
        let action = acting.sample(&ind.policy, &obs, &mut streams.explore);
        let t = env.step_into(action, &mut next_obs)?;
        buffers.push(&Transition { obs: &obs, action, reward: t.reward, next_obs: &next_obs, terminal: t.terminated })?;
        steps += 1;
        std::mem::swap(&mut obs, &mut next_obs);
        if t.done() {
            break;
        }
    }
    Ok(steps)
}

/// Reused batch buffers of the individual and population updates.
#[derive(Default)]
pub(crate) struct Batches {
    ind: Batch,
    pop: Batch,
}

/// How many SAC updates follow one training episode: individual, population.
pub(crate) type Updates = (usize, usize);

/// Alg. 2 lines 14–15 (Alg. 4 line 15 with Q′): `updates` individual and population SAC
/// updates (`designs.ind_updates`, `pop_updates` per episode or per step; π_pop's loss reads
/// an ensemble member when the config says so),
/// each population update followed by the extra critics' update on the same batch (their noise
/// from their own stream). The two sides touch disjoint networks and read the same buffers, so
/// they run on two cores at once, each with its own random stream (the result does not depend
/// on timing).
fn train(s: &mut RunState, batches: &mut Batches, updates: Updates) -> Result<EpisodeLosses, RunError> {
    let (losses, _) = train_with(s, batches, updates, &mut [])?;
    Ok(losses)
}

/// Another run's extra critics and their stream, trained alongside a run's own on its batches
/// (shared presets: [`crate::presets`]).
pub(crate) type CriticSet<'a> = (&'a mut crate::PopCritics, &'a mut rand_chacha::ChaCha8Rng);

/// [`train`], whose population updates also train each of `others` on the same batch with the
/// same π_pop, each from its own stream, exactly as that set's own run would; returns their
/// losses too.
pub(crate) fn train_with(
    s: &mut RunState,
    batches: &mut Batches,
    (ind_updates, pop_updates): Updates,
    others: &mut [CriticSet<'_>],
) -> Result<(EpisodeLosses, Vec<CriticLosses>), RunError> {
    let buffers = &s.buffers;
    let (critics, critics_rng) = (&mut s.critics, &mut s.streams.critics);
    let mut critic_sum = CriticLosses::default();
    let mut other_sums = vec![CriticLosses::default(); others.len()];
    let (ind, pop) = rayon::join(
        || individual_updates(ind_updates, &mut s.ind, &mut batches.ind, &mut s.streams.ind, buffers),
        || {
            updates(
                pop_updates,
                &mut s.pop,
                &mut batches.pop,
                &mut s.streams.pop,
                |rng, batch| buffers.population_batch(rng, batch),
                |pop, batch, rng| {
                    let losses = pop.update_bootstrapping(batch, rng, critics.policy_critic());
                    critic_sum.accumulate(&critics.update(batch, &pop.policy, critics_rng));
                    for ((set, rng), sum) in others.iter_mut().zip(&mut other_sums) {
                        sum.accumulate(&set.update(batch, &pop.policy, rng));
                    }
                    losses
                },
            )
        },
    );
    let k = pop_updates.max(1) as f32;
    let others = other_sums.into_iter().map(|sum| sum.scaled(k)).collect();
    Ok((EpisodeLosses { ind: ind?, pop: pop?, critics: critic_sum.scaled(k) }, others))
}

/// The individual side of [`train`]: `n` SAC updates of `ind` on batches of the individual
/// buffer (with its population share).
pub(crate) fn individual_updates(
    n: usize,
    ind: &mut Sac,
    batch: &mut Batch,
    rng: &mut rand_chacha::ChaCha8Rng,
    buffers: &ReplayBuffers,
) -> Result<Option<Losses>, RunError> {
    updates(n, ind, batch, rng, |rng, batch| buffers.individual_batch(rng, batch), |sac, batch, rng| sac.update(batch, rng))
}

/// `n` updates (`update`: SAC's, and whatever trains on the same batch) of `sac` on batches
/// drawn by `sample`; returns the mean SAC losses (none for no update).
fn updates(
    n: usize,
    sac: &mut Sac,
    batch: &mut Batch,
    rng: &mut rand_chacha::ChaCha8Rng,
    mut sample: impl FnMut(&mut rand_chacha::ChaCha8Rng, &mut Batch) -> Result<(), coadapt_sac::SacError>,
    mut update: impl FnMut(&mut Sac, &Batch, &mut rand_chacha::ChaCha8Rng) -> Losses,
) -> Result<Option<Losses>, RunError> {
    if n == 0 {
        return Ok(None);
    }
    let mut sum = Losses::default();
    for _ in 0..n {
        sample(rng, batch)?;
        let l = update(sac, batch, rng);
        (sum.q1, sum.q2, sum.policy) = (sum.q1 + l.q1, sum.q2 + l.q2, sum.policy + l.policy);
        (sum.q1_mean, sum.log_pi) = (sum.q1_mean + l.q1_mean, sum.log_pi + l.log_pi);
    }
    let k = n as f32;
    Ok(Some(Losses { q1: sum.q1 / k, q2: sum.q2 / k, policy: sum.policy / k, q1_mean: sum.q1_mean / k, log_pi: sum.log_pi / k }))
}

/// One deterministic episode of the individual policy from the reset `seed`; its return is the
/// figure logged. Nothing is stored in the buffers.
pub(crate) fn evaluate(cfg: &ValidConfig, env: &mut dyn Env, ind: &Sac, seed: u64, acting: &mut Acting) -> Result<f32, RunError> {
    let mut obs = env.reset(seed);
    let mut total = 0.0;
    for _ in 0..cfg.designs().steps_per_episode {
        let t = env.step_into(acting.deterministic(&ind.policy, &obs), &mut obs)?;
        total += t.reward;
        if t.done() {
            break;
        }
    }
    Ok(total)
}

/// The design's robust return: the mean of `designs.robust_evals` deterministic episodes of
/// the trained individual policy from the run's fixed reset seeds (none when 0). It reads no
/// stream of the run, so the rest of the run is as without it.
pub(crate) fn robust_return(cfg: &ValidConfig, env: &mut dyn Env, ind: &Sac, acting: &mut Acting) -> Result<Option<f32>, RunError> {
    let seeds = robust_eval_seeds(cfg.seed(), cfg.designs().robust_evals);
    let mut total = 0.0;
    for &seed in &seeds {
        total += evaluate(cfg, env, ind, seed, acting)?;
    }
    Ok((!seeds.is_empty()).then(|| total / seeds.len() as f32))
}

/// What one finished episode of the current design logs.
pub(crate) struct EpisodeLog {
    /// The episode's number within its design.
    pub episode: usize,
    /// Return of the deterministic evaluation episode.
    pub eval_return: f32,
    /// Mean losses of its updates, if any ran.
    pub losses: Option<EpisodeLosses>,
    /// Environment steps the episode took (fewer than `designs.steps_per_episode` where it
    /// terminated).
    pub steps: usize,
    /// Environment steps per second.
    pub sps: f32,
    /// Unstable episodes during it.
    pub instabilities: u64,
}

/// Logs episode `log.episode` of the current design, just counted: its return in the design's
/// history, metrics (at the run's new episode count), and under the reference score the best
/// design so far (its policy and the body's model at it).
pub(crate) fn record_episode(dir: &mut RunDir, s: &mut RunState, cfg: &ValidConfig, log: EpisodeLog) -> Result<(), RunError> {
    let EpisodeLog { episode, eval_return, losses, steps, sps, instabilities } = log;
    let index = s.history.len() - 1;
    let record = &mut s.history[index];
    record.returns.push(eval_return);
    let mut metrics = vec![
        ("charts/eval_return", eval_return),
        ("charts/sps", sps),
        ("charts/steps", steps as f32),
        ("charts/design", index as f32),
        ("charts/instabilities", instabilities as f32),
    ];
    if let Some(l) = losses {
        metrics.extend(l.metrics().into_iter().map(|m| (m.name, m.value)));
    }
    dir.log_metrics(s.global_episode, &metrics)?;
    dir.write_designs(&s.history)?;
    if cfg.designs().score == Score::Best && s.best.as_ref().is_none_or(|b| eval_return > b.eval_return) {
        let best = BestDesign { index, episode, eval_return, xi: s.history[index].xi.clone(), median_return: None };
        checkpoint::save_best(dir, &best, &s.ind, cfg.env())?;
        s.best = Some(best);
    }
    Ok(())
}

/// Under the median score, once a design is trained: it becomes `best/` when its median
/// evaluation return beats the best design's, with its final policy (the one its robust
/// return measured). Its median exists only now, and the policy of its one best evaluation
/// is the lottery that the median is there to ignore.
pub(crate) fn keep_if_best_median(dir: &RunDir, s: &mut RunState, cfg: &ValidConfig) -> Result<(), RunError> {
    let record = s.history.last().expect("a design was trained");
    // Every design trains at least one episode (`designs.episodes` >= 1).
    let Some(&last) = record.returns.last() else { return Ok(()) };
    if cfg.designs().score != Score::Median {
        return Ok(());
    }
    let median = median_return(&record.returns);
    if s.best.as_ref().is_some_and(|b| median <= b.score()) {
        return Ok(());
    }
    let (index, episode, xi) = (record.index, record.returns.len() - 1, record.xi.clone());
    let best = BestDesign { index, episode, eval_return: last, xi, median_return: Some(median) };
    checkpoint::save_best(dir, &best, &s.ind, cfg.env())?;
    s.best = Some(best);
    Ok(())
}

impl RunState {
    /// True when the current design has had all its episodes and steps (or no design started
    /// yet).
    pub(crate) fn design_finished(&self, cfg: &ValidConfig) -> bool {
        self.history.is_empty() || cfg.designs().for_design(self.history.len() - 1).reached(self.episode, self.design_steps)
    }

    /// Counts an episode of `steps` steps on the current design; returns the updates that
    /// follow it (if it is past the design's collect-only episodes).
    pub(crate) fn count_steps(&mut self, cfg: &ValidConfig, steps: usize) -> Updates {
        cfg.designs().count_episode(&mut self.design_steps, steps)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The rules that read the history see, under the reference score, a design's robust
    /// return (its best without one), and under the median score the median of its evaluation
    /// returns, robust return or not.
    #[test]
    fn the_rules_observe_the_protocols_score() {
        let mut record = DesignRecord::new(0, DesignKind::Preset, "preset", vec![1.0]);
        record.returns = vec![150.0, 1000.0, 140.0];
        assert_eq!(observed(&record, Score::Best).value, 1000.0, "no robust return: the best");
        assert_eq!(observed(&record, Score::Median).value, 150.0);
        record.robust_return = Some(90.0);
        assert_eq!(observed(&record, Score::Best).value, 90.0);
        assert_eq!(observed(&record, Score::Median).value, 150.0);
        assert_eq!(observed(&record, Score::Median).xi, [1.0]);
    }
}
