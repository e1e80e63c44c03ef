<!-- A body hinged to the world: no free or planar root. -->
<mujoco>
  <worldbody>
    <body name="torso">
      <joint name="hinge" type="hinge" axis="0 1 0" range="-1 1"/>
      <geom name="thigh_geom" type="capsule" fromto="0 0 0 0 0 -0.45" size="0.05"/>
      <body name="leg" pos="0 0 -0.45">
        <joint name="leg_joint" type="hinge" axis="0 1 0" range="-1 1"/>
        <geom name="leg_geom" type="capsule" fromto="0 0 0 0 0 -0.5" size="0.04"/>
      </body>
    </body>
  </worldbody>
  <actuator><motor joint="hinge" ctrlrange="-1 1" ctrllimited="true"/></actuator>
</mujoco>
