<?xml version="1.0"?>
<!-- A planar five-bar in the vertical x-z plane, a third mechanism for the tests (neither
     TAU nor the four-bar): two motors on a base 0.2 m above the world origin, 0.08 m apart,
     each driving a 0.10 m proximal link; two 0.12 m distal links meet at the handle (the
     TCP), 0.1 m below the base at home. Tree: base -> left proximal -> left distal -> TCP and
     base -> right proximal -> right distal, closed by one 3-D point closure (rank 2 in the
     plane: mobility 4 - 2 = 2). Every joint turns about the world y axis; at q = 0 a link
     hangs straight down. <home> lists the motors only (0.55 and -0.55 rad: the proximal
     links spread outward); the closure solve finds the elbows. SI units; the transmissions
     are TAU's (80:1, 1.42e-5 kg m^2 rotors). -->
<robot name="fivebar">
  <link name="world"/>
  <link name="left_proximal">
    <inertial><origin xyz="0.05 0 0"/><mass value="0.08"/>
      <inertia ixx="1e-6" ixy="0" ixz="0" iyy="7e-5" iyz="0" izz="7e-5"/></inertial>
  </link>
  <link name="left_distal">
    <inertial><origin xyz="0.06 0 0"/><mass value="0.06"/>
      <inertia ixx="1e-6" ixy="0" ixz="0" iyy="7.2e-5" iyz="0" izz="7.2e-5"/></inertial>
  </link>
  <link name="right_proximal">
    <inertial><origin xyz="0.05 0 0"/><mass value="0.08"/>
      <inertia ixx="1e-6" ixy="0" ixz="0" iyy="7e-5" iyz="0" izz="7e-5"/></inertial>
  </link>
  <link name="right_distal">
    <inertial><origin xyz="0.06 0 0"/><mass value="0.06"/>
      <inertia ixx="1e-6" ixy="0" ixz="0" iyy="7.2e-5" iyz="0" izz="7.2e-5"/></inertial>
  </link>
  <link name="handle">
    <inertial><origin xyz="0 0 0"/><mass value="0.05"/>
      <inertia ixx="5e-6" ixy="0" ixz="0" iyy="5e-6" iyz="0" izz="5e-6"/></inertial>
  </link>
  <joint name="left_motor" type="revolute">
    <parent link="world"/><child link="left_proximal"/>
    <origin xyz="-0.04 0 0.2" rpy="0 1.5707963267948966 0"/><axis xyz="0 1 0"/>
    <limit lower="-1.5" upper="1.5" effort="2.0" velocity="5"/>
    <dynamics damping="0.001"/>
  </joint>
  <joint name="left_elbow" type="revolute">
    <parent link="left_proximal"/><child link="left_distal"/>
    <origin xyz="0.10 0 0" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-3.1" upper="3.1" effort="0" velocity="20"/>
  </joint>
  <joint name="handle_mount" type="fixed">
    <parent link="left_distal"/><child link="handle"/>
    <origin xyz="0.12 0 0" rpy="0 0 0"/>
  </joint>
  <joint name="right_motor" type="revolute">
    <parent link="world"/><child link="right_proximal"/>
    <origin xyz="0.04 0 0.2" rpy="0 1.5707963267948966 0"/><axis xyz="0 1 0"/>
    <limit lower="-1.5" upper="1.5" effort="2.0" velocity="5"/>
    <dynamics damping="0.001"/>
  </joint>
  <joint name="right_elbow" type="revolute">
    <parent link="right_proximal"/><child link="right_distal"/>
    <origin xyz="0.10 0 0" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-3.1" upper="3.1" effort="0" velocity="20"/>
  </joint>
  <loop_closure name="handle_joint" type="3d">
    <link1 link="right_distal" xyz="0.12 0 0"/>
    <link2 link="handle" xyz="0 0 0"/>
  </loop_closure>
  <transmission name="left_transmission">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="left_motor"/>
    <actuator name="left_motor_actuator"><mechanicalReduction>80</mechanicalReduction>
      <rotorInertia>1.42e-05</rotorInertia></actuator>
  </transmission>
  <transmission name="right_transmission">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="right_motor"/>
    <actuator name="right_motor_actuator"><mechanicalReduction>80</mechanicalReduction>
      <rotorInertia>1.42e-05</rotorInertia></actuator>
  </transmission>
  <tool_center_point link="handle" length_scale="0.1"/>
  <home>
    <joint name="left_motor" position="0.55"/>
    <joint name="right_motor" position="-0.55"/>
  </home>
  <workspace half_side="0.01" half_angle="0.05"/>
</robot>
