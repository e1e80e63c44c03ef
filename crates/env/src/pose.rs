//! Start poses: standing at a clearance above the ground, or laid at rest on it.

use crate::spec::{DropHeight, Root, StartSpec};
use mujoco_rs::prelude::*;
use rand::Rng;
use rand_chacha::ChaCha8Rng;

/// The body's drawable geoms (capsules and spheres not fixed to the world), in model order.
pub(crate) fn body_geoms(model: &MjModel) -> Vec<usize> {
    let (types, bodies) = (model.geom_type(), model.geom_bodyid());
    (0..model.ffi().ngeom as usize)
        .filter(|&g| bodies[g] != 0 && matches!(types[g], MjtGeomBase::mjGEOM_CAPSULE | MjtGeomBase::mjGEOM_SPHERE))
        .collect()
}

/// Height of the lowest point of geom `g` in the current kinematics.
fn lowest_point(model: &MjModel, data: &MjData<Box<MjModel>>, g: usize) -> f64 {
    let (z, size) = (data.geom_xpos()[g][2], model.geom_size()[g]);
    match model.geom_type()[g] {
        // A capsule's axis is its local z: the third column of the rotation.
        MjtGeomBase::mjGEOM_CAPSULE => z - data.geom_xmat()[g][8].abs() * size[1] - size[0],
        MjtGeomBase::mjGEOM_SPHERE => z - size[0],
        _ => z - model.geom_rbound()[g],
    }
}

/// The root height at which the standing pose (every joint angle 0, clipped to its limits) has
/// its lowest point `clearance` above the ground. Leaves `data` reset.
pub(crate) fn standing_height(data: &mut MjData<Box<MjModel>>, root: Root, clearance: f64) -> f64 {
    data.reset();
    let (z0, joints) = (data.model().qpos0()[root.z()], data.model().ffi().njnt as usize - root.joints());
    set_pose(data, root, z0, &vec![0.0; joints]);
    data.kinematics();
    let model = data.model();
    let geoms: Vec<usize> = (0..model.ffi().ngeom as usize).filter(|&g| model.geom_bodyid()[g] != 0).collect();
    let lowest = geoms.iter().map(|&g| lowest_point(model, data, g)).fold(f64::INFINITY, f64::min);
    let height = data.qpos()[root.z()] + clearance - lowest;
    data.reset();
    height
}

/// Draws an episode's start into the freshly reset `data`: qpos and qvel, deterministic in `rng`.
pub(crate) fn init_state(start: &StartSpec, root: Root, height: f64, data: &mut MjData<Box<MjModel>>, rng: &mut ChaCha8Rng) {
    let joints = data.model().ffi().njnt as usize - root.joints();
    match start {
        StartSpec::Stand { noise, .. } => {
            let mut draw = uniform(rng, *noise);
            let angles: Vec<f64> = (0..joints).map(|_| draw()).collect();
            let offsets: Vec<f64> = (0..root.nq()).map(|_| draw()).collect();
            set_pose(data, root, height, &angles);
            for (q, r) in data.qpos_mut().iter_mut().zip(offsets) {
                *q += r;
            }
            for v in data.qvel_mut() {
                *v = draw();
            }
        }
        StartSpec::Rest { joint_angles, drop_height } => {
            let mut draw = uniform(rng, *joint_angles);
            let angles: Vec<f64> = (0..joints).map(|_| draw()).collect();
            let z = drop_height.as_ref().map_or(0.0, |d| drop(data.model(), d));
            set_pose(data, root, z, &angles);
            rest_on_ground(data);
        }
    }
}

/// Uniform draws in (−half, half); none at all when `half` is 0.
fn uniform(rng: &mut ChaCha8Rng, half: f64) -> impl FnMut() -> f64 + '_ {
    move || if half > 0.0 { rng.random_range(-half..half) } else { 0.0 }
}

/// `factor` × the longest chain's summed capsule half-lengths, in the model at hand.
fn drop(model: &MjModel, d: &DropHeight) -> f64 {
    let half = |name: &String| model.geom_size()[model.name_to_id(MjtObjBase::mjOBJ_GEOM, name).expect("checked by the spec")][1];
    let longest = d.chains.iter().map(|chain| chain.iter().map(half).sum::<f64>()).fold(f64::NEG_INFINITY, f64::max);
    d.factor * longest
}

/// The root at the model's own pose with height `z` (pitch 0 for a planar root, the model's
/// orientation for a free one), the joint angles `angles` clipped to their limits, all
/// velocities zero.
fn set_pose(data: &mut MjData<Box<MjModel>>, root: Root, z: f64, angles: &[f64]) {
    let first = root.joints();
    let ranges: Vec<[f64; 2]> = data.model().jnt_range()[first..].to_vec();
    let qpos0: Vec<f64> = data.model().qpos0()[..root.nq()].to_vec();
    let qpos = data.qpos_mut();
    qpos[..root.nq()].copy_from_slice(&qpos0);
    if root == Root::Planar {
        qpos[..3].fill(0.0);
    }
    qpos[root.z()] = z;
    for (j, (&angle, [lo, hi])) in angles.iter().zip(ranges).enumerate() {
        qpos[root.nq() + j] = angle.clamp(lo, hi);
    }
    data.qvel_mut().fill(0.0);
}

/// qpos/qvel index of a planar root's x slider, z slider and pitch hinge.
const ROOTX: usize = 0;
const ROOTZ: usize = 1;
const ROOTY: usize = 2;

/// Drops a planar body, as a rigid whole with its current joint angles, into the pose where it
/// rests on flat ground (root x kept): the pitch that minimises the height of the centre of
/// mass once the body is lowered until its lowest capsule point touches the ground, found by
/// walking downhill from pitch 0 (the way it tips over when dropped) and refining by
/// golden-section search. Velocities are zero. It costs one kinematics pass and ~100
/// evaluations of a 2-D formula, where the reference simulates 800 substeps; it also keeps
/// the drawn angles, which joint springs would pull back towards 0 during a simulated fall.
fn rest_on_ground(data: &mut MjData<Box<MjModel>>) {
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
        let ends = body_geoms(model)
            .into_iter()
            .flat_map(|g| {
                let (p, m, size) = (data.geom_xpos()[g], data.geom_xmat()[g], model.geom_size()[g]);
                let half = if model.geom_type()[g] == MjtGeomBase::mjGEOM_CAPSULE { size[1] } else { 0.0 };
                [-1.0, 1.0].map(|s| [p[0] - root[0] + s * m[2] * half, p[2] - root[1] + s * m[8] * half, size[0]])
            })
            .collect();
        let (mass, xipos) = (model.body_mass(), data.xipos());
        let total: f64 = mass.iter().sum();
        let moment = |k: usize| (0..mass.len()).map(|b| mass[b] * xipos[b][k]).sum::<f64>() / total;
        Self { ends, com: [moment(0) - root[0], moment(2) - root[1]] }
    }

    /// Height of the lowest capsule point relative to the root at pitch `t` (MuJoCo's rotation
    /// about +y: z' = z cos t − x sin t).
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
