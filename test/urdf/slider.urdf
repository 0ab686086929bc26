<?xml version="1.0"?>
<!-- One prismatic joint (no closure) for the sampled-data wall's passivity bound (Colgate and
     Schenkel 1997): a 1 kg carriage sliding along the world x axis (horizontal: no gravity
     force along the joint) with viscous damping b = 5 N s/m, an effort limit of 50 N (never
     reached by the tests' forces). The TCP frame is turned so that its z axis is world +x:
     a wall at the TCP's home pose has its outward normal along the joint, its free side
     toward +x. The joint's own translation, the TCP's x and the penetration are one
     coordinate: d = -(x - x_wall). -->
<robot name="slider">
  <link name="world"/>
  <link name="carriage">
    <inertial><origin xyz="0 0 0"/><mass value="1.0"/>
      <inertia ixx="1e-3" ixy="0" ixz="0" iyy="1e-3" iyz="0" izz="1e-3"/></inertial>
  </link>
  <link name="tip"/>
  <joint name="slide" type="prismatic">
    <parent link="world"/><child link="carriage"/>
    <origin xyz="0 0 0"/><axis xyz="1 0 0"/>
    <limit lower="-0.1" upper="0.1" effort="50" velocity="10"/>
    <dynamics damping="5.0"/>
  </joint>
  <joint name="tip_mount" type="fixed">
    <parent link="carriage"/><child link="tip"/><origin xyz="0 0 0" rpy="0 1.5707963267948966 0"/>
  </joint>
  <transmission name="slide_transmission">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="slide"/>
    <actuator name="slide_motor"><mechanicalReduction>1</mechanicalReduction></actuator>
  </transmission>
  <tool_center_point link="tip"/>
</robot>
