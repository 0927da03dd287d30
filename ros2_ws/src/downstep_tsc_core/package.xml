<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>downstep_tsc_core</name>
  <version>0.1.0</version>
  <description>The TSC tick's hot path in C++ (pybind11 over MuJoCo's C API from the mujoco wheel; OSQP's embedded solver): the controller's compiled backend.</description>
  <maintainer email="engineering@downstep-robotics.dev">Downstep Robotics</maintainer>
  <license>MIT</license>

  <buildtool_depend>ament_cmake</buildtool_depend>
  <buildtool_depend>ament_cmake_python</buildtool_depend>

  <export>
    <build_type>ament_cmake</build_type>
  </export>
</package>
