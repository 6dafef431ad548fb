cmake_minimum_required(VERSION 3.16)
project(control_msgs)
include(${CMAKE_CURRENT_SOURCE_DIR}/../cmake/craft_interfaces.cmake)
craft_find_dependencies(action_msgs builtin_interfaces geometry_msgs sensor_msgs std_msgs
  trajectory_msgs unique_identifier_msgs service_msgs)
rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/GripperCommand.msg"
  "msg/JointComponentTolerance.msg"
  "msg/JointTolerance.msg"
  "msg/JointTrajectoryControllerState.msg"
  "action/FollowJointTrajectory.action"
  "action/GripperCommand.action"
  "action/ParallelGripperCommand.action"
  DEPENDENCIES action_msgs builtin_interfaces sensor_msgs std_msgs trajectory_msgs)
ament_export_dependencies(rosidl_default_runtime)
ament_package()
