//! Shared presets: the preset phase of several methods trained once (issue 12 §2).
//!
//! The methods of one seed differ in how they choose designs after the presets and in their
//! extra critics, from which SAC does not bootstrap (Q′). On the presets they train bit for bit
//! alike, so [`run_shared`] trains the preset phase once for all of them. The lead member's
//! training collects, updates and evaluates. Every member's own critics are updated on the
//! same population batches with the same π_pop, from the member's own stream. Each member then
//! takes its own steps, as its own run would:
//! - μ and σ of each preset, on its own design stream;
//! - its logs, designs, best policy and checkpoints, in its own directory.
//!
//! Each member's directory then holds exactly what its own run holds at the same point. The
//! member continues alone from its checkpoint after the last preset (`coadapt run --resume`).

use crate::checkpoint;
use crate::config::Config;
use crate::guard;
use crate::losses::EpisodeLosses;
use crate::run::{self, Acting, Batches, CriticSet, Observer, Updates};
use crate::session::Session;
use crate::state::RunState;
use crate::{RunError, ValidConfig};
use coadapt_design::SelectionParams;
use rand::RngCore;
use std::time::Instant;

/// What decides a config's preset phase: the config with what only matters after the presets
/// cleared. These are the method's name, its design selection, its Q′ and its budget for
/// chosen designs. Two configs can share their presets when these are equal and neither has an
/// ensemble, which SAC can bootstrap from.
pub fn preset_phase(cfg: &Config) -> Option<Config> {
    if cfg.ensemble.is_some() {
        return None;
    }
    let mut phase = cfg.clone();
    phase.name = String::new();
    phase.method = SelectionParams::default();
    phase.q_prime = None;
    phase.designs = phase.designs.preset_phase();
    Some(phase)
}

/// How a shared preset phase ended.
#[derive(Clone, Debug, PartialEq)]
pub enum Shared {
    /// Every member finished its presets together; each continues alone.
    Done,
    /// The members cannot train together from where they stand: configs whose preset phases
    /// differ, or runs at different points. Each continues alone from its own checkpoint.
    NotShareable(String),
    /// The lead (named) is past its presets: an earlier call trained them, together or not, so
    /// nothing is left to share. Each continues from its own checkpoint.
    Past(String),
    /// A member's divergence guard fired. Its answer (a rollback, a log line, a stop) is its
    /// own, so the members part at their last checkpoint and each meets it alone.
    Parted(String),
}

/// Trains the preset phase of `members` once (the first one leads), writing each member's run
/// directory as its own run would, and checkpointing them all together.
pub fn run_shared(members: &mut [Session], obs: &mut dyn Observer) -> Result<Shared, RunError> {
    if let Err(outcome) = check_shareable(members) {
        return Ok(outcome);
    }
    let cfg = members[0].cfg.clone();
    let presets = cfg.designs().presets;
    let mut env = cfg.env().build();
    let (mut batches, mut acting) = (Batches::default(), Acting::default());
    loop {
        if members[0].state.design_finished(&cfg) {
            if members[0].state.history.len() == presets {
                return Ok(Shared::Done);
            }
            for m in members.iter_mut() {
                let choice = run::choose_next_design(&m.cfg, &mut m.state)?;
                run::log_design_choice(&mut m.dir, &m.state, &choice)?;
                run::start_design(&mut m.state, choice)?;
            }
        }
        let index = members[0].state.history.len() - 1;
        env.set_design(&members[0].state.history[index].xi)?;
        obs.design_started(&members[0].state.history[index], cfg.designs().for_design(index), members[0].state.episode);
        while !members[0].state.design_finished(&cfg) {
            let t0 = Instant::now();
            let unstable_before = env.instabilities();
            let s = &mut members[0].state;
            let steps = run::collect_episode(&cfg, env.as_mut(), &s.ind, &mut s.buffers, &mut s.streams, &mut acting)?;
            let updates = s.count_steps(&cfg, steps);
            let losses = if s.episode >= cfg.designs().initial_episodes {
                train_members(members, &mut batches, updates)?.into_iter().map(Some).collect()
            } else {
                vec![None; members.len()]
            };
            if let Some(why) = divergence(members, &losses) {
                return Ok(Shared::Parted(why));
            }
            let (lead, rest) = members.split_first_mut().expect("at least two members");
            let eval_return = run::evaluate(&cfg, env.as_mut(), &lead.state.ind, lead.state.streams.env.next_u64(), &mut acting)?;
            rest.iter_mut().for_each(|m| take_training(&mut m.state, &lead.state));
            let sps = steps as f32 / t0.elapsed().as_secs_f32();
            let instabilities = env.instabilities() - unstable_before;
            for (m, l) in members.iter_mut().zip(losses) {
                let episode = m.state.episode;
                (m.state.episode, m.state.global_episode) = (episode + 1, m.state.global_episode + 1);
                let log = run::EpisodeLog { episode, eval_return, losses: l, steps, sps, instabilities };
                // The member's own config: its score decides its `best/` (the phase's is the reference's).
                run::record_episode(&mut m.dir, &mut m.state, &m.cfg, log)?;
            }
            obs.episode_finished(index, members[0].state.episode - 1, steps, eval_return);
            // A stop in the design's last episode waits for its end-of-design steps below.
            if !members[0].state.design_finished(&cfg) && obs.stop_requested() {
                save_all(members)?;
                return Err(RunError::Interrupted { dir: members[0].dir.root().to_path_buf() });
            }
            let every = cfg.checkpoint().every_episodes;
            if every > 0 && members[0].state.episode.is_multiple_of(every) && !members[0].state.design_finished(&cfg) {
                save_all(members)?;
            }
        }
        let robust = run::robust_return(&cfg, env.as_mut(), &members[0].state.ind, &mut acting)?;
        for m in members.iter_mut() {
            m.state.history[index].robust_return = robust;
            run::assess_trained_design(&m.cfg, &mut m.state)?;
            run::keep_if_best_median(&m.dir, &mut m.state, &m.cfg)?;
            m.dir.write_designs(&m.state.history)?;
        }
        save_all(members)?; // a design boundary
        if obs.stop_requested() {
            return Err(RunError::Interrupted { dir: members[0].dir.root().to_path_buf() });
        }
    }
}

/// One episode's updates of the lead's SAC networks, with every member's critics trained on
/// the same population batches: each member's losses (the lead's SAC losses, its own critics').
fn train_members(members: &mut [Session], batches: &mut Batches, updates: Updates) -> Result<Vec<EpisodeLosses>, RunError> {
    let (lead, rest) = members.split_first_mut().expect("at least two members");
    let mut others: Vec<CriticSet<'_>> = rest.iter_mut().map(|m| (&mut m.state.critics, &mut m.state.streams.critics)).collect();
    let (own, others) = run::train_with(&mut lead.state, batches, updates, &mut others)?;
    let each = others.into_iter().map(|critics| EpisodeLosses { critics, ..own.clone() });
    Ok(std::iter::once(own.clone()).chain(each).collect())
}

/// Why `members` cannot share their presets from where they stand, if they cannot, as the
/// outcome to report ([`Shared::NotShareable`] or [`Shared::Past`]).
fn check_shareable(members: &[Session]) -> Result<(), Shared> {
    let not = |why: String| Shared::NotShareable(why);
    let [lead, rest @ ..] = members else { return Err(not("no members".into())) };
    if rest.is_empty() {
        return Err(not("a single member".into()));
    }
    let phase = |cfg: &ValidConfig| preset_phase(cfg.get()).ok_or_else(|| not(format!("{} has an ensemble", cfg.get().name)));
    let lead_phase = phase(&lead.cfg)?;
    let s = &lead.state;
    if s.history.len() > lead.cfg.designs().presets || (s.history.len() == lead.cfg.designs().presets && s.design_finished(&lead.cfg)) {
        return Err(Shared::Past(lead.cfg.get().name.clone()));
    }
    for m in rest {
        let name = &m.cfg.get().name;
        if phase(&m.cfg)? != lead_phase {
            return Err(not(format!("{name} trains other presets than {}", lead.cfg.get().name)));
        }
        let (a, b) = (&m.state, &lead.state);
        let same_point = (a.history.len(), a.episode, a.design_steps, a.global_episode)
            == (b.history.len(), b.episode, b.design_steps, b.global_episode);
        let same_streams = [&a.streams.env, &a.streams.explore, &a.streams.ind, &a.streams.pop]
            == [&b.streams.env, &b.streams.explore, &b.streams.ind, &b.streams.pop];
        if !same_point || !same_streams {
            return Err(not(format!("{name} stands at another point of its presets than {}", lead.cfg.get().name)));
        }
    }
    Ok(())
}

/// The first member whose divergence guard acts on its losses, as a line for the log.
fn divergence(members: &[Session], losses: &[Option<EpisodeLosses>]) -> Option<String> {
    members.iter().zip(losses).find_map(|(m, l)| {
        let d = guard::check(m.cfg.guard(), l.as_ref()?)?;
        Some(format!("{}: {} = {} at episode {}", m.cfg.get().name, d.what, d.value, m.state.global_episode))
    })
}

/// `to` takes what the lead's collecting, training and evaluating changed: the SAC networks,
/// the buffers, the design's step count and the streams those steps read. Its critics were
/// trained in place.
fn take_training(to: &mut RunState, lead: &RunState) {
    to.pop.clone_from(&lead.pop);
    to.ind.clone_from(&lead.ind);
    to.buffers.clone_from(&lead.buffers);
    to.design_steps = lead.design_steps;
    let (s, l) = (&mut to.streams, &lead.streams);
    (s.env, s.explore, s.ind, s.pop) = (l.env.clone(), l.explore.clone(), l.ind.clone(), l.pop.clone());
}

/// A checkpoint of every member at the same point.
fn save_all(members: &mut [Session]) -> Result<(), RunError> {
    members.iter_mut().try_for_each(|m| checkpoint::save(&mut m.dir, &m.cfg, &mut m.state))
}
