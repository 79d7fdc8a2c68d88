<?xml version="1.0"?>
<!--
  Differential-drive base of Case B (Fierro & Lewis 1998, as used by Cheng & Tsai).

  Frames: x forward, y left, z up. base_link's origin is the axle midpoint P0 at axle
  height r above the ground.

  Numbers and sources (docs/robots.md, docs/model.md section 1.2):
    m = 10 kg, I = 5 kg m^2 (yaw, about P0), b = 0.5 m, r = 0.05 m ........ paper (citing [14])
    d = 0 (mass centre on the axle) ...................................... ours
    roll/pitch inertia 2.6 kg m^2 each (valid: 2.6 + 2.6 >= 5) ........... ours
    wheels massless: the paper's model has no wheel inertia, so the wheel links carry
      no <inertial> and Mbar is exactly diag(m, I) ....................... ours (matches paper)
    visual sizes (0.8 x 0.8 x 0.2 m chassis, 0.03 m wide wheels) ......... ours
-->
<robot name="differential_drive_base">
  <material name="chassis"><color rgba="0.3 0.3 0.75 1"/></material>
  <material name="tyre"><color rgba="0.1 0.1 0.1 1"/></material>

  <link name="base_link">
    <inertial>
      <origin xyz="0 0 0.1" rpy="0 0 0"/>
      <mass value="10.0"/>
      <inertia ixx="2.6" ixy="0" ixz="0" iyy="2.6" iyz="0" izz="5.0"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.1" rpy="0 0 0"/>
      <geometry><box size="0.8 0.8 0.2"/></geometry>
      <material name="chassis"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.1" rpy="0 0 0"/>
      <geometry><box size="0.8 0.8 0.2"/></geometry>
    </collision>
  </link>

  <joint name="wheel_right_joint" type="continuous">
    <parent link="base_link"/>
    <child link="wheel_right_link"/>
    <origin xyz="0 -0.5 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
  </joint>
  <link name="wheel_right_link">
    <visual>
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.05" length="0.03"/></geometry>
      <material name="tyre"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.05" length="0.03"/></geometry>
    </collision>
  </link>

  <joint name="wheel_left_joint" type="continuous">
    <parent link="base_link"/>
    <child link="wheel_left_link"/>
    <origin xyz="0 0.5 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
  </joint>
  <link name="wheel_left_link">
    <visual>
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.05" length="0.03"/></geometry>
      <material name="tyre"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.05" length="0.03"/></geometry>
    </collision>
  </link>
</robot>
