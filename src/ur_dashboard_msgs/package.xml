<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>ur_dashboard_msgs</name>
  <version>3.8.0</version>
  <description>RobotMode and SafetyMode of the Universal Robots ROS 2 driver's ur_dashboard_msgs (jazzy),
    unchanged, for machines without the driver installed (see README.md).</description>
  <maintainer email="vpg-ros@example.com">VPG-ROS maintainers</maintainer>
  <license>BSD-3-Clause</license>
  <url type="repository">https://github.com/UniversalRobots/Universal_Robots_ROS2_Driver</url>

  <buildtool_depend>ament_cmake</buildtool_depend>
  <buildtool_depend>rosidl_default_generators</buildtool_depend>

  <exec_depend>rosidl_default_runtime</exec_depend>
  <member_of_group>rosidl_interface_packages</member_of_group>

  <export>
    <build_type>ament_cmake</build_type>
  </export>
</package>
