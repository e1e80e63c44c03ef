//! N envs stepped together, in parallel across cores.

use crate::{Env, EnvError, EnvKind, Transition};
use rayon::prelude::*;

/// Fewest envs one parallel task steps (and half the fewest a step splits across threads):
/// 2 envs on 2 threads, one task each, stepped at 0.45× the rate of one env stepped in place.
pub const MIN_ENVS_PER_TASK: usize = 8;

/// One env's share of a vector step: (env, its transition), (its action, its observation).
type Item<'a> = ((&'a mut Box<dyn Env>, &'a mut Transition), (&'a [f32], &'a mut [f32]));

/// A vector of envs (same or different designs) with flat observation/action buffers:
/// env `i` owns `obs[i * obs_dim..(i + 1) * obs_dim]` and likewise for actions.
pub struct VecEnv {
    envs: Vec<Box<dyn Env>>,
    obs_dim: usize,
    action_dim: usize,
    transitions: Vec<Transition>,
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
        let idle = Transition { reward: 0.0, terminated: false, truncated: false };
        Ok(Self { transitions: vec![idle; envs.len()], obs_dim: expected.0, action_dim: expected.1, envs })
    }

    /// One env of `kind` per design.
    pub fn with_designs(kind: EnvKind, designs: &[Vec<f32>]) -> Result<Self, EnvError> {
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

    /// Resets env `i` with `seeds[i]`, writing all observations into `obs`.
    pub fn reset(&mut self, seeds: &[u64], obs: &mut [f32]) -> Result<(), EnvError> {
        self.check_len(seeds.len(), "seeds")?;
        self.check_obs(obs)?;
        let od = self.obs_dim;
        self.envs
            .par_iter_mut()
            .zip(obs.par_chunks_mut(od))
            .zip(seeds)
            .with_min_len(MIN_ENVS_PER_TASK)
            .for_each(|((env, o), &seed)| o.copy_from_slice(&env.reset(seed)));
        Ok(())
    }

    /// Steps every env with its action: in place for fewer than 2 × [`MIN_ENVS_PER_TASK`] envs,
    /// else in parallel runs of at least that many.
    /// Finished envs are not reset: reset them through [`VecEnv::envs_mut`].
    pub fn step(&mut self, actions: &[f32], obs: &mut [f32]) -> Result<&[Transition], EnvError> {
        if actions.len() != self.len() * self.action_dim {
            return Err(EnvError::ActionLength { expected: self.len() * self.action_dim, got: actions.len() });
        }
        self.check_obs(obs)?;
        let (od, ad) = (self.obs_dim, self.action_dim);
        let step = |((env, t), (a, o)): Item<'_>| -> Result<(), EnvError> {
            *t = env.step_into(a, o)?;
            Ok(())
        };
        // Few envs are stepped in place: one MuJoCo step (~20 µs) is not worth a dispatch to
        // the pool. More are split into contiguous runs of at least `MIN_ENVS_PER_TASK`, one
        // task each, so a dispatch pays for many steps.
        if self.envs.len() < 2 * MIN_ENVS_PER_TASK {
            let items = self.envs.iter_mut().zip(self.transitions.iter_mut());
            items.zip(actions.chunks(ad).zip(obs.chunks_mut(od))).try_for_each(step)?;
        } else {
            let items = self.envs.par_iter_mut().zip(self.transitions.par_iter_mut());
            items.zip(actions.par_chunks(ad).zip(obs.par_chunks_mut(od))).with_min_len(MIN_ENVS_PER_TASK).try_for_each(step)?;
        }
        Ok(&self.transitions)
    }

    fn check_len(&self, got: usize, what: &'static str) -> Result<(), EnvError> {
        if got == self.len() { Ok(()) } else { Err(EnvError::VecEnvCount { envs: self.len(), got, what }) }
    }

    fn check_obs(&self, obs: &[f32]) -> Result<(), EnvError> {
        let expected = self.len() * self.obs_dim;
        if obs.len() == expected { Ok(()) } else { Err(EnvError::ObsLength { expected, got: obs.len() }) }
    }
}
