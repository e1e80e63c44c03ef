//! Everything that changes during a run. A checkpoint is exactly a [`RunState`], so a resumed
//! run continues as if it had never stopped.

use crate::config::ValidConfig;
use crate::critics::PopCritics;
use crate::guard::GuardState;
use crate::rundir::{BestDesign, DesignRecord};
use coadapt_nn::Matrix;
use coadapt_sac::{Dims, ReplayBuffers, Sac};
use rand::{RngCore, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// The run's random streams, all derived from the one seed. Separate streams keep each part
/// reproducible on its own: the individual and population updates run on two threads, a
/// change to the evaluation does not shift the training noise, and the extra critics draw
/// from their own stream so that adding Q′ leaves SAC's training bit for bit as the
/// baseline's (methods compared on one seed share their presets exactly).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Streams {
    /// Reset seeds of training and evaluation episodes.
    pub env: ChaCha8Rng,
    /// Exploration noise of the stochastic policy while collecting.
    pub explore: ChaCha8Rng,
    /// Batches and reparameterisation noise of the individual updates.
    pub ind: ChaCha8Rng,
    /// Batches and noise of the population updates.
    pub pop: ChaCha8Rng,
    /// Noise of the extra critics' updates (Q′'s masks and a′, ensemble shares), which train on
    /// the population's batches.
    pub critics: ChaCha8Rng,
    /// Design selection: random designs, start-state samples, the swarm.
    pub design: ChaCha8Rng,
}

/// One stream of the run's seed (ids 0–6 are the run's, 7 the robust evaluations', 8 the
/// fidelity protocol's random designs, 20 the surrogate analysis's panel).
pub(crate) fn stream(seed: u64, id: u64) -> ChaCha8Rng {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(id);
    rng
}

impl Streams {
    /// The streams of `seed` (stream 0 initialises the networks).
    pub fn new(seed: u64) -> Self {
        Self {
            env: stream(seed, 1),
            explore: stream(seed, 2),
            ind: stream(seed, 3),
            pop: stream(seed, 4),
            design: stream(seed, 5),
            critics: stream(seed, 6),
        }
    }
}

/// Reset seeds of the `k` robust evaluations that close every design (`designs.robust_evals`):
/// the same for every design of the run, so that designs are compared from the same start
/// draws, and from a stream no other part reads, so that adding them changes nothing else.
pub fn robust_eval_seeds(seed: u64, k: usize) -> Vec<u64> {
    let mut rng = stream(seed, 7);
    (0..k).map(|_| rng.next_u64()).collect()
}

/// The state of a run between two episodes.
pub struct RunState {
    /// Population networks: trained on every design's data (Q_pop, π_pop).
    pub pop: Sac,
    /// Individual networks of the current design (Q_ind, π_ind).
    pub ind: Sac,
    /// The population's extra critics (Q′, ensemble): population only, never copied to `ind`.
    pub critics: PopCritics,
    /// Individual, population and start-state buffers.
    pub buffers: ReplayBuffers,
    /// Every random stream.
    pub streams: Streams,
    /// Designs so far, the current one last.
    pub history: Vec<DesignRecord>,
    /// Training episodes done on the current design.
    pub episode: usize,
    /// Environment steps its training episodes took (`designs.min_steps`, per-step updates).
    pub design_steps: usize,
    /// Training episodes done in the whole run (the x axis of the metrics).
    pub global_episode: u64,
    /// Best evaluation so far.
    pub best: Option<BestDesign>,
    /// Start states the current design's μ and σ were computed on, to compute them again after
    /// training on it.
    pub design_states: Matrix,
    /// What the divergence guard has done (learning-rate scale, rollbacks).
    pub guard: GuardState,
}

impl RunState {
    /// Applies the guard's learning-rate scale to every optimiser (after a load or rollback).
    pub fn apply_lr_scale(&mut self) {
        let scale = self.guard.lr_scale;
        self.pop.set_lr_scale(scale);
        self.ind.set_lr_scale(scale);
        self.critics.set_lr_scale(scale);
    }

    /// The state before the first design: fresh networks and empty buffers.
    pub fn new(cfg: &ValidConfig) -> Self {
        let env = cfg.env().build();
        let (obs, action, design) = (env.obs_dim(), env.action_dim(), env.design_space().dim());
        let dims = Dims { robot_obs: obs - design, design, action };
        let mut init = stream(cfg.seed(), 0);
        let pop = Sac::new(cfg.sac(), obs, action, &mut init);
        let ind = pop.clone();
        let critics = PopCritics::new(cfg, obs, action, &mut init);
        Self {
            pop,
            ind,
            critics,
            buffers: ReplayBuffers::new(dims, cfg.replay()),
            streams: Streams::new(cfg.seed()),
            history: Vec::new(),
            episode: 0,
            design_steps: 0,
            global_episode: 0,
            best: None,
            design_states: Matrix::default(),
            guard: GuardState::default(),
        }
    }
}
