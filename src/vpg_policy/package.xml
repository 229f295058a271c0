<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>vpg_policy</name>
  <version>0.1.0</version>
  <description>Push and grasp Q-networks, action selection and Q-learning for VPG (pure library + policy_node).</description>
  <maintainer email="vpg-ros@example.com">VPG-ROS maintainers</maintainer>
  <license>BSD-2-Clause</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>vpg_interfaces</exec_depend>
  <exec_depend>vpg_perception</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-torch</exec_depend>
  <exec_depend>python3-opencv</exec_depend>
  <exec_depend>python3-yaml</exec_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
