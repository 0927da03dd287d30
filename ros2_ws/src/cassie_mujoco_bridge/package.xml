<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>cassie_mujoco_bridge</name>
  <version>0.1.0</version>
  <description>MuJoCo simulation of Cassie at 2 kHz with the downstep terrain, bridged to ROS 2.</description>
  <maintainer email="engineering@downstep-robotics.dev">Downstep Robotics</maintainer>
  <license>MIT</license>

  <exec_depend>downstep_msgs</exec_depend>
  <exec_depend>cassie_description</exec_depend>
  <exec_depend>downstep_common</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>tf2_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
