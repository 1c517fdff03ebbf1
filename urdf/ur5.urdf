<?xml version="1.0"?>
<!--
  UR5 (CB3) for rehab, written from shared/reference/ur5.md.
  Kinematics: Universal Robots' standard DH table (d1 0.089159, a2 -0.425, a3 -0.39225,
  d4 0.10915, d5 0.09465, d6 0.0823 m; alpha = pi/2, 0, 0, pi/2, -pi/2, 0).
  Frames: link i's frame is DH frame i-1 rotated by q_i; joint i+1 sits at
  Tz(d_i) Tx(a_i) Rx(alpha_i) in it, so this file and the DH model agree exactly
  (tested to 1e-9). base_link = DH frame 0, tool0 (flange) = DH frame 6.
  Dynamics: masses and centres of mass per DH link frame from the reference table (link 3
  centre of mass x = 0.15 m as UR publishes it; the thesis has 0.1199 m); inertias about the
  centre of mass from the thesis appendix C, where I5 = I4 and I6 = 0.0001 kg m^2 are printed
  (a solid cylinder of link 5, 1.219 kg, r 0.038 m, L 0.105 m, gives 0.0016/0.0009: the same
  order). The centres of mass and inertias are placed through Tz(d_i) Tx(a_i) Rx(alpha_i).
  Limits: +-2 pi on every joint; pi rad/s; 150 N m (base, shoulder, elbow), 28 N m (wrists).
  Tooling (separate links so their masses are visible to model and simulation):
  - ft_sensor: a 6-axis F/T sensor, 0.3 kg, 37.5 mm tall; its measuring frame is the
    link frame, at the sensor's top face;
  - orthosis: the handle/outer shell m2 of Kovacs & Stepan (case study m2 = 3 kg), hanging
    on the sensor through the compliant safety relaxer (s2); rigid here, compliant in
    rehab-sim. Solid cylinder r 0.05 m, L 0.2 m. Load the chain with tip "tool0" to leave the
    tooling out of the arm model, "ft_sensor" or "orthosis" to fold it in.
  Visual geometry, for viewers only (no collision geometry, no meshes): primitive cylinders
  sized from UR's published UR5 dimensions (base 149 mm across; the shoulder offset 135.85 mm
  and the elbow offset 119.7 mm along the joint axes place the upper arm's and the forearm's
  tubes; tube lengths |a2| and |a3|; the 63 mm flange). The sensor, the orthosis shell and the
  handle bar (named visuals "orthosis_shell" and "handle") are sized as their inertials; the
  handle crosses the orthosis frame, the TCP the patient holds. scripts/gen_urdf.py writes it.
-->
<robot name="ur5">
  <material name="ur_blue"><color rgba="0.35 0.55 0.75 1"/></material>
  <material name="ur_grey"><color rgba="0.7 0.7 0.7 1"/></material>
  <material name="sensor_black"><color rgba="0.15 0.15 0.15 1"/></material>
  <material name="orthosis_white"><color rgba="0.95 0.95 0.92 0.6"/></material>
  <material name="handle_orange"><color rgba="0.95 0.55 0.1 1"/></material>
  <link name="base_link">
    <visual>
      <origin xyz="0 0 0.025" rpy="0 0 0"/>
      <geometry><cylinder radius="0.0745" length="0.05"/></geometry>
      <material name="ur_grey"/>
    </visual>
    <inertial>
      <origin xyz="0 0 0.03" rpy="0 0 0"/>
      <mass value="4"/>
      <inertia ixx="0.006825" ixy="0" ixz="0" iyy="0.006825" iyz="0" izz="0.01125"/>
    </inertial>
  </link>
  <link name="shoulder_link">
    <visual>
      <origin xyz="0 0 0.06" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.06"/></geometry>
      <material name="ur_blue"/>
    </visual>
    <visual>
      <origin xyz="0 -0.068 0.089159" rpy="1.5707963267949 0 0"/>
      <geometry><cylinder radius="0.06" length="0.14"/></geometry>
      <material name="ur_grey"/>
    </visual>
    <inertial>
      <origin xyz="0 -0.00193 0.063549" rpy="1.5707963267949 0 0"/>
      <mass value="3.7"/>
      <inertia ixx="0.0067" ixy="0" ixz="0" iyy="0.0064" iyz="0" izz="0.0067"/>
    </inertial>
  </link>
  <joint name="shoulder_pan_joint" type="revolute">
    <parent link="base_link"/>
    <child link="shoulder_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.28318530717959" upper="6.28318530717959" effort="150" velocity="3.14159265358979"/>
  </joint>
  <link name="upper_arm_link">
    <visual>
      <origin xyz="-0.2125 0 0.13585" rpy="0 1.5707963267949 0"/>
      <geometry><cylinder radius="0.045" length="0.425"/></geometry>
      <material name="ur_blue"/>
    </visual>
    <visual>
      <origin xyz="-0.425 0 0.075" rpy="0 0 0"/>
      <geometry><cylinder radius="0.05" length="0.14"/></geometry>
      <material name="ur_grey"/>
    </visual>
    <inertial>
      <origin xyz="-0.2125 0 0.11336" rpy="0 0 0"/>
      <mass value="8.393"/>
      <inertia ixx="0.0149" ixy="0" ixz="0" iyy="0.3564" iyz="0" izz="0.3553"/>
    </inertial>
  </link>
  <joint name="shoulder_lift_joint" type="revolute">
    <parent link="shoulder_link"/>
    <child link="upper_arm_link"/>
    <origin xyz="0 0 0.089159" rpy="1.5707963267949 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.28318530717959" upper="6.28318530717959" effort="150" velocity="3.14159265358979"/>
  </joint>
  <link name="forearm_link">
    <visual>
      <origin xyz="-0.196125 0 0.01615" rpy="0 1.5707963267949 0"/>
      <geometry><cylinder radius="0.038" length="0.39225"/></geometry>
      <material name="ur_blue"/>
    </visual>
    <inertial>
      <origin xyz="-0.24225 0 0.0265" rpy="0 0 0"/>
      <mass value="2.275"/>
      <inertia ixx="0.0025" ixy="0" ixz="0.0034" iyy="0.0551" iyz="0" izz="0.0546"/>
    </inertial>
  </link>
  <joint name="elbow_joint" type="revolute">
    <parent link="upper_arm_link"/>
    <child link="forearm_link"/>
    <origin xyz="-0.425 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.28318530717959" upper="6.28318530717959" effort="150" velocity="3.14159265358979"/>
  </joint>
  <link name="wrist_1_link">
    <visual>
      <origin xyz="0 0 0.06" rpy="0 0 0"/>
      <geometry><cylinder radius="0.038" length="0.11"/></geometry>
      <material name="ur_grey"/>
    </visual>
    <inertial>
      <origin xyz="0 -0.01634 0.10735" rpy="1.5707963267949 0 0"/>
      <mass value="1.219"/>
      <inertia ixx="0.0012" ixy="0" ixz="0" iyy="0.0012" iyz="0" izz="0.0009"/>
    </inertial>
  </link>
  <joint name="wrist_1_joint" type="revolute">
    <parent link="forearm_link"/>
    <child link="wrist_1_link"/>
    <origin xyz="-0.39225 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.28318530717959" upper="6.28318530717959" effort="28" velocity="3.14159265358979"/>
  </joint>
  <link name="wrist_2_link">
    <visual>
      <origin xyz="0 0 0.045" rpy="0 0 0"/>
      <geometry><cylinder radius="0.038" length="0.1"/></geometry>
      <material name="ur_grey"/>
    </visual>
    <inertial>
      <origin xyz="0 0.01634 0.09285" rpy="-1.5707963267949 0 0"/>
      <mass value="1.219"/>
      <inertia ixx="0.0012" ixy="0" ixz="0" iyy="0.0012" iyz="0" izz="0.0009"/>
    </inertial>
  </link>
  <joint name="wrist_2_joint" type="revolute">
    <parent link="wrist_1_link"/>
    <child link="wrist_2_link"/>
    <origin xyz="0 0 0.10915" rpy="1.5707963267949 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.28318530717959" upper="6.28318530717959" effort="28" velocity="3.14159265358979"/>
  </joint>
  <link name="wrist_3_link">
    <visual>
      <origin xyz="0 0 0.035" rpy="0 0 0"/>
      <geometry><cylinder radius="0.038" length="0.07"/></geometry>
      <material name="ur_grey"/>
    </visual>
    <visual>
      <origin xyz="0 0 0.0763" rpy="0 0 0"/>
      <geometry><cylinder radius="0.0315" length="0.012"/></geometry>
      <material name="ur_blue"/>
    </visual>
    <inertial>
      <origin xyz="0 0 0.081141" rpy="0 0 0"/>
      <mass value="0.1879"/>
      <inertia ixx="0.0001" ixy="0" ixz="0" iyy="0.0001" iyz="0" izz="0.0001"/>
    </inertial>
  </link>
  <joint name="wrist_3_joint" type="revolute">
    <parent link="wrist_2_link"/>
    <child link="wrist_3_link"/>
    <origin xyz="0 0 0.09465" rpy="-1.5707963267949 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.28318530717959" upper="6.28318530717959" effort="28" velocity="3.14159265358979"/>
  </joint>
  <link name="tool0"/>
  <joint name="flange" type="fixed">
    <parent link="wrist_3_link"/>
    <child link="tool0"/>
    <origin xyz="0 0 0.0823" rpy="0 0 0"/>
  </joint>
  <link name="ft_sensor">
    <visual>
      <origin xyz="0 0 -0.01875" rpy="0 0 0"/>
      <geometry><cylinder radius="0.04" length="0.0375"/></geometry>
      <material name="sensor_black"/>
    </visual>
    <inertial>
      <origin xyz="0 0 -0.01875" rpy="0 0 0"/>
      <mass value="0.3"/>
      <inertia ixx="7.3125e-05" ixy="0" ixz="0" iyy="7.3125e-05" iyz="0" izz="7.59375e-05"/>
    </inertial>
  </link>
  <joint name="ft_sensor_mount" type="fixed">
    <parent link="tool0"/>
    <child link="ft_sensor"/>
    <origin xyz="0 0 0.0375" rpy="0 0 0"/>
  </joint>
  <link name="orthosis">
    <visual name="orthosis_shell">
      <origin xyz="0 0 0.1" rpy="0 0 0"/>
      <geometry><cylinder radius="0.05" length="0.2"/></geometry>
      <material name="orthosis_white"/>
    </visual>
    <visual name="handle">
      <origin xyz="0 0 0.015" rpy="1.5707963267949 0 0"/>
      <geometry><cylinder radius="0.015" length="0.14"/></geometry>
      <material name="handle_orange"/>
    </visual>
    <inertial>
      <origin xyz="0 0 0.1" rpy="0 0 0"/>
      <mass value="3"/>
      <inertia ixx="0.011875" ixy="0" ixz="0" iyy="0.011875" iyz="0" izz="0.00375"/>
    </inertial>
  </link>
  <joint name="safety_relaxer" type="fixed">
    <parent link="ft_sensor"/>
    <child link="orthosis"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>
</robot>
