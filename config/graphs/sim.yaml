description: >-
  The full VPG graph in the simulated cell: PyBullet UR5 + RG2 + RealSense (sim_node), heightmap
  perception, the Q-learning policy and the executor, all on sim time.
env:
  ROS_AUTOMATIC_DISCOVERY_RANGE: LOCALHOST
nodes:
  - name: sim_node
    package: vpg_sim_bridge
    executable: sim_node
    params: [sim_cell.yaml]
  - name: heightmap_node
    package: vpg_perception
    executable: heightmap_node
    params: [sim_cell.yaml]
    restart: true
  - name: policy_node
    package: vpg_policy
    executable: policy_node
    params: [sim_cell.yaml, policy.yaml]
    shared: true  # --cells N: one learner serves every cell
  - name: executor_node
    package: vpg_executor
    executable: executor_node
    params: [sim_cell.yaml]
