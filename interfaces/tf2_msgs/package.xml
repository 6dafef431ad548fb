<?xml version="1.0"?>
<package format="3">
  <name>tf2_msgs</name>
  <version>0.36.4</version>
  <description>The messages of ros2/geometry2's tf2_msgs (Jazzy, 0.36.4) that craft-ros speaks: TFMessage on /tf and /tf_static, and TF2Error. Written from the upstream field lists, so the type hashes equal Jazzy's.</description>
  <maintainer email="dev@craft-ros.org">craft-ros</maintainer>
  <license>BSD-3-Clause</license>
  <buildtool_depend>ament_cmake</buildtool_depend>
  <buildtool_depend>rosidl_default_generators</buildtool_depend>
  <depend>builtin_interfaces</depend>
  <depend>geometry_msgs</depend>
  <exec_depend>rosidl_default_runtime</exec_depend>
  <member_of_group>rosidl_interface_packages</member_of_group>
  <export><build_type>ament_cmake</build_type></export>
</package>
