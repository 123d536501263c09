<?xml version="1.0"?>
<!-- Schunk LWA 3 arm (7 DoF) + Schunk SDH hand (7 DoF) for tric.
     Arm assembly: ipa320 schunk_description "lwa" joint table (see urdf/README.md).
     Primitive visual/collision geometry; landmarks tip_*, digit_*, palm_center as fixed frames.
     The SDH knuckle couples fingers 1 and 2 through <mimic>: 14 actuated joints. -->
<robot name="lwa3_sdh">
  <material name="arm_grey"><color rgba="0.6 0.6 0.65 1"/></material>
  <material name="hand_dark"><color rgba="0.25 0.25 0.3 1"/></material>
  <material name="pad"><color rgba="0.8 0.4 0.2 1"/></material>
  <link name="world">
  </link>
  <link name="arm_0_link">
    <visual><origin xyz="0 0 -0.115" rpy="0 0 0"/><geometry><cylinder radius="0.07" length="0.23"/></geometry><material name="arm_grey"/></visual>
    <collision><origin xyz="0 0 -0.115" rpy="0 0 0"/><geometry><cylinder radius="0.07" length="0.23"/></geometry></collision>
  </link>
  <joint name="arm_mount" type="fixed">
    <parent link="world"/><child link="arm_0_link"/>
    <origin xyz="0 0 0" rpy="3.14159265358979 0 0"/>
  </joint>
  <link name="arm_1_link">
    <visual><origin xyz="0 0 0" rpy="1.5707963267949 0 0"/><geometry><cylinder radius="0.08" length="0.16"/></geometry><material name="arm_grey"/></visual>
    <collision><origin xyz="0 0 0" rpy="1.5707963267949 0 0"/><geometry><cylinder radius="0.08" length="0.16"/></geometry></collision>
  </link>
  <joint name="arm_1_joint" type="revolute">
    <parent link="arm_0_link"/><child link="arm_1_link"/>
    <origin xyz="0 0 -0.25" rpy="0 0 3.14159265358979"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.1415" upper="3.1415" effort="370" velocity="2.0"/>
  </joint>
  <link name="arm_2_link">
    <visual><origin xyz="0 -0.204 0" rpy="1.5707963267949 0 0"/><geometry><cylinder radius="0.07" length="0.26"/></geometry><material name="arm_grey"/></visual>
    <collision><origin xyz="0 -0.204 0" rpy="1.5707963267949 0 0"/><geometry><cylinder radius="0.07" length="0.26"/></geometry></collision>
  </link>
  <joint name="arm_2_joint" type="revolute">
    <parent link="arm_1_link"/><child link="arm_2_link"/>
    <origin xyz="0 0 0" rpy="1.5707963267949 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.97" upper="1.97" effort="370" velocity="2.0"/>
  </joint>
  <link name="arm_3_link">
    <visual><origin xyz="0 0 0" rpy="1.5707963267949 0 0"/><geometry><cylinder radius="0.07" length="0.14"/></geometry><material name="arm_grey"/></visual>
    <collision><origin xyz="0 0 0" rpy="1.5707963267949 0 0"/><geometry><cylinder radius="0.07" length="0.14"/></geometry></collision>
  </link>
  <joint name="arm_3_joint" type="revolute">
    <parent link="arm_2_link"/><child link="arm_3_link"/>
    <origin xyz="0 -0.408 0" rpy="-1.5707963267949 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.1415" upper="3.1415" effort="176" velocity="2.0"/>
  </joint>
  <link name="arm_4_link">
    <visual><origin xyz="0 -0.165 0" rpy="1.5707963267949 0 0"/><geometry><cylinder radius="0.06" length="0.2"/></geometry><material name="arm_grey"/></visual>
    <collision><origin xyz="0 -0.165 0" rpy="1.5707963267949 0 0"/><geometry><cylinder radius="0.06" length="0.2"/></geometry></collision>
  </link>
  <joint name="arm_4_joint" type="revolute">
    <parent link="arm_3_link"/><child link="arm_4_link"/>
    <origin xyz="0 0 0" rpy="1.5707963267949 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.97" upper="1.97" effort="176" velocity="2.0"/>
  </joint>
  <link name="arm_5_link">
    <visual><origin xyz="0 0 0" rpy="1.5707963267949 0 0"/><geometry><cylinder radius="0.06" length="0.12"/></geometry><material name="arm_grey"/></visual>
    <collision><origin xyz="0 0 0" rpy="1.5707963267949 0 0"/><geometry><cylinder radius="0.06" length="0.12"/></geometry></collision>
  </link>
  <joint name="arm_5_joint" type="revolute">
    <parent link="arm_4_link"/><child link="arm_5_link"/>
    <origin xyz="0 -0.3165 0" rpy="-1.5707963267949 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.1415" upper="3.1415" effort="41.6" velocity="2.0"/>
  </joint>
  <link name="arm_6_link">
    <visual><origin xyz="0 -0.105 0" rpy="1.5707963267949 0 0"/><geometry><cylinder radius="0.05" length="0.1"/></geometry><material name="arm_grey"/></visual>
    <collision><origin xyz="0 -0.105 0" rpy="1.5707963267949 0 0"/><geometry><cylinder radius="0.05" length="0.1"/></geometry></collision>
  </link>
  <joint name="arm_6_joint" type="revolute">
    <parent link="arm_5_link"/><child link="arm_6_link"/>
    <origin xyz="0 0 0" rpy="1.5707963267949 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.97" upper="1.97" effort="20.1" velocity="2.0"/>
  </joint>
  <link name="arm_7_link">
    <visual><origin xyz="0 0 0.015" rpy="0 0 0"/><geometry><cylinder radius="0.05" length="0.03"/></geometry><material name="arm_grey"/></visual>
    <collision><origin xyz="0 0 0.015" rpy="0 0 0"/><geometry><cylinder radius="0.05" length="0.03"/></geometry></collision>
  </link>
  <joint name="arm_7_joint" type="revolute">
    <parent link="arm_6_link"/><child link="arm_7_link"/>
    <origin xyz="0 -0.1927 0" rpy="-1.5707963267949 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.1415" upper="3.1415" effort="9.6" velocity="2.0"/>
  </joint>
  <link name="sdh_palm_link">
    <inertial><origin xyz="0 0 0" rpy="0 0 0"/><mass value="1.03"/><inertia ixx="1e-4" ixy="0" ixz="0" iyy="1e-4" iyz="0" izz="1e-4"/></inertial>
    <visual><origin xyz="0 0 0.034" rpy="0 0 0"/><geometry><cylinder radius="0.05" length="0.068"/></geometry><material name="hand_dark"/></visual>
    <collision><origin xyz="0 0 0.034" rpy="0 0 0"/><geometry><cylinder radius="0.05" length="0.068"/></geometry></collision>
  </link>
  <joint name="sdh_palm_joint" type="fixed">
    <parent link="arm_7_link"/><child link="sdh_palm_link"/>
    <origin xyz="0 0 0" rpy="0 3.14159265358979 0"/>
  </joint>
  <link name="sdh_finger_11_link">
    <inertial><origin xyz="0 0 0" rpy="0 0 0"/><mass value="0.047"/><inertia ixx="1e-4" ixy="0" ixz="0" iyy="1e-4" iyz="0" izz="1e-4"/></inertial>
    <visual><origin xyz="0 0 0.00825" rpy="0 0 0"/><geometry><box size="0.03 0.03 0.0165"/></geometry><material name="hand_dark"/></visual>
    <collision><origin xyz="0 0 0.00825" rpy="0 0 0"/><geometry><box size="0.03 0.03 0.0165"/></geometry></collision>
  </link>
  <joint name="sdh_knuckle_joint" type="revolute">
    <parent link="sdh_palm_link"/><child link="sdh_finger_11_link"/>
    <origin xyz="0.01905 0.033 0.0745" rpy="0 0 3.14159265358979"/>
    <axis xyz="0 0 1"/>
    <limit lower="0" upper="1.5707963267949" effort="5.0" velocity="1.0"/>
  </joint>
  <link name="sdh_finger_12_link">
    <inertial><origin xyz="0 0 0" rpy="0 0 0"/><mass value="0.167"/><inertia ixx="1e-4" ixy="0" ixz="0" iyy="1e-4" iyz="0" izz="1e-4"/></inertial>
    <visual><origin xyz="0 0 0.04325" rpy="0 0 0"/><geometry><box size="0.028 0.03 0.0865"/></geometry><material name="hand_dark"/></visual>
    <collision><origin xyz="0 0 0.04325" rpy="0 0 0"/><geometry><box size="0.028 0.03 0.0865"/></geometry></collision>
  </link>
  <joint name="sdh_finger_12_joint" type="revolute">
    <parent link="sdh_finger_11_link"/><child link="sdh_finger_12_link"/>
    <origin xyz="0 0 0.0165" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.5707963267949" upper="1.5707963267949" effort="5.0" velocity="1.0"/>
  </joint>
  <link name="sdh_finger_13_link">
    <inertial><origin xyz="0 0 0" rpy="0 0 0"/><mass value="0.093"/><inertia ixx="1e-4" ixy="0" ixz="0" iyy="1e-4" iyz="0" izz="1e-4"/></inertial>
    <visual><origin xyz="0 0 0.03425" rpy="0 0 0"/><geometry><box size="0.028 0.03 0.0685"/></geometry><material name="hand_dark"/></visual>
    <collision><origin xyz="0 0 0.03425" rpy="0 0 0"/><geometry><box size="0.028 0.03 0.0685"/></geometry></collision>
  </link>
  <joint name="sdh_finger_13_joint" type="revolute">
    <parent link="sdh_finger_12_link"/><child link="sdh_finger_13_link"/>
    <origin xyz="0 0 0.0865" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.5707963267949" upper="1.5707963267949" effort="5.0" velocity="1.0"/>
  </joint>
  <link name="digit_1">
  </link>
  <joint name="digit_1_joint" type="fixed">
    <parent link="sdh_finger_12_link"/><child link="digit_1"/>
    <origin xyz="0.014 0 0.055" rpy="0 1.5707963267949 0"/>
  </joint>
  <link name="tip_1">
  </link>
  <joint name="tip_1_joint" type="fixed">
    <parent link="sdh_finger_13_link"/><child link="tip_1"/>
    <origin xyz="0.014 0 0.044" rpy="0 1.5707963267949 0"/>
  </joint>
  <link name="sdh_finger_21_link">
    <inertial><origin xyz="0 0 0" rpy="0 0 0"/><mass value="0.047"/><inertia ixx="1e-4" ixy="0" ixz="0" iyy="1e-4" iyz="0" izz="1e-4"/></inertial>
    <visual><origin xyz="0 0 0.00825" rpy="0 0 0"/><geometry><box size="0.03 0.03 0.0165"/></geometry><material name="hand_dark"/></visual>
    <collision><origin xyz="0 0 0.00825" rpy="0 0 0"/><geometry><box size="0.03 0.03 0.0165"/></geometry></collision>
  </link>
  <joint name="sdh_finger_21_joint" type="revolute">
    <parent link="sdh_palm_link"/><child link="sdh_finger_21_link"/>
    <origin xyz="0.01905 -0.033 0.0745" rpy="0 0 3.14159265358979"/>
    <axis xyz="0 0 -1"/>
    <limit lower="0" upper="1.5707963267949" effort="5.0" velocity="1.0"/>
    <mimic joint="sdh_knuckle_joint" multiplier="1" offset="0"/>
  </joint>
  <link name="sdh_finger_22_link">
    <inertial><origin xyz="0 0 0" rpy="0 0 0"/><mass value="0.167"/><inertia ixx="1e-4" ixy="0" ixz="0" iyy="1e-4" iyz="0" izz="1e-4"/></inertial>
    <visual><origin xyz="0 0 0.04325" rpy="0 0 0"/><geometry><box size="0.028 0.03 0.0865"/></geometry><material name="hand_dark"/></visual>
    <collision><origin xyz="0 0 0.04325" rpy="0 0 0"/><geometry><box size="0.028 0.03 0.0865"/></geometry></collision>
  </link>
  <joint name="sdh_finger_22_joint" type="revolute">
    <parent link="sdh_finger_21_link"/><child link="sdh_finger_22_link"/>
    <origin xyz="0 0 0.0165" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.5707963267949" upper="1.5707963267949" effort="5.0" velocity="1.0"/>
  </joint>
  <link name="sdh_finger_23_link">
    <inertial><origin xyz="0 0 0" rpy="0 0 0"/><mass value="0.093"/><inertia ixx="1e-4" ixy="0" ixz="0" iyy="1e-4" iyz="0" izz="1e-4"/></inertial>
    <visual><origin xyz="0 0 0.03425" rpy="0 0 0"/><geometry><box size="0.028 0.03 0.0685"/></geometry><material name="hand_dark"/></visual>
    <collision><origin xyz="0 0 0.03425" rpy="0 0 0"/><geometry><box size="0.028 0.03 0.0685"/></geometry></collision>
  </link>
  <joint name="sdh_finger_23_joint" type="revolute">
    <parent link="sdh_finger_22_link"/><child link="sdh_finger_23_link"/>
    <origin xyz="0 0 0.0865" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.5707963267949" upper="1.5707963267949" effort="5.0" velocity="1.0"/>
  </joint>
  <link name="digit_2">
  </link>
  <joint name="digit_2_joint" type="fixed">
    <parent link="sdh_finger_22_link"/><child link="digit_2"/>
    <origin xyz="0.014 0 0.055" rpy="0 1.5707963267949 0"/>
  </joint>
  <link name="tip_2">
  </link>
  <joint name="tip_2_joint" type="fixed">
    <parent link="sdh_finger_23_link"/><child link="tip_2"/>
    <origin xyz="0.014 0 0.044" rpy="0 1.5707963267949 0"/>
  </joint>
  <link name="sdh_thumb_1_link">
    <inertial><origin xyz="0 0 0" rpy="0 0 0"/><mass value="0.047"/><inertia ixx="1e-4" ixy="0" ixz="0" iyy="1e-4" iyz="0" izz="1e-4"/></inertial>
    <visual><origin xyz="0 0 0.00825" rpy="0 0 0"/><geometry><box size="0.03 0.03 0.0165"/></geometry><material name="hand_dark"/></visual>
    <collision><origin xyz="0 0 0.00825" rpy="0 0 0"/><geometry><box size="0.03 0.03 0.0165"/></geometry></collision>
  </link>
  <joint name="sdh_thumb_1_joint" type="fixed">
    <parent link="sdh_palm_link"/><child link="sdh_thumb_1_link"/>
    <origin xyz="-0.03811 0 0.0745" rpy="0 0 0"/>
  </joint>
  <link name="sdh_thumb_2_link">
    <inertial><origin xyz="0 0 0" rpy="0 0 0"/><mass value="0.167"/><inertia ixx="1e-4" ixy="0" ixz="0" iyy="1e-4" iyz="0" izz="1e-4"/></inertial>
    <visual><origin xyz="0 0 0.04325" rpy="0 0 0"/><geometry><box size="0.028 0.03 0.0865"/></geometry><material name="hand_dark"/></visual>
    <collision><origin xyz="0 0 0.04325" rpy="0 0 0"/><geometry><box size="0.028 0.03 0.0865"/></geometry></collision>
  </link>
  <joint name="sdh_thumb_2_joint" type="revolute">
    <parent link="sdh_thumb_1_link"/><child link="sdh_thumb_2_link"/>
    <origin xyz="0 0 0.0165" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.5707963267949" upper="1.5707963267949" effort="5.0" velocity="1.0"/>
  </joint>
  <link name="sdh_thumb_3_link">
    <inertial><origin xyz="0 0 0" rpy="0 0 0"/><mass value="0.093"/><inertia ixx="1e-4" ixy="0" ixz="0" iyy="1e-4" iyz="0" izz="1e-4"/></inertial>
    <visual><origin xyz="0 0 0.03425" rpy="0 0 0"/><geometry><box size="0.028 0.03 0.0685"/></geometry><material name="hand_dark"/></visual>
    <collision><origin xyz="0 0 0.03425" rpy="0 0 0"/><geometry><box size="0.028 0.03 0.0685"/></geometry></collision>
  </link>
  <joint name="sdh_thumb_3_joint" type="revolute">
    <parent link="sdh_thumb_2_link"/><child link="sdh_thumb_3_link"/>
    <origin xyz="0 0 0.0865" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.5707963267949" upper="1.5707963267949" effort="5.0" velocity="1.0"/>
  </joint>
  <link name="digit_3">
  </link>
  <joint name="digit_3_joint" type="fixed">
    <parent link="sdh_thumb_2_link"/><child link="digit_3"/>
    <origin xyz="0.014 0 0.055" rpy="0 1.5707963267949 0"/>
  </joint>
  <link name="tip_3">
  </link>
  <joint name="tip_3_joint" type="fixed">
    <parent link="sdh_thumb_3_link"/><child link="tip_3"/>
    <origin xyz="0.014 0 0.044" rpy="0 1.5707963267949 0"/>
  </joint>
  <link name="palm_center">
  </link>
  <joint name="palm_center_joint" type="fixed">
    <parent link="sdh_palm_link"/><child link="palm_center"/>
    <origin xyz="0 0 0.1315" rpy="0 0 0"/>
  </joint>
</robot>
