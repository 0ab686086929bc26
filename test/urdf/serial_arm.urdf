<?xml version="1.0"?>
<!-- A serial arm without closures, for the tests: two links (0.12 m and 0.10 m) in the
     vertical x-z plane, shoulder 0.15 m above the world origin, both joints about the world
     y axis, driven through TAU's 80:1 transmissions. At q = 0 the arm hangs straight down;
     home is shoulder 0.4 rad, elbow -0.9 rad. SI units. -->
<robot name="serial_arm">
  <link name="world"/>
  <link name="upper_arm">
    <inertial><origin xyz="0.06 0 0"/><mass value="0.10"/>
      <inertia ixx="1e-6" ixy="0" ixz="0" iyy="1.2e-4" iyz="0" izz="1.2e-4"/></inertial>
  </link>
  <link name="forearm">
    <inertial><origin xyz="0.05 0 0"/><mass value="0.07"/>
      <inertia ixx="1e-6" ixy="0" ixz="0" iyy="6e-5" iyz="0" izz="6e-5"/></inertial>
  </link>
  <link name="tool"/>
  <joint name="shoulder" type="revolute">
    <parent link="world"/><child link="upper_arm"/>
    <origin xyz="0 0 0.15" rpy="0 1.5707963267948966 0"/><axis xyz="0 1 0"/>
    <limit lower="-2.5" upper="2.5" effort="2.0" velocity="5"/>
    <dynamics damping="0.001"/>
  </joint>
  <joint name="elbow" type="revolute">
    <parent link="upper_arm"/><child link="forearm"/>
    <origin xyz="0.12 0 0" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-2.5" upper="2.5" effort="2.0" velocity="5"/>
    <dynamics damping="0.001"/>
  </joint>
  <joint name="tool_mount" type="fixed">
    <parent link="forearm"/><child link="tool"/><origin xyz="0.10 0 0"/>
  </joint>
  <transmission name="shoulder_transmission">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="shoulder"/>
    <actuator name="shoulder_motor"><mechanicalReduction>80</mechanicalReduction>
      <rotorInertia>1.42e-05</rotorInertia></actuator>
  </transmission>
  <transmission name="elbow_transmission">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="elbow"/>
    <actuator name="elbow_motor"><mechanicalReduction>80</mechanicalReduction>
      <rotorInertia>1.42e-05</rotorInertia></actuator>
  </transmission>
  <tool_center_point link="tool" length_scale="0.1"/>
  <home>
    <joint name="shoulder" position="0.4"/>
    <joint name="elbow" position="-0.9"/>
  </home>
</robot>
