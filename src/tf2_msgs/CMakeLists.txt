cmake_minimum_required(VERSION 3.10)
project(tf2_msgs)

# Only TFMessage (what /tf and /tf_static carry), with the upstream package name and definition, so
# its type hash equals the one tf2_ros, RViz and robot_state_publisher use (README.md).
find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(geometry_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/TFMessage.msg"
  DEPENDENCIES geometry_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
