<!-- HalfCheetah at the default design (every scale factor 1): MuJoCo's half_cheetah.xml with
     the joint ranges of Luck et al.'s half_cheetah.xml, stripped of visuals (textures cost most
     of the compile time), with the reference's timing (4 substeps of 0.004125 s), torques
     (0.9 x MuJoCo's gears) and density-based mass (no settotalmass, so bigger limbs weigh
     more). half-cheetah.toml says which attributes each design value scales. -->
<mujoco model="half_cheetah">
  <compiler angle="radian" inertiafromgeom="true"/>
  <!-- One kinematic tree: island discovery is pure overhead (~5 % of a step). -->
  <option timestep="0.004125" gravity="0 0 -9.81"><flag island="disable"/></option>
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
        <joint name="bthigh" type="hinge" axis="0 1 0" damping="6" range="-0.52 1.05" stiffness="240"/>
        <geom name="bthigh" type="capsule" axisangle="0 1 0 -3.8" pos="0.1 0 -0.13" size="0.046 0.145" />
        <body name="bshin" pos="0.16 0 -0.25">
          <joint name="bshin" type="hinge" axis="0 1 0" damping="4.5" range="-0.87 0.87" stiffness="180"/>
          <geom name="bshin" type="capsule" axisangle="0 1 0 -2.03" pos="-0.14 0 -0.07" size="0.046 0.15" rgba="0.9 0.6 0.6 1"/>
          <body name="bfoot" pos="-0.28 0 -0.14">
            <joint name="bfoot" type="hinge" axis="0 1 0" damping="3" range="-0.87 0.87" stiffness="120"/>
            <geom name="bfoot" type="capsule" axisangle="0 1 0 -0.27" pos="0.03 0 -0.097" size="0.046 0.094" rgba="0.9 0.6 0.6 1"/>
          </body>
        </body>
      </body>
      <body name="fthigh" pos=".5 0 0">
        <joint name="fthigh" type="hinge" axis="0 1 0" damping="4.5" range="-1 0.007" stiffness="180"/>
        <geom name="fthigh" type="capsule" axisangle="0 1 0 0.52" pos="-0.07 0 -0.12" size="0.046 0.133" />
        <body name="fshin" pos="-0.14 0 -0.24">
          <joint name="fshin" type="hinge" axis="0 1 0" damping="3" range="-1.22 0.87" stiffness="120"/>
          <geom name="fshin" type="capsule" axisangle="0 1 0 -0.6" pos="0.065 0 -0.09" size="0.046 0.106" rgba="0.9 0.6 0.6 1"/>
          <body name="ffoot" pos="0.13 0 -0.18">
            <joint name="ffoot" type="hinge" axis="0 1 0" damping="1.5" range="-0.488 0.488" stiffness="60"/>
            <geom name="ffoot" type="capsule" axisangle="0 1 0 -0.6" pos="0.045 0 -0.07" size="0.046 0.07" rgba="0.9 0.6 0.6 1"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor name="bthigh" joint="bthigh" gear="108"/>
    <motor name="bshin" joint="bshin" gear="81"/>
    <motor name="bfoot" joint="bfoot" gear="54"/>
    <motor name="fthigh" joint="fthigh" gear="81"/>
    <motor name="fshin" joint="fshin" gear="54"/>
    <motor name="ffoot" joint="ffoot" gear="27"/>
  </actuator>
</mujoco>