<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>quad_bringup</name>
  <version>0.1.0</version>
  <description>Bring-up without ROS 2 launch: process groups with readiness checks, stack descriptions, ./quad fly.</description>
  <maintainer email="dev@quad.invalid">quad developers</maintainer>
  <license>Apache-2.0</license>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>quad_common</exec_depend>
  <exec_depend>quad_interfaces</exec_depend>
  <exec_depend>quad_sim</exec_depend>
  <exec_depend>quad_reference</exec_depend>
  <exec_depend>quad_control</exec_depend>
  <exec_depend>quad_estimation</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <test_depend>python3-pytest</test_depend>
  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
