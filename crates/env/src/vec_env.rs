//! N envs stepped together, in parallel across cores.

use crate::team::Team;
use crate::{Env, EnvError, EnvKind, Transition};

/// Parts a step is cut into per thread, claimed by whichever thread is free: balances bodies
/// of different cost, and threads the machine holds back.
const PARTS_PER_THREAD: usize = 4;

/// What [`VecEnv::apply`] does to each env.
#[derive(Clone, Copy)]
enum Op<'a> {
    /// Step env `i` with its row of the actions.
    Step(&'a [f32]),
    /// Reset env `i` with `seeds[i]`.
    Reset(&'a [u64]),
    /// Reset env `i` with `seeds[i]` if its last transition ended the episode, else step it.
    StepAutoreset(&'a [f32], &'a [u64]),
}

impl<'a> Op<'a> {
    /// What this op does to env `i` (of `action_dim` actions), whose last transition is `last`.
    fn at(self, i: usize, action_dim: usize, last: &Transition) -> EnvOp<'a> {
        match self {
            Op::Reset(seeds) => EnvOp::Reset(seeds[i]),
            Op::StepAutoreset(_, seeds) if last.done() => EnvOp::Reset(seeds[i]),
            Op::Step(actions) | Op::StepAutoreset(actions, _) => EnvOp::Step(&actions[i * action_dim..(i + 1) * action_dim]),
        }
    }
}

/// What one env of a vector op does.
enum EnvOp<'a> {
    Reset(u64),
    Step(&'a [f32]),
}

/// One part of a vector op (a thread runs several): the index of its first env, then its
/// envs, their transitions and their observations.
type Part<'a> = (usize, &'a mut [Box<dyn Env>], &'a mut [Transition], &'a mut [f32]);

/// A vector of envs (same or different designs) with flat observation/action buffers:
/// env `i` owns `obs[i * obs_dim..(i + 1) * obs_dim]` and likewise for actions.
pub struct VecEnv {
    envs: Vec<Box<dyn Env>>,
    obs_dim: usize,
    action_dim: usize,
    transitions: Vec<Transition>,
    /// The threads a step is split between: one per env, at most one per core. Even 2 bodies
    /// on 2 threads step at 1.58× the rate of 2 in place (43.5 k against 27.5 k steps/s,
    /// `vec_env_step`), so any vector of 2 or more is split.
    team: Team,
}

impl VecEnv {
    /// Wraps `envs`, which must be non-empty and share observation and action sizes.
    pub fn new(envs: Vec<Box<dyn Env>>) -> Result<Self, EnvError> {
        let first = envs.first().ok_or(EnvError::VecEnvCount { envs: 0, got: 0, what: "envs" })?;
        let expected = (first.obs_dim(), first.action_dim());
        for (index, env) in envs.iter().enumerate() {
            let got = (env.obs_dim(), env.action_dim());
            if got != expected {
                return Err(EnvError::VecEnvMismatch { index, expected, got });
            }
        }
        let cores = std::thread::available_parallelism().map_or(1, usize::from);
        let team = Team::new(cores.min(envs.len()));
        Ok(Self { transitions: vec![Transition::IDLE; envs.len()], obs_dim: expected.0, action_dim: expected.1, envs, team })
    }

    /// One env of `kind` per design.
    pub fn with_designs(kind: &EnvKind, designs: &[Vec<f32>]) -> Result<Self, EnvError> {
        Self::new(designs.iter().map(|xi| kind.build_with(xi)).collect::<Result<_, _>>()?)
    }

    /// Number of envs.
    pub fn len(&self) -> usize {
        self.envs.len()
    }

    /// Always false: a `VecEnv` holds at least one env.
    pub fn is_empty(&self) -> bool {
        self.envs.is_empty()
    }

    /// Observation size of one env.
    pub fn obs_dim(&self) -> usize {
        self.obs_dim
    }

    /// Action size of one env.
    pub fn action_dim(&self) -> usize {
        self.action_dim
    }

    /// The envs, e.g. to change one design or reset one env that finished.
    pub fn envs_mut(&mut self) -> &mut [Box<dyn Env>] {
        &mut self.envs
    }

    /// Resets env `i` with `seeds[i]`, writing all observations into `obs`; every transition
    /// reads [`Transition::IDLE`].
    pub fn reset(&mut self, seeds: &[u64], obs: &mut [f32]) -> Result<(), EnvError> {
        self.check_len(seeds.len(), "seeds")?;
        self.apply(Op::Reset(seeds), obs)
    }

    /// Steps every env with its action. Finished envs are not reset: reset them through
    /// [`VecEnv::envs_mut`], or step with [`VecEnv::step_autoreset`].
    pub fn step(&mut self, actions: &[f32], obs: &mut [f32]) -> Result<&[Transition], EnvError> {
        self.check_actions(actions)?;
        self.apply(Op::Step(actions), obs)?;
        Ok(&self.transitions)
    }

    /// Gymnasium's next-step autoreset: env `i` is reset with `seeds[i]` instead of stepped
    /// when its last transition ended the episode (its action is ignored and its transition
    /// reads [`Transition::IDLE`]); every other env is stepped. "Last" is what this vector
    /// recorded: an env reset alone through [`VecEnv::envs_mut`] is reset again.
    pub fn step_autoreset(&mut self, actions: &[f32], seeds: &[u64], obs: &mut [f32]) -> Result<&[Transition], EnvError> {
        self.check_actions(actions)?;
        self.check_len(seeds.len(), "seeds")?;
        self.apply(Op::StepAutoreset(actions, seeds), obs)?;
        Ok(&self.transitions)
    }

    /// Does `op` to every env, in contiguous parts shared out between the team's threads.
    fn apply(&mut self, op: Op<'_>, obs: &mut [f32]) -> Result<(), EnvError> {
        self.check_obs(obs)?;
        let (od, ad) = (self.obs_dim, self.action_dim);
        let per = self.envs.len().div_ceil(self.team.threads() * PARTS_PER_THREAD);
        let mut parts: Vec<Part<'_>> = self
            .envs
            .chunks_mut(per)
            .zip(self.transitions.chunks_mut(per))
            .zip(obs.chunks_mut(per * od))
            .enumerate()
            .map(|(k, ((envs, transitions), obs))| (k * per, envs, transitions, obs))
            .collect();
        self.team.run(&mut parts, |(first, envs, transitions, obs)| {
            for (j, ((env, t), o)) in envs.iter_mut().zip(transitions.iter_mut()).zip(obs.chunks_mut(od)).enumerate() {
                *t = match op.at(*first + j, ad, t) {
                    EnvOp::Reset(seed) => {
                        o.copy_from_slice(&env.reset(seed));
                        Transition::IDLE
                    }
                    EnvOp::Step(action) => env.step_into(action, o)?,
                };
            }
            Ok(())
        })
    }

    fn check_actions(&self, actions: &[f32]) -> Result<(), EnvError> {
        let expected = self.len() * self.action_dim;
        if actions.len() == expected { Ok(()) } else { Err(EnvError::ActionLength { expected, got: actions.len() }) }
    }

    fn check_len(&self, got: usize, what: &'static str) -> Result<(), EnvError> {
        if got == self.len() { Ok(()) } else { Err(EnvError::VecEnvCount { envs: self.len(), got, what }) }
    }

    fn check_obs(&self, obs: &[f32]) -> Result<(), EnvError> {
        let expected = self.len() * self.obs_dim;
        if obs.len() == expected { Ok(()) } else { Err(EnvError::ObsLength { expected, got: obs.len() }) }
    }
}
