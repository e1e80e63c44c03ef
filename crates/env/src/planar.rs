//! The machinery both bodies share: a planar MuJoCo body (root x, z, pitch + 6 hinges) with a
//! design vector, Gymnasium-style stepping, observations, instability guard and drawing.

use crate::{Capsule, DesignSpace, Env, EnvError, EnvKind, Frame, Transition};
use mujoco_rs::prelude::*;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::marker::PhantomData;

/// MuJoCo substep (s): the reference's 0.0165 s control step split into 4.
pub const TIMESTEP: f64 = 0.004125;
/// MuJoCo substeps per env step.
pub const SUBSTEPS: usize = 4;
/// Steps per episode (then truncated).
pub const EPISODE_STEPS: usize = 1000;
/// Actuated hinge joints (and design values) of both bodies.
pub const NJOINT: usize = 6;
/// Robot part of the observation (the design follows).
pub const ROBOT_OBS: usize = 17;
/// qpos/qvel index of the root x slider, root z slider and pitch hinge.
const ROOTX: usize = 0;
const ROOTZ: usize = 1;
const ROOTY: usize = 2;
/// First actuated joint in qpos/qvel.
const JOINT0: usize = 3;

/// What makes one body differ from another. The rest is [`PlanarEnv`].
pub trait Body: Send + 'static {
    /// Which env this is.
    const KIND: EnvKind;
    /// Names, bounds and default of ξ.
    fn design_space() -> DesignSpace;
    /// The MJCF model for design `xi` (already checked against the space).
    fn mjcf(xi: &[f32]) -> String;
    /// Initial state of an episode: writes qpos (root x, z, pitch, 6 joints) and qvel into the
    /// freshly reset `data`, and may settle it (it must be deterministic given `rng`).
    fn init_state(xi: &[f32], data: &mut MjData<Box<MjModel>>, rng: &mut ChaCha8Rng);
    /// Whether the state is still healthy; unhealthy ends the episode as terminated.
    fn healthy(_xi: &[f32], _qpos: &[f64]) -> bool {
        true
    }
}

/// A planar body of kind `B`, owning its compiled MuJoCo model and data.
///
/// `MjData<Box<MjModel>>` owns the model, so the env is `Send` and a design change replaces both
/// in one assignment.
pub struct PlanarEnv<B: Body> {
    space: DesignSpace,
    xi: Vec<f32>,
    data: MjData<Box<MjModel>>,
    /// Lower/upper limit of each actuated joint, read back from the compiled model.
    ranges: [[f64; 2]; NJOINT],
    /// Geom ids of the body's capsules (everything but the floor).
    capsules: Vec<usize>,
    /// Last finite observation, returned again when an instability truncates the episode.
    obs: Vec<f32>,
    steps: usize,
    needs_reset: bool,
    instabilities: u64,
    body: PhantomData<B>,
}

impl<B: Body> PlanarEnv<B> {
    /// Builds the body with design `xi`; errors name the limb and bound that are violated.
    pub fn new(xi: &[f32]) -> Result<Self, EnvError> {
        let space = B::design_space();
        space.check(xi)?;
        let data = compile::<B>(xi)?;
        let mut env = Self {
            ranges: joint_ranges(data.model()),
            capsules: capsule_geoms(data.model()),
            obs: vec![0.0; ROBOT_OBS + space.dim()],
            space,
            xi: xi.to_vec(),
            data,
            steps: 0,
            needs_reset: true,
            instabilities: 0,
            body: PhantomData,
        };
        env.write_obs_state();
        Ok(env)
    }

    /// Builds the body with its default design.
    pub fn with_default_design() -> Self {
        let xi = B::design_space().default_design().to_vec();
        Self::new(&xi).expect("the built-in default design compiles")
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

    /// Joint limits (rad) of the 6 actuated joints, in design order.
    pub fn joint_ranges(&self) -> [[f64; 2]; NJOINT] {
        self.ranges
    }

    /// Fills `self.obs` from the MuJoCo state.
    fn write_obs_state(&mut self) {
        let (qpos, qvel) = (self.data.qpos(), self.data.qvel());
        let o = &mut self.obs;
        for j in 0..NJOINT {
            let [lo, hi] = self.ranges[j];
            o[j] = (2.0 * (qpos[JOINT0 + j] - lo) / (hi - lo) - 1.0) as f32;
            o[NJOINT + j] = (0.1 * qvel[JOINT0 + j]) as f32;
        }
        o[12] = qvel[ROOTX] as f32;
        o[13] = qvel[ROOTY] as f32;
        o[14] = qvel[ROOTZ] as f32;
        o[15] = qpos[ROOTY] as f32;
        o[16] = qpos[ROOTZ] as f32;
        o[ROBOT_OBS..].copy_from_slice(&self.xi);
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

    fn check_action(&self, action: &[f32]) -> Result<(), EnvError> {
        if action.len() != NJOINT {
            return Err(EnvError::ActionLength { expected: NJOINT, got: action.len() });
        }
        match action.iter().position(|a| !a.is_finite()) {
            Some(index) => Err(EnvError::ActionNotFinite { index, value: action[index] }),
            None => Ok(()),
        }
    }
}

impl<B: Body> Env for PlanarEnv<B> {
    fn obs_dim(&self) -> usize {
        self.obs.len()
    }

    fn action_dim(&self) -> usize {
        NJOINT
    }

    fn design_space(&self) -> &DesignSpace {
        &self.space
    }

    fn design(&self) -> &[f32] {
        &self.xi
    }

    fn set_design(&mut self, xi: &[f32]) -> Result<(), EnvError> {
        self.space.check(xi)?;
        self.data = compile::<B>(xi)?;
        self.ranges = joint_ranges(self.data.model());
        self.capsules = capsule_geoms(self.data.model());
        self.xi.copy_from_slice(xi);
        self.needs_reset = true;
        Ok(())
    }

    fn reset(&mut self, seed: u64) -> Vec<f32> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        // mj_resetData: time 0, warm start and warning counters cleared, so that an episode
        // depends on nothing but (design, seed, actions).
        self.data.reset();
        B::init_state(&self.xi, &mut self.data, &mut rng);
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
        for _ in 0..SUBSTEPS {
            self.data.step();
        }
        self.steps += 1;
        if self.unstable() {
            self.instabilities += 1;
            self.needs_reset = true;
            log::warn!(
                "{} with design {:?}: MuJoCo reported an unstable state at step {}; episode truncated ({} so far)",
                B::KIND,
                self.xi,
                self.steps,
                self.instabilities
            );
            obs.copy_from_slice(&self.obs);
            return Ok(Transition { reward: 0.0, terminated: false, truncated: true });
        }
        self.write_obs_state();
        obs.copy_from_slice(&self.obs);
        let healthy = B::healthy(&self.xi, self.data.qpos());
        let reward = if healthy { (self.data.qvel()[ROOTX] / 10.0).max(0.0) as f32 } else { 0.0 };
        let transition = Transition { reward, terminated: !healthy, truncated: healthy && self.steps >= EPISODE_STEPS };
        self.needs_reset = transition.done();
        Ok(transition)
    }

    fn frame(&mut self) -> Frame {
        // mj_step leaves the Cartesian poses one substep behind qpos: recompute them.
        self.data.kinematics();
        let model = self.data.model();
        let (xpos, xmat, size) = (self.data.geom_xpos(), self.data.geom_xmat(), model.geom_size());
        let capsules = self
            .capsules
            .iter()
            .map(|&g| {
                let (p, m, half) = (xpos[g], xmat[g], size[g][1]);
                // A capsule's axis is its local z: the third column of the rotation.
                let (ax, az) = (m[2] * half, m[8] * half);
                Capsule {
                    a: [(p[0] - ax) as f32, (p[2] - az) as f32],
                    b: [(p[0] + ax) as f32, (p[2] + az) as f32],
                    radius: size[g][0] as f32,
                }
            })
            .collect();
        Frame { capsules, torso_x: self.data.qpos()[ROOTX] as f32, time: self.data.time() as f32 }
    }

    fn instabilities(&self) -> u64 {
        self.instabilities
    }

    fn max_episode_steps(&self) -> usize {
        EPISODE_STEPS
    }

    fn dt(&self) -> f32 {
        (TIMESTEP * SUBSTEPS as f64) as f32
    }
}

fn all_finite(v: &[f64]) -> bool {
    v.iter().all(|x| x.is_finite())
}

/// Compiles the body's MJCF for `xi` and allocates its data.
fn compile<B: Body>(xi: &[f32]) -> Result<MjData<Box<MjModel>>, EnvError> {
    let model = MjModel::from_xml_string(&B::mjcf(xi)).map_err(|e| EnvError::Compile(e.to_string()))?;
    debug_assert_eq!((model.ffi().nq, model.ffi().nu), ((JOINT0 + NJOINT) as _, NJOINT as _));
    Ok(MjData::new(Box::new(model)))
}

fn joint_ranges(model: &MjModel) -> [[f64; 2]; NJOINT] {
    std::array::from_fn(|j| model.jnt_range()[JOINT0 + j])
}

fn capsule_geoms(model: &MjModel) -> Vec<usize> {
    (0..model.ffi().ngeom as usize).filter(|&g| model.geom_type()[g] == MjtGeomBase::mjGEOM_CAPSULE).collect()
}

/// Sets the 6 joint angles to `angles` clipped to the joint limits, root at (0, `z`), pitch 0,
/// all velocities zero.
pub(crate) fn set_pose(data: &mut MjData<Box<MjModel>>, z: f64, angles: &[f64; NJOINT]) {
    let ranges = joint_ranges(data.model());
    let qpos = data.qpos_mut();
    qpos[ROOTX] = 0.0;
    qpos[ROOTZ] = z;
    qpos[ROOTY] = 0.0;
    for j in 0..NJOINT {
        qpos[JOINT0 + j] = angles[j].clamp(ranges[j][0], ranges[j][1]);
    }
    data.qvel_mut().fill(0.0);
}

/// Drops the body, as a rigid whole with its current joint angles, into the pose where it
/// rests on flat ground (root x kept): the pitch that minimises the height of the centre of mass once the body is
/// lowered until its lowest capsule point touches the ground, found by walking downhill from
/// pitch 0 (the way it tips over when dropped) and refining by golden-section search.
/// Velocities are zero. It costs one kinematics pass and ~100 evaluations of a 2-D formula.
pub(crate) fn rest_on_ground(data: &mut MjData<Box<MjModel>>) {
    data.qpos_mut()[ROOTY] = 0.0;
    data.qvel_mut().fill(0.0);
    data.kinematics();
    let shape = RigidShape::new(data);
    let pitch = downhill(|t| shape.com_height(t));
    let qpos = data.qpos_mut();
    qpos[ROOTY] = pitch;
    qpos[ROOTZ] = -shape.lowest(pitch);
}

/// The body frozen at pitch 0: capsule end circles and the centre of mass relative to the
/// root, in the (x, z) plane.
struct RigidShape {
    /// (x, z, radius) of every capsule end.
    ends: Vec<[f64; 3]>,
    com: [f64; 2],
}

impl RigidShape {
    fn new(data: &MjData<Box<MjModel>>) -> Self {
        let model = data.model();
        let root = [data.qpos()[ROOTX], data.qpos()[ROOTZ]];
        let ends = capsule_geoms(model)
            .into_iter()
            .flat_map(|g| {
                let (p, m, size) = (data.geom_xpos()[g], data.geom_xmat()[g], model.geom_size()[g]);
                [-1.0, 1.0].map(|s| [p[0] - root[0] + s * m[2] * size[1], p[2] - root[1] + s * m[8] * size[1], size[0]])
            })
            .collect();
        let (mass, xipos) = (model.body_mass(), data.xipos());
        let total: f64 = mass.iter().sum();
        let moment = |k: usize| (0..mass.len()).map(|b| mass[b] * xipos[b][k]).sum::<f64>() / total;
        Self { ends, com: [moment(0) - root[0], moment(2) - root[1]] }
    }

    /// Height of the lowest capsule point relative to the root at pitch `t` (MuJoCo's rotation about
    /// +y: z' = z cos t − x sin t).
    fn lowest(&self, t: f64) -> f64 {
        let (sin, cos) = t.sin_cos();
        self.ends.iter().map(|&[x, z, r]| z * cos - x * sin - r).fold(f64::INFINITY, f64::min)
    }

    /// Height of the centre of mass above the ground at pitch `t`, body lowered to touch.
    fn com_height(&self, t: f64) -> f64 {
        let (sin, cos) = t.sin_cos();
        self.com[1] * cos - self.com[0] * sin - self.lowest(t)
    }
}

/// The local minimum of `f` reached by walking downhill from 0 in steps of 0.01, refined to
/// ~1e-7 by golden-section search.
fn downhill(f: impl Fn(f64) -> f64) -> f64 {
    const STEP: f64 = 0.01;
    let dir = if f(STEP) < f(-STEP) { 1.0 } else { -1.0 };
    let mut t = 0.0;
    while f(t + dir * STEP) < f(t) && t.abs() < std::f64::consts::PI {
        t += dir * STEP;
    }
    let (mut a, mut b) = (t - STEP, t + STEP);
    let ratio = (5f64.sqrt() - 1.0) / 2.0;
    for _ in 0..40 {
        let (c, d) = (b - ratio * (b - a), a + ratio * (b - a));
        if f(c) < f(d) { b = d } else { a = c }
    }
    (a + b) / 2.0
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::HalfCheetah;

    /// A state MuJoCo rejects (NaN velocity) ends the episode as truncated, is counted, and
    /// never reaches the caller as NaN; the next episode runs normally.
    #[test]
    fn instability_truncates_and_is_counted() {
        // SAFETY: the only test of this binary that runs MuJoCo; keeps MUJOCO_LOG.TXT out of
        // the source tree.
        unsafe { crate::route_mujoco_log_to_log_crate() };
        let mut env = HalfCheetah::new(&[1.0; NJOINT]).unwrap();
        let start = env.reset(0);
        env.data.qvel_mut()[JOINT0] = f64::NAN;
        let step = env.step(&[0.0; NJOINT]).unwrap();
        assert!(step.truncated && !step.terminated);
        assert_eq!(step.reward, 0.0);
        assert_eq!(step.obs, start, "the last finite observation is returned");
        assert_eq!(env.instabilities(), 1);
        assert_eq!(env.step(&[0.0; NJOINT]), Err(EnvError::NeedsReset));
        env.reset(0);
        for _ in 0..100 {
            let step = env.step(&[0.5; NJOINT]).unwrap();
            assert!(!step.truncated && step.obs.iter().all(|x| x.is_finite()));
        }
        assert_eq!(env.instabilities(), 1);
    }
}
