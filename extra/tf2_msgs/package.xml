<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>tf2_msgs</name>
  <version>0.36.0</version>
  <description>Fallback build of the standard tf2_msgs/TFMessage definition (same type name and layout as
    ROS 2 Jazzy's tf2_msgs), used only where the ROS install does not provide tf2_msgs (the PyPI wheels).
    A regular Jazzy install keeps its own tf2_msgs: this directory lies outside src/ and carries a
    COLCON_IGNORE marker; ./quad setup builds it only when tf2_msgs cannot be imported.</description>
  <maintainer email="dev@quad.invalid">quad developers</maintainer>
  <license>Apache-2.0</license>
  <buildtool_depend>ament_cmake</buildtool_depend>
  <buildtool_depend>rosidl_default_generators</buildtool_depend>
  <depend>geometry_msgs</depend>
  <exec_depend>rosidl_default_runtime</exec_depend>
  <member_of_group>rosidl_interface_packages</member_of_group>
  <export>
    <build_type>ament_cmake</build_type>
  </export>
</package>
