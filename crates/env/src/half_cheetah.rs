//! HalfCheetah with a 6-D design (Luck et al. 2019), on MuJoCo's half_cheetah model.
//!
//! Two bodies differ only in their joint ranges:
//! - [`HalfCheetah`] (`half-cheetah`, the default): the seed's body, the ranges of Luck et al.'s
//!   `half_cheetah.xml` ([`REFERENCE_RANGES`]). Its front thigh cannot swing forward past
//!   0.007 rad, which gives another gait than Gymnasium's cheetah.
//! - [`HalfCheetahGym`] (`half-cheetah-gym`): Gymnasium's `HalfCheetah` ranges ([`GYM_RANGES`]).
//!
//! What still differs from the seed's physics, on purpose:
//! - the simulator is MuJoCo 3 (the reference ran PyBullet on the same MJCF): contacts are
//!   MuJoCo's soft constraints, not Bullet's impulses, so equal actions do not give equal
//!   trajectories, and returns are comparable in scale, not value;
//! - the reset pose is computed, not simulated ([`Body::init_state`] below);
//! - mass follows density (Gymnasium's `settotalmass="14"` is dropped, as the reference's
//!   scaled limbs weigh more).

use crate::planar::{self, Body, NJOINT, PlanarEnv, TIMESTEP};
use crate::{DesignSpace, EnvKind};
use mujoco_rs::prelude::*;
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use std::marker::PhantomData;

/// HalfCheetah, the seed's body: torso fixed, ξ scales the six leg segments.
pub type HalfCheetah = PlanarEnv<Cheetah<Reference>>;

/// HalfCheetah with Gymnasium's joint ranges, otherwise the same body.
pub type HalfCheetahGym = PlanarEnv<Cheetah<Gym>>;

/// Joint limits (rad), `[lower, upper]` in the order of [`LIMBS`].
pub type JointRanges = [[f64; 2]; NJOINT];

/// Luck et al.'s `half_cheetah.xml`, the body the seed trains.
pub const REFERENCE_RANGES: JointRanges = [[-0.52, 1.05], [-0.87, 0.87], [-0.87, 0.87], [-1.0, 0.007], [-1.22, 0.87], [-0.488, 0.488]];

/// Gymnasium's (and MuJoCo's) `half_cheetah.xml`.
pub const GYM_RANGES: JointRanges = [[-0.52, 1.05], [-0.785, 0.785], [-0.4, 0.785], [-1.0, 0.7], [-1.2, 0.87], [-0.5, 0.5]];

/// A variant of the cheetah body: its env kind and joint ranges.
pub trait CheetahVariant: Send + 'static {
    /// Which env this is.
    const KIND: EnvKind;
    /// Its joint limits.
    const RANGES: JointRanges;
}

/// The seed's ranges ([`REFERENCE_RANGES`]).
pub struct Reference;

/// Gymnasium's ranges ([`GYM_RANGES`]).
pub struct Gym;

impl CheetahVariant for Reference {
    const KIND: EnvKind = EnvKind::HalfCheetah;
    const RANGES: JointRanges = REFERENCE_RANGES;
}

impl CheetahVariant for Gym {
    const KIND: EnvKind = EnvKind::HalfCheetahGym;
    const RANGES: JointRanges = GYM_RANGES;
}

/// Limb names, in the order of ξ.
pub const LIMBS: [&str; NJOINT] = ["bthigh", "bshin", "bfoot", "fthigh", "fshin", "ffoot"];
/// Capsule half-lengths (m) at ξ = 1.
pub const HALF_LENGTHS: [f64; NJOINT] = [0.145, 0.15, 0.094, 0.133, 0.106, 0.07];
/// Geom position (x, z) in its body at ξ = 1.
pub const GEOM_POS: [[f64; 2]; NJOINT] = [[0.1, -0.13], [-0.14, -0.07], [0.03, -0.097], [-0.07, -0.12], [0.065, -0.09], [0.045, -0.07]];
/// Position (x, z) of the child body (next segment) at ξ = 1; feet have none.
pub const CHILD_POS: [[f64; 2]; 4] = [[0.16, -0.25], [-0.28, -0.14], [-0.14, -0.24], [0.13, -0.18]];
/// Joint torque (N·m) at |a| = 1: 0.9 × MuJoCo's gears, as in the reference.
pub const TORQUES: [f64; NJOINT] = [108.0, 81.0, 54.0, 81.0, 54.0, 27.0];

/// The HalfCheetah [`Body`] with the joint ranges of variant `V`.
pub struct Cheetah<V>(PhantomData<V>);

/// ξ ∈ [0.8, 2.0]^6, default 1, for every variant.
pub fn design_space() -> DesignSpace {
    DesignSpace::uniform(&LIMBS, 0.8, 2.0, 1.0).expect("valid built-in space")
}

impl<V: CheetahVariant> Body for Cheetah<V> {
    const KIND: EnvKind = V::KIND;

    fn design_space() -> DesignSpace {
        design_space()
    }

    fn mjcf(xi: &[f32]) -> String {
        mjcf(xi, &V::RANGES)
    }

    /// Joint angles uniform in (−0.5, 0.5) rad clipped to the limits, velocities zero. The
    /// reference then drops the body from [`start_height`] for 200 frames under reduced
    /// gravity so that it lands gently and comes to rest; here the rest pose is computed
    /// directly ([`planar`]'s `rest_on_ground`): the pitch and height at which the body, rigid
    /// with its sampled joint angles, lies on the ground with its centre of mass lowest. That
    /// is deterministic, costs ~10 µs instead of 800 substeps, and keeps the sampled angles
    /// (the joint springs would pull them back towards 0 during a simulated fall).
    fn init_state(xi: &[f32], data: &mut MjData<Box<MjModel>>, rng: &mut ChaCha8Rng) {
        let angles: [f64; NJOINT] = std::array::from_fn(|_| rng.random_range(-0.5..0.5));
        planar::set_pose(data, start_height(xi), &angles);
        planar::rest_on_ground(data);
    }
}

/// Reference start height of the torso: 2.01 × the longer leg's total half-length.
pub fn start_height(xi: &[f32]) -> f64 {
    let leg = |k: usize| (k..k + 3).map(|i| HALF_LENGTHS[i] * xi[i] as f64).sum::<f64>();
    2.01 * leg(0).max(leg(3))
}

/// MuJoCo's half_cheetah.xml with the legs scaled by `xi` and the joint limits `ranges`,
/// stripped of visuals (textures cost most of the compile time) and with the reference's
/// timing, torques and density-based mass (no `settotalmass`, so bigger limbs weigh more).
fn mjcf(xi: &[f32], ranges: &JointRanges) -> String {
    let s = |v: f64, i: usize| v * xi[i] as f64;
    let geom = |i: usize, axisangle: f64, rgba: &str| {
        format!(
            r#"<geom name="{n}" type="capsule" axisangle="0 1 0 {axisangle}" pos="{x} 0 {z}" size="0.046 {h}" {rgba}/>"#,
            n = LIMBS[i],
            x = s(GEOM_POS[i][0], i),
            z = s(GEOM_POS[i][1], i),
            h = s(HALF_LENGTHS[i], i),
        )
    };
    let child = |c: usize, i: usize| format!("{} 0 {}", s(CHILD_POS[c][0], i), s(CHILD_POS[c][1], i));
    let range = |i: usize| format!("{} {}", ranges[i][0], ranges[i][1]);
    let shin = r#"rgba="0.9 0.6 0.6 1""#;
    format!(
        r#"<mujoco model="half_cheetah">
  <compiler angle="radian" inertiafromgeom="true"/>
  <!-- One kinematic tree: island discovery is pure overhead (~5 % of a step). -->
  <option timestep="{TIMESTEP}" gravity="0 0 -9.81"><flag island="disable"/></option>
  <default>
    <joint armature=".1" damping=".01" limited="true" solimplimit="0 .8 .03" solreflimit=".02 1" stiffness="8"/>
    <geom conaffinity="0" condim="3" contype="1" friction=".4 .1 .1" rgba="0.8 0.6 .4 1" solimp="0.0 0.8 0.01" solref="0.02 1"/>
    <motor ctrllimited="true" ctrlrange="-1 1"/>
  </default>
  <worldbody>
    <geom name="floor" type="plane" conaffinity="1" condim="3" size="40 40 40" rgba="0.8 0.9 0.8 1"/>
    <body name="torso" pos="0 0 0">
      <joint name="rootx" type="slide" axis="1 0 0" armature="0" damping="0" stiffness="0" limited="false"/>
      <joint name="rootz" type="slide" axis="0 0 1" armature="0" damping="0" stiffness="0" limited="false"/>
      <joint name="rooty" type="hinge" axis="0 1 0" armature="0" damping="0" stiffness="0" limited="false"/>
      <geom name="torso" type="capsule" fromto="-.5 0 0 .5 0 0" size="0.046"/>
      <geom name="head" type="capsule" axisangle="0 1 0 .87" pos=".6 0 .1" size="0.046 .15"/>
      <body name="bthigh" pos="-.5 0 0">
        <joint name="bthigh" type="hinge" axis="0 1 0" damping="6" range="{r0}" stiffness="240"/>
        {g0}
        <body name="bshin" pos="{c0}">
          <joint name="bshin" type="hinge" axis="0 1 0" damping="4.5" range="{r1}" stiffness="180"/>
          {g1}
          <body name="bfoot" pos="{c1}">
            <joint name="bfoot" type="hinge" axis="0 1 0" damping="3" range="{r2}" stiffness="120"/>
            {g2}
          </body>
        </body>
      </body>
      <body name="fthigh" pos=".5 0 0">
        <joint name="fthigh" type="hinge" axis="0 1 0" damping="4.5" range="{r3}" stiffness="180"/>
        {g3}
        <body name="fshin" pos="{c2}">
          <joint name="fshin" type="hinge" axis="0 1 0" damping="3" range="{r4}" stiffness="120"/>
          {g4}
          <body name="ffoot" pos="{c3}">
            <joint name="ffoot" type="hinge" axis="0 1 0" damping="1.5" range="{r5}" stiffness="60"/>
            {g5}
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor name="bthigh" joint="bthigh" gear="{t0}"/>
    <motor name="bshin" joint="bshin" gear="{t1}"/>
    <motor name="bfoot" joint="bfoot" gear="{t2}"/>
    <motor name="fthigh" joint="fthigh" gear="{t3}"/>
    <motor name="fshin" joint="fshin" gear="{t4}"/>
    <motor name="ffoot" joint="ffoot" gear="{t5}"/>
  </actuator>
</mujoco>"#,
        g0 = geom(0, -3.8, ""),
        g1 = geom(1, -2.03, shin),
        g2 = geom(2, -0.27, shin),
        g3 = geom(3, 0.52, ""),
        g4 = geom(4, -0.6, shin),
        g5 = geom(5, -0.6, shin),
        c0 = child(0, 0),
        c1 = child(1, 1),
        c2 = child(2, 3),
        c3 = child(3, 4),
        t0 = TORQUES[0],
        t1 = TORQUES[1],
        t2 = TORQUES[2],
        t3 = TORQUES[3],
        t4 = TORQUES[4],
        t5 = TORQUES[5],
        r0 = range(0),
        r1 = range(1),
        r2 = range(2),
        r3 = range(3),
        r4 = range(4),
        r5 = range(5),
    )
}
