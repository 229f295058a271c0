<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>vpg_bringup</name>
  <version>0.1.0</version>
  <description>The vpg command: launcher of the node graph, training, evaluation, benchmarks and bag tools.</description>
  <maintainer email="vpg-ros@example.com">VPG-ROS maintainers</maintainer>
  <license>BSD-2-Clause</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>vpg_interfaces</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>vpg_perception</exec_depend>
  <exec_depend>vpg_policy</exec_depend>
  <exec_depend>vpg_executor</exec_depend>
  <exec_depend>vpg_sim_bridge</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <!-- launch/vpg_graph.launch.py (for `ros2 launch`; `vpg launch` does not need them) -->
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-torch</exec_depend>
  <!-- evaluation and calibration plots -->
  <exec_depend>python3-matplotlib</exec_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
