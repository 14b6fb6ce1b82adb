<?xml version="1.0"?>
<!-- 7-link planar arm of the multi-point compliance paper (Table 1), generated for multipoint_ctrl.
     Every link: length 0.2 m, mass 1.57 kg, centre of mass 0.1 m from its joint.
     Table 1 prints the moment of inertia as "10.0 kg m^2"; no 0.2 m, 1.57 kg link can have that
     (at most m (l/2)^2 = 0.0157 kg m^2 about its centre of mass), so we read it as
     10.0 x 10^-3 kg m^2 about the centre of mass, about z (the joint axis). ixx is that of a slender
     link (1e-4) and iyy = izz; they do not enter the planar dynamics.
     Link frames sit at their joint with x along the link; joints turn about z; the fixed frame "tip"
     is the end of link7. Gravity (Drake's -z) is along the joint axes and does no work. -->
<robot name="planar_7link">
  <link name="base_link">
    <inertial><origin xyz="0 0 0"/><mass value="1.0"/><inertia ixx="1e-3" ixy="0" ixz="0" iyy="1e-3" iyz="0" izz="1e-3"/></inertial>
    <visual><origin xyz="0 0 0"/><geometry><cylinder radius="0.04" length="0.05"/></geometry><material name="base_grey"><color rgba="0.3 0.3 0.3 1"/></material></visual>
  </link>
  <link name="link1">
    <inertial><origin xyz="0.1 0 0"/><mass value="1.57"/><inertia ixx="1e-4" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>
    <visual><origin xyz="0.1 0 0"/><geometry><box size="0.2 0.03 0.03"/></geometry><material name="link_orange"><color rgba="0.9 0.5 0.1 1"/></material></visual>
    <collision><origin xyz="0.1 0 0"/><geometry><box size="0.2 0.03 0.03"/></geometry></collision>
  </link>
  <joint name="joint1" type="revolute">
    <parent link="base_link"/><child link="link1"/>
    <origin xyz="0.0 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-3.14159265" upper="3.14159265" effort="1000" velocity="100"/>
  </joint>
  <link name="link2">
    <inertial><origin xyz="0.1 0 0"/><mass value="1.57"/><inertia ixx="1e-4" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>
    <visual><origin xyz="0.1 0 0"/><geometry><box size="0.2 0.03 0.03"/></geometry><material name="link_blue"><color rgba="0.2 0.4 0.8 1"/></material></visual>
    <collision><origin xyz="0.1 0 0"/><geometry><box size="0.2 0.03 0.03"/></geometry></collision>
  </link>
  <joint name="joint2" type="revolute">
    <parent link="link1"/><child link="link2"/>
    <origin xyz="0.2 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-3.14159265" upper="3.14159265" effort="1000" velocity="100"/>
  </joint>
  <link name="link3">
    <inertial><origin xyz="0.1 0 0"/><mass value="1.57"/><inertia ixx="1e-4" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>
    <visual><origin xyz="0.1 0 0"/><geometry><box size="0.2 0.03 0.03"/></geometry><material name="link_orange"><color rgba="0.9 0.5 0.1 1"/></material></visual>
    <collision><origin xyz="0.1 0 0"/><geometry><box size="0.2 0.03 0.03"/></geometry></collision>
  </link>
  <joint name="joint3" type="revolute">
    <parent link="link2"/><child link="link3"/>
    <origin xyz="0.2 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-3.14159265" upper="3.14159265" effort="1000" velocity="100"/>
  </joint>
  <link name="link4">
    <inertial><origin xyz="0.1 0 0"/><mass value="1.57"/><inertia ixx="1e-4" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>
    <visual><origin xyz="0.1 0 0"/><geometry><box size="0.2 0.03 0.03"/></geometry><material name="link_blue"><color rgba="0.2 0.4 0.8 1"/></material></visual>
    <collision><origin xyz="0.1 0 0"/><geometry><box size="0.2 0.03 0.03"/></geometry></collision>
  </link>
  <joint name="joint4" type="revolute">
    <parent link="link3"/><child link="link4"/>
    <origin xyz="0.2 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-3.14159265" upper="3.14159265" effort="1000" velocity="100"/>
  </joint>
  <link name="link5">
    <inertial><origin xyz="0.1 0 0"/><mass value="1.57"/><inertia ixx="1e-4" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>
    <visual><origin xyz="0.1 0 0"/><geometry><box size="0.2 0.03 0.03"/></geometry><material name="link_orange"><color rgba="0.9 0.5 0.1 1"/></material></visual>
    <collision><origin xyz="0.1 0 0"/><geometry><box size="0.2 0.03 0.03"/></geometry></collision>
  </link>
  <joint name="joint5" type="revolute">
    <parent link="link4"/><child link="link5"/>
    <origin xyz="0.2 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-3.14159265" upper="3.14159265" effort="1000" velocity="100"/>
  </joint>
  <link name="link6">
    <inertial><origin xyz="0.1 0 0"/><mass value="1.57"/><inertia ixx="1e-4" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>
    <visual><origin xyz="0.1 0 0"/><geometry><box size="0.2 0.03 0.03"/></geometry><material name="link_blue"><color rgba="0.2 0.4 0.8 1"/></material></visual>
    <collision><origin xyz="0.1 0 0"/><geometry><box size="0.2 0.03 0.03"/></geometry></collision>
  </link>
  <joint name="joint6" type="revolute">
    <parent link="link5"/><child link="link6"/>
    <origin xyz="0.2 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-3.14159265" upper="3.14159265" effort="1000" velocity="100"/>
  </joint>
  <link name="link7">
    <inertial><origin xyz="0.1 0 0"/><mass value="1.57"/><inertia ixx="1e-4" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>
    <visual><origin xyz="0.1 0 0"/><geometry><box size="0.2 0.03 0.03"/></geometry><material name="link_orange"><color rgba="0.9 0.5 0.1 1"/></material></visual>
    <collision><origin xyz="0.1 0 0"/><geometry><box size="0.2 0.03 0.03"/></geometry></collision>
  </link>
  <joint name="joint7" type="revolute">
    <parent link="link6"/><child link="link7"/>
    <origin xyz="0.2 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-3.14159265" upper="3.14159265" effort="1000" velocity="100"/>
  </joint>
  <link name="tip"/>
  <joint name="tip_joint" type="fixed">
    <parent link="link7"/><child link="tip"/><origin xyz="0.2 0 0" rpy="0 0 0"/>
  </joint>
  <transmission name="transmission1">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="joint1"><hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface></joint>
    <actuator name="motor1"><hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface><mechanicalReduction>1</mechanicalReduction></actuator>
  </transmission>
  <transmission name="transmission2">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="joint2"><hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface></joint>
    <actuator name="motor2"><hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface><mechanicalReduction>1</mechanicalReduction></actuator>
  </transmission>
  <transmission name="transmission3">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="joint3"><hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface></joint>
    <actuator name="motor3"><hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface><mechanicalReduction>1</mechanicalReduction></actuator>
  </transmission>
  <transmission name="transmission4">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="joint4"><hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface></joint>
    <actuator name="motor4"><hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface><mechanicalReduction>1</mechanicalReduction></actuator>
  </transmission>
  <transmission name="transmission5">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="joint5"><hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface></joint>
    <actuator name="motor5"><hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface><mechanicalReduction>1</mechanicalReduction></actuator>
  </transmission>
  <transmission name="transmission6">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="joint6"><hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface></joint>
    <actuator name="motor6"><hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface><mechanicalReduction>1</mechanicalReduction></actuator>
  </transmission>
  <transmission name="transmission7">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="joint7"><hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface></joint>
    <actuator name="motor7"><hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface><mechanicalReduction>1</mechanicalReduction></actuator>
  </transmission>
</robot>
