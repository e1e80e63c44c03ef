<!-- Walker2d at the default design: Gymnasium's walker2d_v5.xml (feet friction 1.9) in local
     coordinates, with body frames at the joints, no visuals, and the reference's torques
     (0.9 x Gymnasium's gears) and timing: 4 Euler substeps of 0.004125 s like the cheetah,
     instead of Gymnasium's 4 RK4 substeps of 0.002 s. walker2d.toml says which attributes each
     design value scales. -->
<mujoco model="walker2d">
  <compiler angle="degree" inertiafromgeom="true"/>
  <!-- One kinematic tree: island discovery is pure overhead (~5 % of a step). -->
  <option timestep="0.004125"><flag island="disable"/></option>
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
      <geom name="torso_geom" type="capsule" friction="0.9" size="0.05 0.2"/>
      <body name="thigh" pos="0 0 -0.2">
        <joint name="thigh_joint" axis="0 -1 0" range="-150 0"/>
        <geom name="thigh_geom" type="capsule" friction="0.9" pos="0 0 -0.225" size="0.05 0.225"/>
        <body name="leg" pos="0 0 -0.45">
          <joint name="leg_joint" axis="0 -1 0" range="-150 0"/>
          <geom name="leg_geom" type="capsule" friction="0.9" pos="0 0 -0.25" size="0.04 0.25"/>
          <body name="foot" pos="0 0 -0.5">
            <joint name="foot_joint" axis="0 -1 0" range="-45 45"/>
            <geom name="foot_geom" type="capsule" friction="1.9" pos="0.1 0 0" quat="0.70710678118654757 0 -0.70710678118654746 0" size="0.06 0.1"/>
          </body>
        </body>
      </body>
      <body name="thigh_left" pos="0 0 -0.2">
        <joint name="thigh_left_joint" axis="0 -1 0" range="-150 0"/>
        <geom name="thigh_left_geom" type="capsule" friction="0.9" pos="0 0 -0.225" size="0.05 0.225" rgba=".7 .3 .6 1"/>
        <body name="leg_left" pos="0 0 -0.45">
          <joint name="leg_left_joint" axis="0 -1 0" range="-150 0"/>
          <geom name="leg_left_geom" type="capsule" friction="0.9" pos="0 0 -0.25" size="0.04 0.25" rgba=".7 .3 .6 1"/>
          <body name="foot_left" pos="0 0 -0.5">
            <joint name="foot_left_joint" axis="0 -1 0" range="-45 45"/>
            <geom name="foot_left_geom" type="capsule" friction="1.9" pos="0.1 0 0" quat="0.70710678118654757 0 -0.70710678118654746 0" size="0.06 0.1" rgba=".7 .3 .6 1"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor name="thigh" joint="thigh_joint" gear="90" ctrllimited="true" ctrlrange="-1 1"/>
    <motor name="leg" joint="leg_joint" gear="45" ctrllimited="true" ctrlrange="-1 1"/>
    <motor name="foot" joint="foot_joint" gear="18" ctrllimited="true" ctrlrange="-1 1"/>
    <motor name="thigh_left" joint="thigh_left_joint" gear="90" ctrllimited="true" ctrlrange="-1 1"/>
    <motor name="leg_left" joint="leg_left_joint" gear="45" ctrllimited="true" ctrlrange="-1 1"/>
    <motor name="foot_left" joint="foot_left_joint" gear="18" ctrllimited="true" ctrlrange="-1 1"/>
  </actuator>
</mujoco>