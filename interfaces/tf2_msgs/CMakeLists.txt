cmake_minimum_required(VERSION 3.16)
project(tf2_msgs)
include(${CMAKE_CURRENT_SOURCE_DIR}/../cmake/craft_interfaces.cmake)
craft_find_dependencies(builtin_interfaces geometry_msgs std_msgs)
rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/TF2Error.msg"
  "msg/TFMessage.msg"
  DEPENDENCIES builtin_interfaces geometry_msgs)
ament_export_dependencies(rosidl_default_runtime)
ament_package()
