<!-- A planar body whose knee has no range. -->
<mujoco>
  <worldbody>
    <body name="torso">
      <joint name="rootx" type="slide" axis="1 0 0"/>
      <joint name="rootz" type="slide" axis="0 0 1"/>
      <joint name="rooty" type="hinge" axis="0 1 0"/>
      <geom name="thigh_geom" type="capsule" fromto="0 0 0 0 0 -0.45" size="0.05"/>
      <body name="leg" pos="0 0 -0.45">
        <joint name="leg_joint" type="hinge" axis="0 -1 0"/>
        <geom name="leg_geom" type="capsule" fromto="0 0 0 0 0 -0.5" size="0.04"/>
      </body>
    </body>
  </worldbody>
  <actuator><motor joint="leg_joint" ctrlrange="-1 1" ctrllimited="true"/></actuator>
</mujoco>
