<?xml version="1.0"?>
<robot name="plate">
  <link name="base_link"/>
  <joint name="j1" type="revolute">
    <parent link="base_link"/><child link="link1"/>
    <origin xyz="0 0 0.5" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" effort="1" velocity="1"/>
  </joint>
  <link name="link1">
    <collision><origin xyz="0 0 0"/><geometry><box size="0.1 0.1 0.6"/></geometry></collision>
  </link>
  <joint name="j2" type="revolute">
    <parent link="link1"/><child link="link2"/>
    <origin xyz="0 0 0.1" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-3" upper="3" effort="1" velocity="1"/>
  </joint>
  <link name="link2"/>
  <joint name="tip" type="fixed"><parent link="link2"/><child link="ee"/><origin xyz="0 0 0.1"/></joint>
  <link name="ee"/>
</robot>
