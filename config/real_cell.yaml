# Parameters of the real cell (UR5 + OnRobot RG2 + RealSense D415), as in the original
# VPG real-robot setup. Camera pose must come from your own calibration.
/**:
  ros__parameters:
    use_sim_time: false
    # The original real workspace in the UR5 base frame, metres.
    workspace: [0.3, 0.748, -0.224, 0.224, -0.255, -0.1]
    heightmap_resolution: 0.002
    # Replace with the result of your camera calibration: x y z qx qy qz qw.
    camera_pose: [0.524, 0.0, 0.45, 1.0, 0.0, 0.0, 0.0]
    camera_intrinsics: [615.0, 615.0, 320.0, 240.0]
    camera_width: 640
    camera_height: 480
    table_height: -0.255
    drop_position: [0.524, -0.45, 0.0]
    tool_length: 0.215
    joint_names: [shoulder_pan_joint, shoulder_lift_joint, elbow_joint, wrist_1_joint, wrist_2_joint, wrist_3_joint]
    joint_position_limits: [6.283185, 6.283185, 3.141593, 6.283185, 6.283185, 6.283185]
    joint_velocity_limit: 3.141593
    home_joint_positions: [1.5708, -1.5708, 1.5708, -1.5708, -1.5708, 0.0]
