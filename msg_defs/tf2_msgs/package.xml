<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>tf2_msgs</name>
  <version>0.36.0</version>
  <description>
    The TFMessage interface of ROS 2 Jazzy's tf2_msgs (ros2/geometry2), and
    nothing else, for a virtual environment whose ROS comes from the PyPI
    wheels, which do not include tf2_msgs. mixed_coord's scripts/build_msgs.sh
    builds it only where `import tf2_msgs` fails; a ROS install provides the
    full package instead (COLCON_IGNORE keeps colcon from building this one).
    TFMessage.msg is upstream's, so the type hash is upstream's.
  </description>
  <maintainer email="maintainer@example.com">mixed_coord maintainers</maintainer>
  <license>BSD-3-Clause</license>

  <buildtool_depend>ament_cmake</buildtool_depend>
  <buildtool_depend>rosidl_default_generators</buildtool_depend>

  <depend>geometry_msgs</depend>

  <exec_depend>rosidl_default_runtime</exec_depend>

  <member_of_group>rosidl_interface_packages</member_of_group>

  <export>
    <build_type>ament_cmake</build_type>
  </export>
</package>
