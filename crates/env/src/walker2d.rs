//! Walker2d with a 6-D design, on Gymnasium's walker2d_v5 model.

use crate::planar::{self, Body, NJOINT, PlanarEnv, TIMESTEP};
use crate::{DesignSpace, EnvKind};
use mujoco_rs::prelude::*;
use rand::Rng;
use rand_chacha::ChaCha8Rng;

/// Walker2d: torso fixed, ξ scales the six leg segments.
pub type Walker2d = PlanarEnv<Walker>;

/// Limb names (right thigh, leg, foot, then left), in the order of ξ.
pub const LIMBS: [&str; NJOINT] = ["thigh", "leg", "foot", "thigh_left", "leg_left", "foot_left"];
/// Capsule half-lengths (m) at ξ = 1 (thigh, leg, foot); both sides are equal.
pub const HALF_LENGTHS: [f64; 3] = [0.225, 0.25, 0.1];
/// Joint torque (N·m) at |a| = 1: 0.9 × (100, 50, 20) per side.
pub const TORQUES: [f64; NJOINT] = [90.0, 45.0, 18.0, 90.0, 45.0, 18.0];
/// Gymnasium's healthy torso height range (m) at ξ = 1, where the torso starts at 1.25 m.
pub const HEALTHY_Z: [f64; 2] = [0.8, 2.0];
/// Gymnasium's healthy pitch range (rad); pitch does not depend on limb lengths.
pub const HEALTHY_ANGLE: [f64; 2] = [-1.0, 1.0];
/// Gymnasium's reset noise: uniform ± this on every qpos and qvel.
const RESET_NOISE: f64 = 5e-3;
/// Torso half-length + the feet's height above the ground when standing (m).
const TORSO_HALF: f64 = 0.2;
const FOOT_HEIGHT: f64 = 0.1;

/// The Walker2d [`Body`].
pub struct Walker;

impl Body for Walker {
    const KIND: EnvKind = EnvKind::Walker2d;

    fn design_space() -> DesignSpace {
        DesignSpace::uniform(&LIMBS, 0.5, 1.5, 1.0).expect("valid built-in space")
    }

    fn mjcf(xi: &[f32]) -> String {
        mjcf(xi)
    }

    /// Gymnasium's reset: standing straight with the torso at [`standing_height`], plus uniform
    /// noise of ±0.005 on every position and velocity (joint angles clipped to their limits).
    /// No settling: as in Gymnasium the feet start 4 cm above the ground.
    fn init_state(xi: &[f32], data: &mut MjData<Box<MjModel>>, rng: &mut ChaCha8Rng) {
        let mut noise = || rng.random_range(-RESET_NOISE..RESET_NOISE);
        let angles: [f64; NJOINT] = std::array::from_fn(|_| noise());
        let root = [noise(), noise(), noise()];
        planar::set_pose(data, standing_height(xi), &angles);
        for (q, r) in data.qpos_mut().iter_mut().zip(root) {
            *q += r;
        }
        for v in data.qvel_mut() {
            *v = noise();
        }
    }

    fn healthy(xi: &[f32], qpos: &[f64]) -> bool {
        let ([zlo, zhi], [alo, ahi]) = (healthy_z(xi), HEALTHY_ANGLE);
        zlo < qpos[1] && qpos[1] < zhi && alo < qpos[2] && qpos[2] < ahi
    }
}

/// Torso height when standing straight on the longer leg (1.25 m at ξ = 1).
pub fn standing_height(xi: &[f32]) -> f64 {
    let leg = |k: usize| 2.0 * (HALF_LENGTHS[0] * xi[k] as f64 + HALF_LENGTHS[1] * xi[k + 1] as f64);
    TORSO_HALF + leg(0).max(leg(3)) + FOOT_HEIGHT
}

/// Gymnasium's healthy z range scaled by the standing height: a walker whose legs are 30 %
/// shorter has fallen when its torso is 30 % lower than the default one's threshold.
pub fn healthy_z(xi: &[f32]) -> [f64; 2] {
    let scale = standing_height(xi) / standing_height(&[1.0; NJOINT]);
    HEALTHY_Z.map(|z| z * scale)
}

/// walker2d_v5.xml (feet friction 1.9) in local coordinates with body frames at the joints,
/// the legs scaled by `xi`, no visuals, and the reference's torques and timing: 0.0165 s steps
/// of 4 Euler substeps like the cheetah, instead of Gymnasium's 4 RK4 substeps of 0.002 s.
fn mjcf(xi: &[f32]) -> String {
    let leg = |side: usize, suffix: &str, rgba: &str| {
        let [thigh, shin, foot] = std::array::from_fn(|i| HALF_LENGTHS[i] * xi[3 * side + i] as f64);
        format!(
            r#"<body name="thigh{suffix}" pos="0 0 -{TORSO_HALF}">
        <joint name="thigh{suffix}_joint" axis="0 -1 0" range="-150 0"/>
        <geom name="thigh{suffix}_geom" type="capsule" friction="0.9" pos="0 0 -{thigh}" size="0.05 {thigh}" {rgba}/>
        <body name="leg{suffix}" pos="0 0 -{t2}">
          <joint name="leg{suffix}_joint" axis="0 -1 0" range="-150 0"/>
          <geom name="leg{suffix}_geom" type="capsule" friction="0.9" pos="0 0 -{shin}" size="0.04 {shin}" {rgba}/>
          <body name="foot{suffix}" pos="0 0 -{s2}">
            <joint name="foot{suffix}_joint" axis="0 -1 0" range="-45 45"/>
            <geom name="foot{suffix}_geom" type="capsule" friction="1.9" pos="{foot} 0 0" quat="0.70710678118654757 0 -0.70710678118654746 0" size="0.06 {foot}" {rgba}/>
          </body>
        </body>
      </body>"#,
            t2 = 2.0 * thigh,
            s2 = 2.0 * shin,
        )
    };
    let motors: String = LIMBS
        .iter()
        .zip(TORQUES)
        .map(|(name, gear)| format!(r#"<motor name="{name}" joint="{name}_joint" gear="{gear}" ctrllimited="true" ctrlrange="-1 1"/>"#))
        .collect::<Vec<_>>()
        .join("\n    ");
    format!(
        r#"<mujoco model="walker2d">
  <compiler angle="degree" inertiafromgeom="true"/>
  <!-- One kinematic tree: island discovery is pure overhead (~5 % of a step). -->
  <option timestep="{TIMESTEP}"><flag island="disable"/></option>
  <default>
    <joint armature="0.01" damping=".1" limited="true"/>
    <geom conaffinity="0" condim="3" contype="1" density="1000" friction=".7 .1 .1" rgba="0.8 0.6 .4 1"/>
  </default>
  <worldbody>
    <geom name="floor" type="plane" conaffinity="1" condim="3" size="40 40 40" rgba="0.8 0.9 0.8 1"/>
    <body name="torso" pos="0 0 0">
      <joint name="rootx" type="slide" axis="1 0 0" armature="0" damping="0" stiffness="0" limited="false"/>
      <joint name="rootz" type="slide" axis="0 0 1" armature="0" damping="0" stiffness="0" limited="false"/>
      <joint name="rooty" type="hinge" axis="0 1 0" armature="0" damping="0" stiffness="0" limited="false"/>
      <geom name="torso_geom" type="capsule" friction="0.9" size="0.05 {TORSO_HALF}"/>
      {right}
      {left}
    </body>
  </worldbody>
  <actuator>
    {motors}
  </actuator>
</mujoco>"#,
        right = leg(0, "", ""),
        left = leg(1, "_left", r#"rgba=".7 .3 .6 1""#),
    )
}
