cmake_minimum_required(VERSION 3.16)
project(tf2_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(geometry_msgs REQUIRED)

# The one message of ROS 2's tf2_msgs that the graph publishes (/tf, /tf_static); the package
# is not on PyPI. Same package, type name and definition as upstream, so the type hash and the
# bag schema are the standard ones.
rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/TFMessage.msg"
  DEPENDENCIES geometry_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
