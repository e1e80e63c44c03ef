//! [`BodyEnv`]: any validated [`Body`] as a Gymnasium-style env.

use crate::pose::{self, body_geoms};
use crate::spec::{Body, Forward, Root};
use crate::spec_check::clearance;
use crate::{Capsule, DesignSpace, Env, EnvError, Frame, Transition};
use mujoco_rs::prelude::*;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::sync::Arc;

/// A body of a spec with one design, owning its compiled MuJoCo model and data.
///
/// Observation: the hinge angles scaled to [−1, 1] between their limits, the hinge speeds
/// × 0.1, then the root (planar: x-velocity, pitch rate, z-velocity, pitch, height; free:
/// linear and angular velocity, orientation quaternion, height), then ξ.
///
/// `MjData<Box<MjModel>>` owns the model, so the env is `Send` and a design change replaces both
/// in one assignment.
pub struct BodyEnv {
    body: Arc<Body>,
    xi: Vec<f32>,
    data: MjData<Box<MjModel>>,
    /// Lower/upper limit of each hinge, read back from the compiled model.
    ranges: Vec<[f64; 2]>,
    /// Geom ids of the body's capsules and spheres.
    geoms: Vec<usize>,
    /// Root height of the standing pose of this design.
    height: f64,
    /// Healthy torso-height range of this design.
    healthy_z: Option<[f64; 2]>,
    /// Last finite observation, returned again when an instability truncates the episode.
    obs: Vec<f32>,
    steps: usize,
    needs_reset: bool,
    instabilities: u64,
}

impl BodyEnv {
    /// Builds `body` with design `xi`; errors name the limb and bound that are violated.
    pub fn new(body: Arc<Body>, xi: &[f32]) -> Result<Self, EnvError> {
        body.design_space().check(xi)?;
        let data = MjData::new(Box::new(body.compile(xi)?));
        let obs_dim = 2 * body.joints + body.root.obs() + body.design_space().dim();
        let mut env = Self {
            body,
            xi: xi.to_vec(),
            data,
            ranges: vec![],
            geoms: vec![],
            height: 0.0,
            healthy_z: None,
            obs: vec![0.0; obs_dim],
            steps: 0,
            needs_reset: true,
            instabilities: 0,
        };
        env.measure();
        env.write_obs_state();
        Ok(env)
    }

    /// The body this env simulates.
    pub fn body(&self) -> &Arc<Body> {
        &self.body
    }

    /// The compiled MuJoCo model (read-only: for tests and analysis).
    pub fn model(&self) -> &MjModel {
        self.data.model()
    }

    /// The MuJoCo state (read-only: for tests and analysis).
    pub fn data(&self) -> &MjData<Box<MjModel>> {
        &self.data
    }

    /// Total mass of the body (kg).
    pub fn total_mass(&self) -> f64 {
        self.model().body_mass().iter().sum()
    }

    /// Joint limits (rad) of the hinges, in model order.
    pub fn joint_ranges(&self) -> &[[f64; 2]] {
        &self.ranges
    }

    /// Root height of this design's standing pose (lowest point at the start's clearance).
    pub fn standing_height(&self) -> f64 {
        self.height
    }

    /// Healthy torso-height range of this design, if the body terminates on height.
    pub fn healthy_z(&self) -> Option<[f64; 2]> {
        self.healthy_z
    }

    /// Reads what depends on the design back from the freshly compiled model.
    fn measure(&mut self) {
        let first = self.body.root.joints();
        self.ranges = self.data.model().jnt_range()[first..].to_vec();
        self.geoms = body_geoms(self.data.model());
        self.height = pose::standing_height(&mut self.data, self.body.root, clearance(&self.body.spec.start));
        let terminate = &self.body.spec.terminate;
        let scale = if terminate.scale_z { self.height / self.body.default_height } else { 1.0 };
        self.healthy_z = terminate.z.map(|z| z.map(|v| v * scale));
    }

    /// Fills `self.obs` from the MuJoCo state.
    fn write_obs_state(&mut self) {
        let (qpos, qvel) = (self.data.qpos(), self.data.qvel());
        let (root, n) = (self.body.root, self.ranges.len());
        let o = &mut self.obs;
        for (j, [lo, hi]) in self.ranges.iter().enumerate() {
            o[j] = (2.0 * (qpos[root.nq() + j] - lo) / (hi - lo) - 1.0) as f32;
            o[n + j] = (0.1 * qvel[root.nv() + j]) as f32;
        }
        let r = &mut o[2 * n..2 * n + root.obs()];
        match root {
            Root::Planar => {
                for (o, v) in r.iter_mut().zip([qvel[0], qvel[2], qvel[1], qpos[2], qpos[1]]) {
                    *o = v as f32;
                }
            }
            Root::Free => {
                for (o, v) in r.iter_mut().zip(qvel[..6].iter().chain(&qpos[3..7]).chain(&qpos[2..3])) {
                    *o = *v as f32;
                }
            }
        }
        let dim = self.xi.len();
        let at = o.len() - dim;
        o[at..].copy_from_slice(&self.xi);
    }

    /// True when MuJoCo flagged a bad qpos/qvel/qacc (it then resets the data itself) or the
    /// state is not finite.
    fn unstable(&self) -> bool {
        let warnings = self.data.warning();
        let flagged = [MjtWarning::mjWARN_BADQPOS, MjtWarning::mjWARN_BADQVEL, MjtWarning::mjWARN_BADQACC]
            .iter()
            .any(|&w| warnings[w as usize].number > 0);
        flagged || !all_finite(self.data.qpos()) || !all_finite(self.data.qvel())
    }

    /// Whether the state is inside the spec's healthy ranges.
    fn healthy(&self) -> bool {
        let (qpos, qvel, root) = (self.data.qpos(), self.data.qvel(), self.body.root);
        let terminate = &self.body.spec.terminate;
        let inside = |[lo, hi]: [f64; 2], v: f64| lo < v && v < hi;
        let z_ok = self.healthy_z.is_none_or(|z| inside(z, qpos[root.z()]));
        let pitch_ok = terminate.pitch.is_none_or(|p| inside(p, qpos[2]));
        // Gymnasium's healthy_state_range: the state but the root's position (x and z, or x, y, z).
        let skip = if root == Root::Planar { 2 } else { 3 };
        let state_ok = terminate.state_max.is_none_or(|max| qpos[skip..].iter().chain(qvel).all(|v| v.abs() < max));
        z_ok && pitch_ok && state_ok
    }

    /// The spec's reward for a step that moved the root from `x_before`, with `action`.
    fn reward(&self, x_before: f64, action: &[f32], healthy: bool) -> f32 {
        let r = &self.body.spec.reward;
        let forward = match r.forward {
            Forward::Clipped if !healthy => return 0.0,
            Forward::Clipped => (r.forward_weight * self.data.qvel()[0]).max(0.0),
            Forward::Linear => r.forward_weight * (self.data.qpos()[0] - x_before) / self.body.dt(),
        };
        let ctrl: f64 = action.iter().map(|&a| (a.clamp(-1.0, 1.0) as f64).powi(2)).sum();
        let bonus = if healthy { r.healthy_bonus } else { 0.0 };
        (forward - r.ctrl_cost * ctrl + bonus) as f32
    }

    fn check_action(&self, action: &[f32]) -> Result<(), EnvError> {
        if action.len() != self.body.actuators {
            return Err(EnvError::ActionLength { expected: self.body.actuators, got: action.len() });
        }
        match action.iter().position(|a| !a.is_finite()) {
            Some(index) => Err(EnvError::ActionNotFinite { index, value: action[index] }),
            None => Ok(()),
        }
    }
}

impl Env for BodyEnv {
    fn obs_dim(&self) -> usize {
        self.obs.len()
    }

    fn action_dim(&self) -> usize {
        self.body.actuators
    }

    fn design_space(&self) -> &DesignSpace {
        self.body.design_space()
    }

    fn design(&self) -> &[f32] {
        &self.xi
    }

    fn set_design(&mut self, xi: &[f32]) -> Result<(), EnvError> {
        self.body.design_space().check(xi)?;
        self.data = MjData::new(Box::new(self.body.compile(xi)?));
        self.xi.copy_from_slice(xi);
        self.measure();
        self.needs_reset = true;
        Ok(())
    }

    fn reset(&mut self, seed: u64) -> Vec<f32> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        // mj_resetData: time 0, warm start and warning counters cleared, so that an episode
        // depends on nothing but (design, seed, actions).
        self.data.reset();
        pose::init_state(&self.body.spec.start, self.body.root, self.height, &mut self.data, &mut rng);
        self.data.set_time(0.0);
        self.steps = 0;
        self.needs_reset = false;
        self.write_obs_state();
        self.obs.clone()
    }

    fn step_into(&mut self, action: &[f32], obs: &mut [f32]) -> Result<Transition, EnvError> {
        if self.needs_reset {
            return Err(EnvError::NeedsReset);
        }
        self.check_action(action)?;
        if obs.len() != self.obs.len() {
            return Err(EnvError::ObsLength { expected: self.obs.len(), got: obs.len() });
        }
        for (c, &a) in self.data.ctrl_mut().iter_mut().zip(action) {
            *c = a.clamp(-1.0, 1.0) as f64;
        }
        let x_before = self.data.qpos()[0];
        for _ in 0..self.body.spec.sim.frame_skip {
            self.data.step();
        }
        self.steps += 1;
        if self.unstable() {
            self.instabilities += 1;
            self.needs_reset = true;
            log::warn!(
                "{} with design {:?}: MuJoCo reported an unstable state at step {}; episode truncated ({} so far)",
                self.body.name(),
                self.xi,
                self.steps,
                self.instabilities
            );
            obs.copy_from_slice(&self.obs);
            return Ok(Transition { reward: 0.0, terminated: false, truncated: true });
        }
        self.write_obs_state();
        obs.copy_from_slice(&self.obs);
        let healthy = self.healthy();
        let reward = self.reward(x_before, action, healthy);
        let transition = Transition { reward, terminated: !healthy, truncated: healthy && self.steps >= self.body.episode_steps() };
        self.needs_reset = transition.done();
        Ok(transition)
    }

    fn frame(&mut self) -> Frame {
        // mj_step leaves the Cartesian poses one substep behind qpos: recompute them.
        self.data.kinematics();
        let model = self.data.model();
        let (xpos, xmat, size) = (self.data.geom_xpos(), self.data.geom_xmat(), model.geom_size());
        let capsules = self
            .geoms
            .iter()
            .map(|&g| {
                let half = if model.geom_type()[g] == MjtGeomBase::mjGEOM_CAPSULE { size[g][1] } else { 0.0 };
                let (p, m) = (xpos[g], xmat[g]);
                // A capsule's axis is its local z: the third column of the rotation. 3-D bodies
                // are drawn from the side: projected on the (x, z) plane.
                let (ax, az) = (m[2] * half, m[8] * half);
                Capsule {
                    a: [(p[0] - ax) as f32, (p[2] - az) as f32],
                    b: [(p[0] + ax) as f32, (p[2] + az) as f32],
                    radius: size[g][0] as f32,
                }
            })
            .collect();
        Frame { capsules, torso_x: self.data.qpos()[0] as f32, time: self.data.time() as f32 }
    }

    fn instabilities(&self) -> u64 {
        self.instabilities
    }

    fn max_episode_steps(&self) -> usize {
        self.body.episode_steps()
    }

    fn dt(&self) -> f32 {
        self.body.dt() as f32
    }
}

fn all_finite(v: &[f64]) -> bool {
    v.iter().all(|x| x.is_finite())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::EnvKind;

    /// A state MuJoCo rejects (NaN velocity) ends the episode as truncated, is counted, and
    /// never reaches the caller as NaN; the next episode runs normally.
    #[test]
    fn instability_truncates_and_is_counted() {
        // SAFETY: the only test of this binary that runs MuJoCo; keeps MUJOCO_LOG.TXT out of
        // the source tree.
        unsafe { crate::route_mujoco_log_to_log_crate() };
        let mut env = BodyEnv::new(EnvKind::HalfCheetah.body(), &[1.0; 6]).unwrap();
        let start = env.reset(0);
        env.data.qvel_mut()[3] = f64::NAN;
        let step = env.step(&[0.0; 6]).unwrap();
        assert!(step.truncated && !step.terminated);
        assert_eq!(step.reward, 0.0);
        assert_eq!(step.obs, start, "the last finite observation is returned");
        assert_eq!(env.instabilities(), 1);
        assert_eq!(env.step(&[0.0; 6]), Err(EnvError::NeedsReset));
        env.reset(0);
        for _ in 0..100 {
            let step = env.step(&[0.5; 6]).unwrap();
            assert!(!step.truncated && step.obs.iter().all(|x| x.is_finite()));
        }
        assert_eq!(env.instabilities(), 1);
    }
}
