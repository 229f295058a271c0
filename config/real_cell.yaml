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
    # Depth correction from calibration: true depth = depth_scale x camera depth (1.0 = none).
    depth_scale: 1.0
    camera_intrinsics: [615.0, 615.0, 320.0, 240.0]
    camera_width: 640
    camera_height: 480
    table_height: -0.255
    drop_position: [0.524, -0.45, 0.0]
    tool_length: 0.215
    # OnRobot RG2 jaws (m; 0..0.110 m stroke): the opening executor_node commands, the grasp depth
    # below the local top, the finger pad width. policy_node's single-object grasp check takes its
    # jaw_* geometry from these three (as in sim_cell.yaml): measure YOUR fingers' pad width.
    gripper_open_width_m: 0.1
    grasp_depth_m: 0.04
    finger_pad_width_m: 0.03
    # Calibration checkerboard on the tool (`vpg calibrate`): squares along tool0 x and y, square
    # size (m), centre of its camera-facing surface in tool0 (m). Measure YOUR board and where it
    # sits on the tool: an offset error moves the calibrated camera by the same amount.
    calibration_squares: [5, 4]
    calibration_square_m: 0.02
    calibration_target_offset: [0.0, -0.085, 0.17]
    joint_names: [shoulder_pan_joint, shoulder_lift_joint, elbow_joint, wrist_1_joint, wrist_2_joint, wrist_3_joint]
    joint_position_limits: [6.283185, 6.283185, 3.141593, 6.283185, 6.283185, 6.283185]
    joint_velocity_limit: 3.141593
    home_joint_positions: [1.5708, -1.5708, 1.5708, -1.5708, -1.5708, 0.0]
    # YOUR arm's model: ur3, ur5, ur10, ur3e, ur5e, ur10e or ur16e, as the UR driver's ur_type (a UR5e
    # run with ur5 puts the TCP 5.6 cm high). ur10/ur10e/ur16e: joint_velocity_limit <= 2.094 rad/s.
    ur_type: ur5
    # The robot's factory calibration, extracted once with ur_calibration (docs/ur_types.md); "" = the
    # nominal table (millimetres off). Give an absolute path.
    ur_calibration_file: ""
    # Frames (as in sim_cell.yaml): "base", the UR controller's base frame (tcp_pose_broadcaster's;
    # ur_description's base_link turned pi about z), and realsense2_camera's colour optical frame.
    # Start realsense2_camera with publish_tf:=false: heightmap_node publishes base -> camera_frame
    # from camera_pose on /tf_static, and a frame may have only one parent (docs/calibration.md).
    robot_frame: base
    camera_frame: camera_color_optical_frame

# The executor on the real UR5 + RG2: the same names as in sim_cell.yaml, gentler motion.
executor_node:
  ros__parameters:
    # UR5: 180 deg/s joint speed (joint_velocity_limit above); a conservative acceleration and jerk,
    # and half speed until the cell is proven.
    joint_acceleration_limit: 2.0
    joint_jerk_limit: 20.0
    speed_scaling: 0.5
    linear_speed_m_s: 0.1
    linear_acceleration_m_s2: 0.5
    workspace_margin_m: 0.02
    max_tcp_height_m: 0.4
    min_tcp_height_m: 0.005
    min_link_height_m: 0.06
    approach_height_m: 0.15
    grasp_min_height_m: 0.02
    push_height_m: 0.01
    push_min_height_m: 0.01
    push_length_m: 0.1
    local_top_radius_m: 0.01
    # Contact guards on /force_torque_sensor_broadcaster/wrench (N): a grasp descent stops when the
    # filtered |F| passes contact_force_limit_n (the open fingers may touch nothing before they
    # close), a push when it passes push_force_limit_n (pressing into the table or a wedged pile);
    # 0 turns a guard off. Filter: mean |F| of force_filter_samples samples (control periods).
    # Guarded descents slow to guarded_speed_m_s (m/s) guard_start_m above the highest point under
    # the open jaws. A descent stopped on contact closes only with the TCP min_hold_depth_m below the
    # local top, else it lifts off as a failed grasp. require_wrench: refuse a guarded motion when
    # no wrench has arrived. A UR's wrench estimate from joint currents is noisy
    # (CB3 about +-5 N, e-series about +-2 N at rest, more while moving; zero it at the pose where the
    # descents start): 15 N over 5 samples (40 ms) keeps noise from stopping a free descent.
    contact_force_limit_n: 15.0
    push_force_limit_n: 60.0
    force_filter_samples: 5
    guarded_speed_m_s: 0.03
    guard_start_m: 0.01
    min_hold_depth_m: 0.015
    # After a guard trips, the arm is back at its last contact-free joints this soon (s).
    contact_stop_s: 0.024
    require_wrench: true
    # Arm the UR driver's tool_contact_controller (/tool_contact_controller/detect_tool_contact,
    # ur_msgs/ToolContact) for every grasp descent, so the robot itself stops on contact however late
    # this PC reads the wrench. Off here: the driver starts that controller inactive; activate it
    # (ros2 control switch_controllers --activate tool_contact_controller) and set true. A descent is
    # refused when the goal cannot be armed.
    tool_contact: false
    # Move only while the UR driver's io_and_status_controller reports the program running, robot
    # mode RUNNING and safety mode NORMAL; after any stop nothing moves until /vpg/rearm is called.
    require_robot_ready: true
    # The opening is gripper_open_width_m in "/**".
    gripper_closed_width_m: 0.0
    grasp_success_min_width_m: 0.008
    gripper_timeout_s: 3.0
    # The gripper driver (docs/real_cell.md "Gripper drivers"). tonydle/OnRobot_ROS2_Driver (namespace
    # onrobot), as here; the combined tonydle/UR_OnRobot_ROS2: gripper_command_topic
    # /finger_width_controller/commands, gripper_state_topic /joint_states. The official OnRobot driver:
    # gripper_interface parallel_gripper_action, gripper_state_topic /joint_states, gripper_joint
    # grip_stroke, grip_detected_topic /gripper_state_broadcaster/state.
    gripper_interface: finger_width_topic
    gripper_command_topic: /onrobot/finger_width_controller/commands
    gripper_state_topic: /onrobot/joint_states
    gripper_joint: finger_width
    gripper_action: /gripper_controller/gripper_cmd
    grip_detected_topic: ""
    goal_tolerance_rad: 0.01
    goal_time_tolerance_s: 2.0
    # FollowJointTrajectory: the controller aborts when a joint is this far off its path (rad).
    path_tolerance_rad: 0.1
    heightmap_timeout_s: 10.0
    policy_timeout_s: 60.0
    # "auto": the UR driver's FollowJointTrajectory when found at start, else the topic (warned).
    trajectory_interface: auto
    record_topics: [/camera/camera/color/image_raw, /camera/camera/aligned_depth_to_color/image_raw,
                    /camera/camera/color/camera_info, /vpg/heightmap, /joint_states, /onrobot/joint_states,
                    /scaled_joint_trajectory_controller/joint_trajectory, /vpg/executor_trajectory,
                    /onrobot/finger_width_controller/commands, /vpg/transitions, /vpg/executed_action,
                    /force_torque_sensor_broadcaster/wrench, /vpg/executor_phase]

# `vpg calibrate` on the real cell: see docs/calibration.md. Measure YOUR board and where it sits on
# the tool before the first run, and try the grid with --dry-run at reduced speed.
vpg_calibrate:
  ros__parameters:
    # TCP grid (base, m) on the base side of the workspace, tool down, board turned away from the arm.
    grid_x_m: [0.33, 0.47]
    grid_y_m: [-0.12, 0.12]
    grid_z_m: [-0.205, -0.055]
    grid_counts: [3, 3, 3]
    tool_yaw_rad: -1.5708
    # The checkerboard itself is cell geometry: calibration_* in the "/**" section.
    min_detections: 12
    # A RealSense D415 at 0.5 m: about 1-2 mm of depth noise per point.
    max_rms_m: 0.005
    settle_s: 1.0
    fit_depth_scale: true
