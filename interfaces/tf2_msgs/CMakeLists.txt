cmake_minimum_required(VERSION 3.16)
project(tf2_msgs)
find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
set(deps builtin_interfaces geometry_msgs std_msgs)
foreach(dep ${deps})
  find_package(${dep} REQUIRED)
endforeach()
include(${CMAKE_CURRENT_SOURCE_DIR}/../cmake/wheel_fixes.cmake)
craft_fix_wheel_includes(${deps})
rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/TF2Error.msg"
  "msg/TFMessage.msg"
  DEPENDENCIES builtin_interfaces geometry_msgs)
ament_export_dependencies(rosidl_default_runtime)
ament_package()
