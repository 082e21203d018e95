cmake_minimum_required(VERSION 3.22)
project(mixed_coord_msgs)

if(NOT CMAKE_CXX_STANDARD)
  set(CMAKE_CXX_STANDARD 17)
endif()

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)
find_package(builtin_interfaces REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/TrackingError.msg"
  "msg/FormationMetrics.msg"
  "msg/StepDone.msg"
  "msg/LinkStats.msg"
  "msg/NeighbourErrors.msg"
  "msg/PlantState.msg"
  "msg/SampleRecord.msg"
  DEPENDENCIES std_msgs builtin_interfaces
)

# The ROS 2 wheels on PyPI were built in a manylinux container: the
# imported `<pkg>::<pkg>__rosidl_generator_py` targets they export (std_msgs,
# builtin_interfaces, ...) list include directories of that container's
# Python (/opt/python/cp311-cp311/include/python3.11 and its numpy include
# dir). Those paths do not exist here, and CMake's generate step rejects an
# imported target with a non-existent INTERFACE_INCLUDE_DIRECTORIES entry.
# Our own Python extension gets the right Python and numpy include dirs from
# FindPython3 anyway, so drop the entries that do not exist. This is a no-op
# on a regular ROS install, where all the paths exist.
function(mixed_coord_msgs_drop_missing_include_dirs)
  get_property(_targets DIRECTORY PROPERTY IMPORTED_TARGETS)
  foreach(_target IN LISTS _targets)
    if(NOT _target MATCHES "__rosidl_generator_py$")
      continue()
    endif()
    get_target_property(_dirs ${_target} INTERFACE_INCLUDE_DIRECTORIES)
    if(NOT _dirs)
      continue()
    endif()
    set(_kept "")
    set(_dropped "")
    foreach(_dir IN LISTS _dirs)
      # Keep generator expressions and relative entries untouched.
      if(_dir MATCHES "^\\$<" OR NOT IS_ABSOLUTE "${_dir}" OR EXISTS "${_dir}")
        list(APPEND _kept "${_dir}")
      else()
        list(APPEND _dropped "${_dir}")
      endif()
    endforeach()
    if(_dropped)
      message(STATUS "${_target}: dropping non-existent include dirs ${_dropped}")
      set_target_properties(${_target} PROPERTIES INTERFACE_INCLUDE_DIRECTORIES "${_kept}")
    endif()
  endforeach()
endfunction()
mixed_coord_msgs_drop_missing_include_dirs()

ament_export_dependencies(rosidl_default_runtime)
ament_package()
