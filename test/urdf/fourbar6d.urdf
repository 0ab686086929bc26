<?xml version="1.0"?>
<!-- The planar four-bar of fourbar.urdf closed the other way: the coupler-rocker pivot is a
     joint of the tree (coupler_tip, a link of 1 mg at the coupler's end) and the loop is
     closed by one 6-D closure that welds coupler_tip to the rocker's end (rank 3 in the
     plane: mobility 4 - 3 = 1). The same links, masses and home: both files describe one
     mechanism, so they must move alike. SI units. -->
<robot name="fourbar6d">
  <link name="base"/>
  <link name="crank">
    <inertial><origin xyz="0.025 0 0"/><mass value="0.05"/>
      <inertia ixx="1e-6" ixy="0" ixz="0" iyy="1.1e-5" iyz="0" izz="1.1e-5"/></inertial>
  </link>
  <link name="coupler">
    <inertial><origin xyz="0.065 0 0"/><mass value="0.08"/>
      <inertia ixx="1e-6" ixy="0" ixz="0" iyy="1.2e-4" iyz="0" izz="1.2e-4"/></inertial>
  </link>
  <link name="rocker">
    <inertial><origin xyz="0.05 0 0"/><mass value="0.06"/>
      <inertia ixx="1e-6" ixy="0" ixz="0" iyy="5e-5" iyz="0" izz="5e-5"/></inertial>
  </link>
  <link name="coupler_point"/>
  <link name="coupler_tip">
    <!-- almost massless: a joint without inertia would make the mass matrix singular -->
    <inertial><mass value="1e-6"/>
      <inertia ixx="1e-12" ixy="0" ixz="0" iyy="1e-12" iyz="0" izz="1e-12"/></inertial>
  </link>
  <joint name="crank_joint" type="revolute">
    <parent link="base"/><child link="crank"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-10" upper="10" effort="1.0" velocity="50"/>
    <dynamics damping="0.001"/>
  </joint>
  <joint name="coupler_joint" type="revolute">
    <parent link="crank"/><child link="coupler"/>
    <origin xyz="0.05 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-10" upper="10" effort="0" velocity="50"/>
  </joint>
  <joint name="rocker_joint" type="revolute">
    <parent link="base"/><child link="rocker"/>
    <origin xyz="0.12 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-10" upper="10" effort="0" velocity="50"/>
  </joint>
  <joint name="coupler_point_mount" type="fixed">
    <parent link="coupler"/><child link="coupler_point"/>
    <origin xyz="0.065 0 0" rpy="0 0 0"/>
  </joint>
  <joint name="tip_joint" type="revolute">
    <parent link="coupler"/><child link="coupler_tip"/>
    <origin xyz="0.13 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-10" upper="10" effort="0" velocity="50"/>
  </joint>
  <loop_closure name="coupler_rocker" type="6d">
    <link1 link="coupler_tip"/>
    <link2 link="rocker" xyz="0.10 0 0"/>
  </loop_closure>
  <transmission name="crank_transmission">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="crank_joint"/>
    <actuator name="crank_motor"><mechanicalReduction>5</mechanicalReduction>
      <rotorInertia>1e-6</rotorInertia></actuator>
  </transmission>
  <tool_center_point link="coupler_point" length_scale="0.05"/>
  <home>
    <joint name="crank_joint" position="1.2"/>
    <joint name="coupler_joint" position="-0.79"/>
    <joint name="tip_joint" position="0.99"/>
    <joint name="rocker_joint" position="1.40"/>
  </home>
</robot>
