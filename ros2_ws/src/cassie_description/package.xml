<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>cassie_description</name>
  <version>0.1.0</version>
  <description>The Cassie model: the project's MJCF, its builder from the reference numbers, and the names and indices resolved from it.</description>
  <maintainer email="engineering@downstep-robotics.dev">Downstep Robotics</maintainer>
  <license>MIT</license>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
