cmake_minimum_required(VERSION 3.10)
project(onrobot_gripper_msgs)

# Only GripperState (grip_detected on /gripper_state_broadcaster/state), with the upstream package
# name and definition, so its type hash equals the official OnRobot driver's (README.md).
find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(std_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/GripperState.msg"
  DEPENDENCIES builtin_interfaces std_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
