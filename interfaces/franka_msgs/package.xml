<?xml version="1.0"?>
<package format="3">
  <name>franka_msgs</name>
  <version>3.4.0</version>
  <description>The gripper interfaces of franka_ros2's franka_msgs (Jazzy, 3.4.0) that craft-ros speaks: the Grasp, Move and Homing actions of the franka_gripper node. Written from the upstream field lists, so the type hashes equal Jazzy's.</description>
  <maintainer email="dev@craft-ros.org">craft-ros</maintainer>
  <license>Apache-2.0</license>
  <buildtool_depend>ament_cmake</buildtool_depend>
  <buildtool_depend>rosidl_default_generators</buildtool_depend>
  <depend>action_msgs</depend>
  <depend>builtin_interfaces</depend>
  <depend>std_msgs</depend>
  <exec_depend>rosidl_default_runtime</exec_depend>
  <member_of_group>rosidl_interface_packages</member_of_group>
  <export><build_type>ament_cmake</build_type></export>
</package>
