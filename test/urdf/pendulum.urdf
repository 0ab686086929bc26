<?xml version="1.0"?>
<!-- A single pendulum (no closure): its linearisation is known by hand.
     Pivot on the world y axis, hanging down at q = 0; COM 0.2 m below the pivot, mass 0.5 kg,
     inertia about the COM 0.004 kg m^2, damping 0.01 N m s/rad, rotor 2e-6 kg m^2 x 10^2. -->
<robot name="pendulum">
  <link name="world"/>
  <link name="bob">
    <inertial><origin xyz="0 0 -0.2"/><mass value="0.5"/>
      <inertia ixx="0.004" ixy="0" ixz="0" iyy="0.004" iyz="0" izz="0.001"/></inertial>
  </link>
  <link name="tip"/>
  <joint name="swing" type="revolute">
    <parent link="world"/><child link="bob"/>
    <origin xyz="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-3" upper="3" effort="5" velocity="20"/>
    <dynamics damping="0.01"/>
  </joint>
  <joint name="tip_mount" type="fixed">
    <parent link="bob"/><child link="tip"/><origin xyz="0 0 -0.3"/>
  </joint>
  <transmission name="swing_transmission">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="swing"/>
    <actuator name="swing_motor"><mechanicalReduction>10</mechanicalReduction>
      <rotorInertia>2e-6</rotorInertia></actuator>
  </transmission>
  <tool_center_point link="tip"/>
</robot>
