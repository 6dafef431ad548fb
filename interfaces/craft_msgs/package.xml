<?xml version="1.0"?>
<package format="3">
  <name>craft_msgs</name>
  <version>0.1.0</version>
  <description>craft-ros's own goals: the planner's Move and the grasp executor's Grasp actions, and the approach sampler's SampleApproach service (the task side's requests).</description>
  <maintainer email="dev@craft-ros.org">craft-ros</maintainer>
  <license>Apache-2.0</license>
  <buildtool_depend>ament_cmake</buildtool_depend>
  <buildtool_depend>rosidl_default_generators</buildtool_depend>
  <depend>action_msgs</depend>
  <depend>builtin_interfaces</depend>
  <depend>geometry_msgs</depend>
  <exec_depend>rosidl_default_runtime</exec_depend>
  <member_of_group>rosidl_interface_packages</member_of_group>
  <export><build_type>ament_cmake</build_type></export>
</package>
