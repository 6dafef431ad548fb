cmake_minimum_required(VERSION 3.16)
project(craft_msgs)
include(${CMAKE_CURRENT_SOURCE_DIR}/../cmake/craft_interfaces.cmake)
craft_find_dependencies(action_msgs builtin_interfaces std_msgs geometry_msgs unique_identifier_msgs
  service_msgs)
rosidl_generate_interfaces(${PROJECT_NAME}
  "action/Move.action"
  "action/Grasp.action"
  "srv/SampleApproach.srv"
  DEPENDENCIES action_msgs builtin_interfaces geometry_msgs)
ament_export_dependencies(rosidl_default_runtime)
ament_package()
