<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>quad_mavlink</name>
  <version>0.1.0</version>
  <description>MAVLink bridge to a real vehicle, and the simulator as a MAVLink vehicle (sim_vehicle).</description>
  <maintainer email="dev@quad.invalid">quad developers</maintainer>
  <license>Apache-2.0</license>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>quad_interfaces</exec_depend>
  <exec_depend>quad_common</exec_depend>
  <exec_depend>quad_sim</exec_depend>
  <exec_depend>quad_control</exec_depend>
  <exec_depend>quad_bringup</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-serial</exec_depend>
  <!-- pymavlink (pip, requirements.txt) -->
  <test_depend>python3-pytest</test_depend>
  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
