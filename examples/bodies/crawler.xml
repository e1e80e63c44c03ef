<!-- A planar crawler: a torso capsule with a front and a back leg of two segments each. The
     example body of the README's "Bring your own body": crawler.toml declares its design. -->
<mujoco model="crawler">
  <compiler angle="degree" inertiafromgeom="true"/>
  <option timestep="0.005"/>
  <default>
    <joint armature="0.05" damping="0.5" limited="true"/>
    <geom conaffinity="0" condim="3" contype="1" density="500" friction="1 0.1 0.1" rgba="0.5 0.7 0.9 1"/>
    <motor ctrllimited="true" ctrlrange="-1 1"/>
  </default>
  <worldbody>
    <geom name="floor" type="plane" conaffinity="1" size="40 40 40" rgba="0.8 0.9 0.8 1"/>
    <body name="torso" pos="0 0 0">
      <joint name="rootx" type="slide" axis="1 0 0" limited="false" armature="0" damping="0"/>
      <joint name="rootz" type="slide" axis="0 0 1" limited="false" armature="0" damping="0"/>
      <joint name="rooty" type="hinge" axis="0 1 0" limited="false" armature="0" damping="0"/>
      <geom name="torso" type="capsule" fromto="-0.3 0 0 0.3 0 0" size="0.05"/>
      <body name="front_thigh" pos="0.3 0 0">
        <joint name="front_hip" type="hinge" axis="0 1 0" range="-60 60"/>
        <geom name="front_thigh" type="capsule" fromto="0 0 0 0 0 -0.2" size="0.04"/>
        <body name="front_shin" pos="0 0 -0.2">
          <joint name="front_knee" type="hinge" axis="0 1 0" range="-90 0"/>
          <geom name="front_shin" type="capsule" fromto="0 0 0 0 0 -0.2" size="0.03"/>
        </body>
      </body>
      <body name="back_thigh" pos="-0.3 0 0">
        <joint name="back_hip" type="hinge" axis="0 1 0" range="-60 60"/>
        <geom name="back_thigh" type="capsule" fromto="0 0 0 0 0 -0.2" size="0.04"/>
        <body name="back_shin" pos="0 0 -0.2">
          <joint name="back_knee" type="hinge" axis="0 1 0" range="0 90"/>
          <geom name="back_shin" type="capsule" fromto="0 0 0 0 0 -0.2" size="0.03"/>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor name="front_hip" joint="front_hip" gear="30"/>
    <motor name="front_knee" joint="front_knee" gear="20"/>
    <motor name="back_hip" joint="back_hip" gear="30"/>
    <motor name="back_knee" joint="back_knee" gear="20"/>
  </actuator>
</mujoco>
