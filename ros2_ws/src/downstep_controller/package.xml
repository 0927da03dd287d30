<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>downstep_controller</name>
  <version>0.1.0</version>
  <description>Task-space controller QP (OSQP, 2 kHz) with GRF embedding for Cassie.</description>
  <maintainer email="engineering@downstep-robotics.dev">Downstep Robotics</maintainer>
  <license>MIT</license>

  <exec_depend>downstep_msgs</exec_depend>
  <exec_depend>cassie_description</exec_depend>
  <exec_depend>downstep_common</exec_depend>
  <exec_depend>downstep_tsc_core</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
