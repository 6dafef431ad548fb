# Shared by the interface packages here: find the build tools and the dependencies, and fix
# what the ROS 2 wheels export. Their *_rosidl_generator_py targets name the wheel builder's
# Python include directory (/opt/python/...); point every such target of the dependencies at
# this machine's Python and numpy headers instead.
find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(Python3 REQUIRED COMPONENTS Interpreter Development NumPy)

macro(craft_find_dependencies)
  foreach(dep ${ARGN})
    find_package(${dep} REQUIRED)
    if(TARGET ${dep}::${dep}__rosidl_generator_py)
      set_target_properties(${dep}::${dep}__rosidl_generator_py PROPERTIES
        INTERFACE_INCLUDE_DIRECTORIES "${Python3_INCLUDE_DIRS};${Python3_NumPy_INCLUDE_DIRS}")
    endif()
  endforeach()
endmacro()
