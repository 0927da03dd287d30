<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>downstep_common</name>
  <version>0.1.0</version>
  <description>What the downstep packages share: the step-reference contract, the state mirror, the CDR codec of the 2 kHz topics and the ROS helpers (parameters, QoS, node runner).</description>
  <maintainer email="engineering@downstep-robotics.dev">Downstep Robotics</maintainer>
  <license>MIT</license>

  <exec_depend>downstep_msgs</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
