<?xml version="1.0"?>
<!--
  A pedestrian as an upright cylinder, radius 0.3 m (the crowd model's agent radius), height 1.7 m.
  The link frame is the cylinder centre: place it at z = 0.85 to stand on the floor.
  Mass 0 on purpose: PyBullet then moves the body kinematically under resetBaseVelocity
  (no gravity, pushes the robot with ~2 mm penetration). turtlebot_sim.bodies.add_pedestrian builds
  the same body with createMultiBody, which is faster than parsing this file.
-->
<robot name="pedestrian">
  <material name="orange"><color rgba="0.95 0.45 0.1 1.0"/></material>
  <link name="body">
    <visual>
      <geometry><cylinder radius="0.3" length="1.7"/></geometry>
      <material name="orange"/>
    </visual>
    <collision>
      <geometry><cylinder radius="0.3" length="1.7"/></geometry>
    </collision>
    <inertial>
      <mass value="0"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>
    </inertial>
  </link>
</robot>
