<mujoco><worldbody></mujoco>
