<?xml version="1.0"?>
<!-- graspd's built-in UR5 (CB-series): the joint origins, axes and limits
     of ros-industrial ur_description, without meshes or inertias. Its `base`
     link is Universal Robots' base frame (the one the controller and the
     published DH table use); `base_link` is that frame turned 180° about z,
     as in ur_description. The collision shapes are our own primitives, each
     sized to the bounding box of ur_description's collision mesh of that link
     (in the link's frame): capsules for the arm's tubes (their round ends
     on the joint axes), boxes and a cylinder for the wrist. -->
<robot name="ur5">
  <link name="base_link"><collision><origin rpy="0 0 0" xyz="0 0 0.012"/><geometry><cylinder radius="0.075" length="0.03"/></geometry></collision></link>
  <link name="shoulder_link"><collision><origin rpy="0 0 0" xyz="0 0.0054 0.0017"/><geometry><box size="0.12 0.131 0.134"/></geometry></collision></link>
  <link name="upper_arm_link"><collision><origin rpy="0 0 0" xyz="0 0.002 0.2125"/><geometry><capsule radius="0.064" length="0.425"/></geometry></collision></link>
  <link name="forearm_link"><collision><origin rpy="0 0 0" xyz="0 -0.0014 0.196125"/><geometry><capsule radius="0.058" length="0.39225"/></geometry></collision></link>
  <link name="wrist_1_link"><collision><origin rpy="0 0 0" xyz="0 0.09 -0.00485"/><geometry><box size="0.078 0.085 0.1047"/></geometry></collision></link>
  <link name="wrist_2_link"><collision><origin rpy="0 0 0" xyz="0 -0.00485 0.09125"/><geometry><box size="0.078 0.1047 0.0843"/></geometry></collision></link>
  <link name="wrist_3_link"><collision><origin rpy="1.57079632679 0 0" xyz="0 0.06455 0"/><geometry><cylinder radius="0.04" length="0.0345"/></geometry></collision></link>
  <link name="tool0"/>
  <link name="base"/>
  <joint name="shoulder_pan_joint" type="revolute">
    <parent link="base_link"/><child link="shoulder_link"/>
    <origin rpy="0 0 0" xyz="0 0 0.089159"/><axis xyz="0 0 1"/>
    <limit effort="150" lower="-6.28318530718" upper="6.28318530718" velocity="3.15"/>
  </joint>
  <joint name="shoulder_lift_joint" type="revolute">
    <parent link="shoulder_link"/><child link="upper_arm_link"/>
    <origin rpy="0 1.57079632679 0" xyz="0 0.13585 0"/><axis xyz="0 1 0"/>
    <limit effort="150" lower="-6.28318530718" upper="6.28318530718" velocity="3.15"/>
  </joint>
  <joint name="elbow_joint" type="revolute">
    <parent link="upper_arm_link"/><child link="forearm_link"/>
    <origin rpy="0 0 0" xyz="0 -0.1197 0.425"/><axis xyz="0 1 0"/>
    <limit effort="150" lower="-3.14159265359" upper="3.14159265359" velocity="3.15"/>
  </joint>
  <joint name="wrist_1_joint" type="revolute">
    <parent link="forearm_link"/><child link="wrist_1_link"/>
    <origin rpy="0 1.57079632679 0" xyz="0 0 0.39225"/><axis xyz="0 1 0"/>
    <limit effort="28" lower="-6.28318530718" upper="6.28318530718" velocity="3.2"/>
  </joint>
  <joint name="wrist_2_joint" type="revolute">
    <parent link="wrist_1_link"/><child link="wrist_2_link"/>
    <origin rpy="0 0 0" xyz="0 0.093 0"/><axis xyz="0 0 1"/>
    <limit effort="28" lower="-6.28318530718" upper="6.28318530718" velocity="3.2"/>
  </joint>
  <joint name="wrist_3_joint" type="revolute">
    <parent link="wrist_2_link"/><child link="wrist_3_link"/>
    <origin rpy="0 0 0" xyz="0 0 0.09465"/><axis xyz="0 1 0"/>
    <limit effort="28" lower="-6.28318530718" upper="6.28318530718" velocity="3.2"/>
  </joint>
  <joint name="wrist_3_link-tool0_fixed_joint" type="fixed">
    <parent link="wrist_3_link"/><child link="tool0"/>
    <origin rpy="-1.57079632679 0 0" xyz="0 0.0823 0"/>
  </joint>
  <joint name="base_link-base_fixed_joint" type="fixed">
    <parent link="base_link"/><child link="base"/>
    <origin rpy="0 0 -3.14159265359" xyz="0 0 0"/>
  </joint>
</robot>
