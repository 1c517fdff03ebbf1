<?xml version="1.0"?>
<!--
  The 2-link planar arm of Blokkum appendix B (table 9.2): l1 = l2 = 0.5 m, m1 = m2 = 8 kg,
  inertia about the centre of mass 10 kg m^2. The table gives one number per link; it is used
  for all three principal moments (only Izz matters for motion in the xy plane). The centres
  of mass are not given: we put them at mid-link (0.25 m). Joint axes are z; the arm moves in
  the xy plane; point gravity along -y for the vertical-plane case. Limits are not in the
  thesis: +-pi, 200 N m, 2 rad/s are ours.
-->
<robot name="planar2">
  <link name="base_link"/>
  <link name="link1">
    <inertial>
      <origin xyz="0.25 0 0" rpy="0 0 0"/>
      <mass value="8"/>
      <inertia ixx="10" ixy="0" ixz="0" iyy="10" iyz="0" izz="10"/>
    </inertial>
  </link>
  <joint name="joint1" type="revolute">
    <parent link="base_link"/>
    <child link="link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.14159265358979" upper="3.14159265358979" effort="200" velocity="2"/>
  </joint>
  <link name="link2">
    <inertial>
      <origin xyz="0.25 0 0" rpy="0 0 0"/>
      <mass value="8"/>
      <inertia ixx="10" ixy="0" ixz="0" iyy="10" iyz="0" izz="10"/>
    </inertial>
  </link>
  <joint name="joint2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0.5 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.14159265358979" upper="3.14159265358979" effort="200" velocity="2"/>
  </joint>
  <link name="tip"/>
  <joint name="tip_joint" type="fixed">
    <parent link="link2"/>
    <child link="tip"/>
    <origin xyz="0.5 0 0" rpy="0 0 0"/>
  </joint>
</robot>
