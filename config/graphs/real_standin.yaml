description: >-
  The real graph (real.yaml: heightmap_node, policy_node, executor_node on real_cell.yaml, wall clock)
  against sim_node standing in for the UR driver, the OnRobot RG2 driver and realsense2_camera, with the
  real cell's geometry (real_cell.yaml, plus standin_cell.yaml for what only the simulation needs). To
  try the real parameters on a laptop before the robot arrives (docs/real_cell.md). Keep the three VPG
  nodes as in real.yaml (tests/bringup/test_real_graph_standin.py checks).
env:
  ROS_AUTOMATIC_DISCOVERY_RANGE: LOCALHOST
nodes:
  - name: sim_node
    package: vpg_sim_bridge
    executable: sim_node
    params: [real_cell.yaml, standin_cell.yaml]
  - name: heightmap_node
    package: vpg_perception
    executable: heightmap_node
    params: [real_cell.yaml]
    restart: true
  - name: policy_node
    package: vpg_policy
    executable: policy_node
    params: [real_cell.yaml, policy.yaml]
    shared: true  # --cells N: one learner serves every cell
  - name: executor_node
    package: vpg_executor
    executable: executor_node
    params: [real_cell.yaml]
