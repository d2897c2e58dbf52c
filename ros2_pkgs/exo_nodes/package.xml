<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>exo_nodes</name>
  <version>0.1.0</version>
  <description>rclpy nodes, player, recorder, launcher and the exo command.</description>
  <maintainer email="exo-suite@example.org">exo suite developers</maintainer>
  <license>Apache-2.0</license>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>exo_msgs_py</exec_depend>
  <exec_depend>exo_core</exec_depend>
  <test_depend>python3-pytest</test_depend>
  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
