//! What a run will cost before it is run (`coadapt sweep --estimate`): a short measured
//! calibration of the run's own pieces, on one core at the run's sizes, extrapolated to its
//! budget, so that a user sizes a Slurm allocation before `--emit slurm`.
//!
//! The calibration runs the real loop on a copy of the config cut to a few episodes: one
//! collect-only and one training episode on each of (up to) two presets, then one design search
//! of a few swarm iterations. Networks, batches, steps per episode, updates per episode, start
//! states, passes and particles stay the run's, so each piece costs what it will cost. The
//! times are wall clock on one thread: on a loaded machine (other jobs sharing the cores) the
//! estimate is high by about the load's share, so calibrate on a quiet one.

use crate::config::{Budget, Config};
use crate::rundir::DesignRecord;
use crate::{Observer, RunError, session};
use coadapt_design::Phase;
use std::path::Path;
use std::time::Instant;

/// Swarm iterations the calibration's design search runs (the rest is extrapolated).
const CALIBRATION_ITERATIONS: usize = 3;

/// Measured seconds of a run's pieces, on one core.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Calibration {
    /// An episode without updates: its steps and its evaluation episode.
    pub collect_episode_s: f64,
    /// An episode with its updates: its steps, `ind_updates` + `pop_updates` SAC updates and its
    /// evaluation episode.
    pub train_episode_s: f64,
    /// A design boundary without a search: the design's assessment and its checkpoint.
    pub checkpoint_s: f64,
    /// Mean environment steps of the calibration's episodes: `designs.steps_per_episode`, or
    /// fewer for a body whose episodes end early.
    pub episode_steps: f64,
    /// One swarm iteration of a design search (all particles scored once).
    pub search_iteration_s: f64,
}

impl Calibration {
    /// Expected hours of the whole run of `cfg` on one core: every design's collect-only and
    /// training episodes, a checkpoint at every design boundary and every
    /// `checkpoint.every_episodes`, and `method.pso.iterations` swarm iterations for each
    /// design the schedule chooses by a search (a random draw costs none). An early stop only
    /// shortens a search, so the searches are an upper bound.
    pub fn hours(&self, cfg: &Config) -> f64 {
        let designs: f64 = (0..cfg.designs.total).map(|index| self.design_seconds(cfg, index)).sum();
        let searches = (searches(cfg) * cfg.method.pso.iterations) as f64 * self.search_iteration_s;
        (designs + searches) / 3600.0
    }

    /// The hours of `cfg`'s preset phase within [`Self::hours`]: what each run but one of a
    /// shared preset group saves (its own extra critics' updates aside).
    pub fn preset_hours(&self, cfg: &Config) -> f64 {
        (0..cfg.designs.presets.min(cfg.designs.total)).map(|index| self.design_seconds(cfg, index)).sum::<f64>() / 3600.0
    }

    /// Design `index`'s collect-only and training episodes and its checkpoints, in seconds.
    /// Its episodes are counted as long as the calibration's: where they end early a minimum
    /// of steps takes more of them. Episodes grow as a policy learns to stay up, so with
    /// updates per episode the estimate is high. Per step under a minimum of steps, their
    /// number matters little; per step without one, longer episodes bring more updates and the
    /// estimate is low.
    fn design_seconds(&self, cfg: &Config, index: usize) -> f64 {
        let budget = cfg.designs.for_design(index);
        let episodes = budget.episodes.max((budget.min_steps as f64 / self.episode_steps.max(1.0)).ceil() as usize);
        let collect = cfg.designs.initial_episodes.min(episodes);
        let inner_checkpoints = episodes.saturating_sub(1).checked_div(cfg.checkpoint.every_episodes).unwrap_or(0);
        collect as f64 * self.collect_episode_s
            + (episodes - collect) as f64 * self.train_episode_s
            + (1 + inner_checkpoints) as f64 * self.checkpoint_s
    }

    /// Measures the pieces of a run of `cfg` on one core, in the scratch run directory
    /// `scratch` (removed afterwards).
    pub fn measure(cfg: &Config, scratch: &Path) -> Result<Self, RunError> {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build().expect("a one-thread pool");
        let timed = pool.install(|| time_pieces(calibration_config(cfg), scratch));
        // The scratch run is of no use afterwards, whatever became of it.
        let _ = std::fs::remove_dir_all(scratch);
        timed
    }
}

/// How many designs after the presets a search chooses (the others are random draws).
fn searches(cfg: &Config) -> usize {
    let m = &cfg.method;
    let chosen = cfg.designs.total.saturating_sub(cfg.designs.presets);
    (0..chosen)
        .filter(|&step| {
            let objective = match m.schedule.phase(step) {
                Phase::Explore => m.explore,
                Phase::Exploit => m.exploit,
            };
            objective.searches()
        })
        .count()
}

/// `cfg` cut to the calibration: up to two presets of one collect-only and one training
/// episode each, then one searched design of a few swarm iterations, no early stop.
fn calibration_config(cfg: &Config) -> Config {
    let mut cal = cfg.clone();
    let presets = cfg.designs.presets.min(2);
    cal.designs.presets = presets;
    cal.designs.total = presets + 1;
    (cal.designs.episodes_init, cal.designs.episodes, cal.designs.initial_episodes) = (2, 2, 1);
    (cal.designs.min_steps_init, cal.designs.min_steps) = (0, 0);
    cal.checkpoint.every_episodes = 0;
    cal.method.pso.iterations = cfg.method.pso.iterations.min(CALIBRATION_ITERATIONS);
    cal.method.pso.early_stop = None;
    // The first chosen design must be searched: both phases use the searching objective.
    let searching = if cfg.method.exploit.searches() { cfg.method.exploit } else { cfg.method.explore };
    (cal.method.explore, cal.method.exploit) = (searching, searching);
    cal
}

/// Runs the calibration config and reads the pieces' times off the loop's progress.
fn time_pieces(cal: Config, scratch: &Path) -> Result<Calibration, RunError> {
    let s = session::start(cal, scratch)?;
    let (cfg, mut dir, state) = (s.cfg, s.dir, s.state);
    let mut clock =
        Clock { last: Instant::now(), episodes: Vec::new(), boundaries: Vec::new(), last_design: cfg.designs().total - 1, stop: false };
    match crate::run(&cfg, &mut dir, state, &mut clock) {
        Ok(_) | Err(RunError::Interrupted { .. }) => {}
        Err(e) => return Err(e),
    }
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len().max(1) as f64;
    let of = |episode: usize, f: fn(&Lap) -> f64| -> Vec<f64> { clock.episodes.iter().filter(|l| l.episode == episode).map(f).collect() };
    let (collect, train) = (of(0, |l| l.seconds), of(1, |l| l.seconds));
    // Boundaries in order: after each preset but the last, then the one that searched.
    let (search_boundary, checkpoints) = clock.boundaries.split_last().map_or((0.0, &[][..]), |(last, rest)| (*last, rest));
    let checkpoint_s = if checkpoints.is_empty() { 0.0 } else { mean(checkpoints) };
    Ok(Calibration {
        collect_episode_s: mean(&collect),
        train_episode_s: mean(&train),
        episode_steps: mean(&clock.episodes.iter().map(|l| l.steps as f64).collect::<Vec<_>>()),
        checkpoint_s,
        search_iteration_s: (search_boundary - checkpoint_s).max(0.0) / cfg.method().pso.iterations as f64,
    })
}

/// One timed episode of the calibration.
struct Lap {
    /// Its number within its design (0: collect-only, 1: training).
    episode: usize,
    steps: usize,
    seconds: f64,
}

/// The loop's progress, timed: a [`Lap`] per episode and the seconds of each design boundary
/// (from a design's last episode to the next design's start).
struct Clock {
    last: Instant,
    episodes: Vec<Lap>,
    boundaries: Vec<f64>,
    last_design: usize,
    stop: bool,
}

impl Clock {
    fn lap(&mut self) -> f64 {
        let now = Instant::now();
        let seconds = (now - self.last).as_secs_f64();
        self.last = now;
        seconds
    }
}

impl Observer for Clock {
    fn design_started(&mut self, record: &DesignRecord, _budget: Budget, _episode: usize) {
        let seconds = self.lap();
        if record.index > 0 {
            self.boundaries.push(seconds);
        }
        // The searched design's training would measure nothing new.
        self.stop = record.index == self.last_design;
    }

    fn episode_finished(&mut self, _design: usize, episode: usize, steps: usize, _eval_return: f32) {
        let seconds = self.lap();
        self.episodes.push(Lap { episode, steps, seconds });
    }

    fn stop_requested(&mut self) -> bool {
        self.stop
    }
}
