cmake_minimum_required(VERSION 3.10)
project(ur_dashboard_msgs)

# Only the two messages this project reads, with the upstream package name and definitions, so
# their type hashes equal the UR driver's (README.md).
find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/RobotMode.msg"
  "msg/SafetyMode.msg"
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
