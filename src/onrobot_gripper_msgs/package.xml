<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>onrobot_gripper_msgs</name>
  <version>1.2.1</version>
  <description>GripperState of the official OnRobot ROS 2 driver's onrobot_gripper_msgs, unchanged, for
    machines without the driver installed (see README.md).</description>
  <maintainer email="vpg-ros@example.com">VPG-ROS maintainers</maintainer>
  <license>BSD-3-Clause</license>
  <url type="repository">https://github.com/OnRobot/onrobot-ros2</url>

  <buildtool_depend>ament_cmake</buildtool_depend>
  <buildtool_depend>rosidl_default_generators</buildtool_depend>

  <depend>builtin_interfaces</depend>
  <depend>std_msgs</depend>

  <exec_depend>rosidl_default_runtime</exec_depend>
  <member_of_group>rosidl_interface_packages</member_of_group>

  <export>
    <build_type>ament_cmake</build_type>
  </export>
</package>
