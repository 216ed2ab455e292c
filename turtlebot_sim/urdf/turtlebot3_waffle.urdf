<?xml version="1.0"?>
<!--
  TurtleBot3 Waffle for st2orl, written from primitive shapes only (no ROBOTIS meshes or files).
  Dimensions, masses and inertias are the published ROBOTIS figures; the shapes are ours.
  Load in PyBullet with flags=p.URDF_USE_IMPLICIT_CYLINDER | p.URDF_USE_INERTIA_FROM_FILE:
  the default convex-hull wheels drive 2.7% fast, and by default the inertias are recomputed from the boxes.
  Frames: base_footprint on the floor, base_link 0.010 m above it at the wheel-axle midpoint, x forward, y left.
-->
<robot name="turtlebot3_waffle">

  <material name="dark_grey"><color rgba="0.25 0.25 0.27 1.0"/></material>
  <material name="black"><color rgba="0.05 0.05 0.05 1.0"/></material>
  <material name="light_grey"><color rgba="0.7 0.7 0.7 1.0"/></material>

  <!-- PyBullet gives a link without <inertial> mass 1 kg and unit inertia, and reports the root's
       inertial origin as the base pose; a tiny inertial at the origin keeps the mass right and makes
       getBasePositionAndOrientation return the footprint (floor point under the axle midpoint). -->
  <link name="base_footprint">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.001"/>
      <inertia ixx="1e-7" ixy="0" ixz="0" iyy="1e-7" iyz="0" izz="1e-7"/>
    </inertial>
  </link>

  <joint name="base_joint" type="fixed">
    <parent link="base_footprint"/>
    <child link="base_link"/>
    <origin xyz="0 0 0.010" rpy="0 0 0"/>
  </joint>

  <!-- The reference gives no centre of mass for the chassis; the box centre is assumed. -->
  <link name="base_link">
    <visual>
      <origin xyz="-0.064 0 0.047" rpy="0 0 0"/>
      <geometry><box size="0.266 0.266 0.094"/></geometry>
      <material name="dark_grey"/>
    </visual>
    <collision>
      <origin xyz="-0.064 0 0.047" rpy="0 0 0"/>
      <geometry><box size="0.266 0.266 0.094"/></geometry>
    </collision>
    <inertial>
      <origin xyz="-0.064 0 0.047" rpy="0 0 0"/>
      <mass value="1.3729096"/>
      <inertia ixx="8.7002718e-03" ixy="-4.7576583e-05" ixz="1.1160499e-04"
               iyy="8.6195418e-03" iyz="-3.5422299e-06" izz="1.4612727e-02"/>
    </inertial>
  </link>

  <!-- Wheels sit at y = ±0.1435 (separation 0.287 m), not the ±0.144 of the ROBOTIS joint origins:
       0.287 m is what the robot's own software (and our DiffDriveAdapter) uses to map (v, ω) to wheel
       speeds, so placing the wheels there makes commanded and simulated ω agree. The 1 mm narrower
       track is far below any other modelling error.
       rpy (-π/2, 0, 0) turns the joint z axis into base +y, so a positive wheel speed drives forward. -->
  <joint name="wheel_left_joint" type="continuous">
    <parent link="base_link"/>
    <child link="wheel_left_link"/>
    <origin xyz="0 0.1435 0.023" rpy="-1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
  </joint>

  <link name="wheel_left_link">
    <visual>
      <geometry><cylinder radius="0.033" length="0.018"/></geometry>
      <material name="black"/>
    </visual>
    <collision>
      <geometry><cylinder radius="0.033" length="0.018"/></geometry>
    </collision>
    <inertial>
      <mass value="0.0284989"/>
      <inertia ixx="1.1175580e-05" ixy="0" ixz="0" iyy="1.1192413e-05" iyz="0" izz="2.0712558e-05"/>
    </inertial>
    <!-- Rubber tyre on a hard floor. -->
    <contact><lateral_friction value="1.0"/></contact>
  </link>

  <joint name="wheel_right_joint" type="continuous">
    <parent link="base_link"/>
    <child link="wheel_right_link"/>
    <origin xyz="0 -0.1435 0.023" rpy="-1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
  </joint>

  <link name="wheel_right_link">
    <visual>
      <geometry><cylinder radius="0.033" length="0.018"/></geometry>
      <material name="black"/>
    </visual>
    <collision>
      <geometry><cylinder radius="0.033" length="0.018"/></geometry>
    </collision>
    <inertial>
      <mass value="0.0284989"/>
      <inertia ixx="1.1175580e-05" ixy="0" ixz="0" iyy="1.1192413e-05" iyz="0" izz="2.0712558e-05"/>
    </inertial>
    <contact><lateral_friction value="1.0"/></contact>
  </link>

  <!-- Casters are fixed, frictionless spheres touching the floor: they carry the rear weight but
       exert no horizontal force, so they cannot steer the robot. A free-rolling ball joint would add
       two small, lightly damped links per caster and only reproduce this in the limit.
       Their contact is compliant (30 kN/m, about critically damped; 0.1 mm static sag): on four rigid
       points the solver loads one diagonal (measured 6.5 N vs 1.4 N on the casters), the lighter wheel
       slips more while accelerating, and a 0.26 m/s step command then yaws the robot by 0.016 rad.
       With the springs the load splits evenly and the yaw is below 2e-4 rad. -->
  <joint name="caster_back_left_joint" type="fixed">
    <parent link="base_link"/>
    <child link="caster_back_left_link"/>
    <origin xyz="-0.177 0.064 -0.005" rpy="0 0 0"/>
  </joint>

  <link name="caster_back_left_link">
    <visual>
      <geometry><sphere radius="0.005"/></geometry>
      <material name="light_grey"/>
    </visual>
    <collision>
      <geometry><sphere radius="0.005"/></geometry>
    </collision>
    <inertial>
      <mass value="0.005"/>
      <inertia ixx="5e-08" ixy="0" ixz="0" iyy="5e-08" iyz="0" izz="5e-08"/>
    </inertial>
    <contact>
      <lateral_friction value="0.0"/>
      <rolling_friction value="0.0"/>
      <spinning_friction value="0.0"/>
      <stiffness value="30000"/>
      <damping value="200"/>
    </contact>
  </link>

  <joint name="caster_back_right_joint" type="fixed">
    <parent link="base_link"/>
    <child link="caster_back_right_link"/>
    <origin xyz="-0.177 -0.064 -0.005" rpy="0 0 0"/>
  </joint>

  <link name="caster_back_right_link">
    <visual>
      <geometry><sphere radius="0.005"/></geometry>
      <material name="light_grey"/>
    </visual>
    <collision>
      <geometry><sphere radius="0.005"/></geometry>
    </collision>
    <inertial>
      <mass value="0.005"/>
      <inertia ixx="5e-08" ixy="0" ixz="0" iyy="5e-08" iyz="0" izz="5e-08"/>
    </inertial>
    <contact>
      <lateral_friction value="0.0"/>
      <rolling_friction value="0.0"/>
      <spinning_friction value="0.0"/>
      <stiffness value="30000"/>
      <damping value="200"/>
    </contact>
  </link>

  <!-- LDS LiDAR; the frame is the scan centre, used as the ray origin. -->
  <joint name="scan_joint" type="fixed">
    <parent link="base_link"/>
    <child link="base_scan"/>
    <origin xyz="-0.064 0 0.122" rpy="0 0 0"/>
  </joint>

  <link name="base_scan">
    <visual>
      <geometry><cylinder radius="0.055" length="0.0315"/></geometry>
      <material name="black"/>
    </visual>
    <collision>
      <geometry><cylinder radius="0.055" length="0.0315"/></geometry>
    </collision>
    <!-- Solid cylinder: ixx = iyy = m(3r² + h²)/12, izz = m r²/2. -->
    <inertial>
      <mass value="0.114"/>
      <inertia ixx="9.5639e-05" ixy="0" ixz="0" iyy="9.5639e-05" iyz="0" izz="1.72425e-04"/>
    </inertial>
  </link>

</robot>
