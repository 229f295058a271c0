description: >-
  The VPG graph on the real cell. Start the UR driver (ur_robot_driver, scaled_joint_trajectory_controller),
  the OnRobot RG2 driver and realsense2_camera (align_depth.enable:=true) first; this graph adds perception,
  the policy and the executor.
nodes:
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
