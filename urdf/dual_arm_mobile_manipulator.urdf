<?xml version="1.0"?>
<!--
  Dual-arm differential-drive mobile manipulator of Cheng & Tsai (HSMNN paper), Case A.

  Frames: x forward, y left, z up. base_link's origin is the midpoint P0 of the wheel
  axle, at axle height (r = 0.15 m above the ground). mmctrl puts its planar root joint
  at the ground projection of P0.

  Every number, with its source (see docs/robots.md and docs/model.md section 1.1):
    lit  = standard in the cited literature (Yamamoto-Yun-style defaults), not confirmed
           as the paper's reference [3];  ours = our choice, not in any source.
    half-track b = 0.75 m ............................ lit
    wheel radius r = 0.15 m .......................... lit
    C (platform mass centre) d = 0.3 m ahead of P0 ... lit
    platform mass m_c = 30 kg, yaw inertia about C I_c = 15.625 kg m^2 .... lit
    platform roll/pitch inertia 5.85 / 10.225 kg m^2: a 2.0 x 1.5 x 0.3 m box of 30 kg
        (consistent with I_c = 30 (2.0^2 + 1.5^2) / 12) .................. ours
    platform mass centre height 0.15 m above the axle ...................... ours
    wheel mass m_w = 1 kg, spin inertia I_w = 0.005, diametral I_m = 0.0025 kg m^2 .. lit
    wheel visual width 0.06 m ........................................... ours
    caster: visual only, massless (the paper ignores it) ................ ours
    arms: identical 2R, l1 = l2 = 0.5 m, m1 = m2 = 5 kg, mass centre mid-link,
        inertia m l^2/12 = 0.1041667 about the two axes normal to the link,
        m rho^2/2 = 0.00625 about the link axis (rod radius rho = 0.05) . ours
    arm mounts relative to P0 (ground): right (0.3, -0.5, 0.5), left (0.3, +0.5, 0.5) m,
        i.e. (0.3, -/+0.5, 0.35) relative to base_link .................. ours
    arm joint axes +y (parallel to the axle; arms move in vertical planes, gravity acts),
        joint zero = link along +x, joint 2 relative to link 1; a positive angle turns
        the link from +x towards -z ..................................... ours
    joint limits +-3.1416 rad, effort 500 N m, velocity 10 rad/s (not used by the
        controllers; URDF requires them) ................................ ours
-->
<robot name="dual_arm_mobile_manipulator">
  <material name="chassis"><color rgba="0.25 0.35 0.55 1"/></material>
  <material name="tyre"><color rgba="0.1 0.1 0.1 1"/></material>
  <material name="right_arm"><color rgba="0.95 0.45 0.1 1"/></material>
  <material name="left_arm"><color rgba="0.1 0.7 0.6 1"/></material>
  <material name="caster"><color rgba="0.6 0.6 0.6 1"/></material>

  <link name="base_link">
    <inertial>
      <origin xyz="0.3 0 0.15" rpy="0 0 0"/>
      <mass value="30.0"/>
      <inertia ixx="5.85" ixy="0" ixz="0" iyy="10.225" iyz="0" izz="15.625"/>
    </inertial>
    <visual>
      <origin xyz="0.3 0 0.15" rpy="0 0 0"/>
      <geometry><box size="2.0 1.38 0.3"/></geometry>
      <material name="chassis"/>
    </visual>
    <visual>
      <origin xyz="1.1 0 -0.1" rpy="0 0 0"/>
      <geometry><sphere radius="0.05"/></geometry>
      <material name="caster"/>
    </visual>
    <collision>
      <origin xyz="0.3 0 0.15" rpy="0 0 0"/>
      <geometry><box size="2.0 1.38 0.3"/></geometry>
    </collision>
  </link>

  <joint name="wheel_right_joint" type="continuous">
    <parent link="base_link"/>
    <child link="wheel_right_link"/>
    <origin xyz="0 -0.75 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
  </joint>
  <link name="wheel_right_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="1.0"/>
      <inertia ixx="0.0025" ixy="0" ixz="0" iyy="0.005" iyz="0" izz="0.0025"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.15" length="0.06"/></geometry>
      <material name="tyre"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.15" length="0.06"/></geometry>
    </collision>
  </link>

  <joint name="wheel_left_joint" type="continuous">
    <parent link="base_link"/>
    <child link="wheel_left_link"/>
    <origin xyz="0 0.75 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
  </joint>
  <link name="wheel_left_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="1.0"/>
      <inertia ixx="0.0025" ixy="0" ixz="0" iyy="0.005" iyz="0" izz="0.0025"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.15" length="0.06"/></geometry>
      <material name="tyre"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.15" length="0.06"/></geometry>
    </collision>
  </link>

  <!-- right arm: mount at (0.3, -0.5, 0.5) m from P0 on the ground -->
  <joint name="right_arm_joint1" type="revolute">
    <parent link="base_link"/>
    <child link="right_arm_link1"/>
    <origin xyz="0.3 -0.5 0.35" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-3.1416" upper="3.1416" effort="500" velocity="10"/>
  </joint>
  <link name="right_arm_link1">
    <inertial>
      <origin xyz="0.25 0 0" rpy="0 0 0"/>
      <mass value="5.0"/>
      <inertia ixx="0.00625" ixy="0" ixz="0" iyy="0.1041667" iyz="0" izz="0.1041667"/>
    </inertial>
    <visual>
      <origin xyz="0.25 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.05" length="0.5"/></geometry>
      <material name="right_arm"/>
    </visual>
    <collision>
      <origin xyz="0.25 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.05" length="0.5"/></geometry>
    </collision>
  </link>
  <joint name="right_arm_joint2" type="revolute">
    <parent link="right_arm_link1"/>
    <child link="right_arm_link2"/>
    <origin xyz="0.5 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-3.1416" upper="3.1416" effort="500" velocity="10"/>
  </joint>
  <link name="right_arm_link2">
    <inertial>
      <origin xyz="0.25 0 0" rpy="0 0 0"/>
      <mass value="5.0"/>
      <inertia ixx="0.00625" ixy="0" ixz="0" iyy="0.1041667" iyz="0" izz="0.1041667"/>
    </inertial>
    <visual>
      <origin xyz="0.25 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.04" length="0.5"/></geometry>
      <material name="right_arm"/>
    </visual>
    <collision>
      <origin xyz="0.25 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.04" length="0.5"/></geometry>
    </collision>
  </link>
  <joint name="right_arm_tool_joint" type="fixed">
    <parent link="right_arm_link2"/>
    <child link="right_arm_tool"/>
    <origin xyz="0.5 0 0" rpy="0 0 0"/>
  </joint>
  <link name="right_arm_tool"/>

  <!-- left arm: mount at (0.3, +0.5, 0.5) m from P0 on the ground -->
  <joint name="left_arm_joint1" type="revolute">
    <parent link="base_link"/>
    <child link="left_arm_link1"/>
    <origin xyz="0.3 0.5 0.35" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-3.1416" upper="3.1416" effort="500" velocity="10"/>
  </joint>
  <link name="left_arm_link1">
    <inertial>
      <origin xyz="0.25 0 0" rpy="0 0 0"/>
      <mass value="5.0"/>
      <inertia ixx="0.00625" ixy="0" ixz="0" iyy="0.1041667" iyz="0" izz="0.1041667"/>
    </inertial>
    <visual>
      <origin xyz="0.25 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.05" length="0.5"/></geometry>
      <material name="left_arm"/>
    </visual>
    <collision>
      <origin xyz="0.25 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.05" length="0.5"/></geometry>
    </collision>
  </link>
  <joint name="left_arm_joint2" type="revolute">
    <parent link="left_arm_link1"/>
    <child link="left_arm_link2"/>
    <origin xyz="0.5 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-3.1416" upper="3.1416" effort="500" velocity="10"/>
  </joint>
  <link name="left_arm_link2">
    <inertial>
      <origin xyz="0.25 0 0" rpy="0 0 0"/>
      <mass value="5.0"/>
      <inertia ixx="0.00625" ixy="0" ixz="0" iyy="0.1041667" iyz="0" izz="0.1041667"/>
    </inertial>
    <visual>
      <origin xyz="0.25 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.04" length="0.5"/></geometry>
      <material name="left_arm"/>
    </visual>
    <collision>
      <origin xyz="0.25 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.04" length="0.5"/></geometry>
    </collision>
  </link>
  <joint name="left_arm_tool_joint" type="fixed">
    <parent link="left_arm_link2"/>
    <child link="left_arm_tool"/>
    <origin xyz="0.5 0 0" rpy="0 0 0"/>
  </joint>
  <link name="left_arm_tool"/>
</robot>
