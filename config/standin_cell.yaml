# The real cell's stand-in (config/graphs/real_standin.yaml): sim_node's own section, loaded after
# real_cell.yaml, whose "/**" section gives the cell itself (workspace, table height, camera pose
# and intrinsics, frames, joints, ur_type, tool length, drop position) and use_sim_time: false.
# Only what the simulation needs is here; the executor, perception and the policy read real_cell.yaml
# alone, as on the robot (docs/real_cell.md "Trying the real graph on a laptop").
sim_node:
  ros__parameters:
    # Stamps from the wall clock at publication, as the UR, OnRobot and RealSense drivers stamp them,
    # and no /clock (nothing in the real graph runs on sim time).
    stamp_clock: wall
    # Real time, as the robot: required with wall stamps.
    real_time_factor: 1.0
    # The UR driver stand-in as in sim_cell.yaml (docs/ur_driver_standin.md).
    protective_stop_force_n: 150.0
    program_running_at_start: true
    # Not set here, so that `-p NAME:=VALUE` still chooses them (as in sim_cell.yaml): default_num_objects
    # (10 random blocks at start), seed, test_case (`vpg launch real_standin --test-case FILE`).
