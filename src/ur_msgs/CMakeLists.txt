cmake_minimum_required(VERSION 3.10)
project(ur_msgs)

# Only the action this project uses, with the upstream package name and definition, so its type
# hash equals the one the UR driver's tool_contact_controller serves (README.md).
find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(action_msgs REQUIRED)
find_package(builtin_interfaces REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "action/ToolContact.action"
  DEPENDENCIES action_msgs builtin_interfaces
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
