# The ROS 2 wheels' exported *_rosidl_generator_py targets name the wheel builder's
# Python include directory (/opt/python/...). Point every such target of the
# dependencies at this machine's Python and numpy headers instead.
find_package(Python3 REQUIRED COMPONENTS Interpreter Development NumPy)
function(craft_fix_wheel_includes)
  foreach(dep ${ARGN})
    set(target "${dep}::${dep}__rosidl_generator_py")
    if(TARGET ${target})
      set_target_properties(${target} PROPERTIES
        INTERFACE_INCLUDE_DIRECTORIES "${Python3_INCLUDE_DIRS};${Python3_NumPy_INCLUDE_DIRS}")
    endif()
  endforeach()
endfunction()
