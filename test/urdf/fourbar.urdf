<?xml version="1.0"?>
<!-- Planar four-bar linkage (crank-rocker), a second mechanism for the tests: a tree
     base -> crank -> coupler and base -> rocker, closed by one 3-D point closure
     (rank 2 in the plane: mobility 3 - 2 = 1). SI units. Ground pivots 0.12 m apart,
     crank 0.05 m, coupler 0.13 m, rocker 0.10 m. The TCP is the coupler's midpoint. -->
<robot name="fourbar">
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
  <loop_closure name="coupler_rocker" type="3d">
    <link1 link="coupler" xyz="0.13 0 0"/>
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
    <joint name="rocker_joint" position="1.40"/>
  </home>
</robot>
