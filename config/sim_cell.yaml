# Parameters of the simulated cell (PyBullet stand-in for the UR5 + RG2 + RealSense).
# The "/**" section is the one cell geometry shared by every node and by the pure libraries
# (vpg_perception.cell_config.load_cell_config reads it); node sections follow. The nodes get it as
# parameters (`vpg launch` passes this file) and never read the file; their built-in defaults are
# vpg_perception.cell_config.BUILTIN_SIM_CELL, which must equal this section (a test checks).
/**:
  ros__parameters:
    use_sim_time: true
    # Workspace in base (robot_frame below), metres: x_min x_max y_min y_max z_min z_max (the original VPG
    # simulation workspace; the upstream test cases are written in this frame; table top z = 0).
    workspace: [-0.724, -0.276, -0.224, 0.224, -0.0001, 0.4]
    # Heightmap cell size, metres (0.448 m / 0.002 m = 224 x 224).
    heightmap_resolution: 0.002
    # Camera pose in base from calibration: x y z qx qy qz qw (optical frame, z forward).
    # Default: 0.7 m straight above the workspace centre, image x along base +x.
    camera_pose: [-0.5, 0.0, 0.7, 1.0, 0.0, 0.0, 0.0]
    # Depth correction from calibration: true depth = depth_scale x camera depth (1.0 = none).
    depth_scale: 1.0
    # RealSense colour intrinsics of the original VPG simulation: fx fy cx cy, 640 x 480.
    camera_intrinsics: [618.62, 618.62, 320.0, 240.0]
    camera_width: 640
    camera_height: 480
    # Table top height in base, metres.
    table_height: 0.0
    # Where grasped objects are released, outside the workspace (base, metres).
    drop_position: [-0.5, -0.45, 0.25]
    # Distance from tool0 along its z axis to the fingertip centre (RG2 tool centre point), metres.
    tool_length: 0.215
    # RG2 jaws (m): the opening executor_node commands before a grasp, how far below the local top
    # it grasps, and the finger pad width across the closing direction. policy_node's single-object
    # grasp check takes its jaw_opening_m, jaw_grasp_depth_m and jaw_pad_width_m from these three,
    # so both nodes see one jaw. The original's 4 cm depth (and a 10 cm opening) lifted a block
    # lying under a 2.5 cm one, or a neighbour, with it in 30-object piles: one success for two
    # objects, so the run cannot complete (docs/results.md). Training used 4 cm and 10 cm.
    gripper_open_width_m: 0.08
    grasp_depth_m: 0.03
    finger_pad_width_m: 0.03
    # Calibration checkerboard on the tool (`vpg calibrate`): squares along tool0 x and y, square
    # size (m), centre of its camera-facing surface in tool0 (m). sim_node draws this board when
    # started with calibration_target:=true.
    calibration_squares: [5, 4]
    calibration_square_m: 0.02
    calibration_target_offset: [0.0, -0.085, 0.17]
    # UR5 joint order of /joint_states and trajectories.
    joint_names: [shoulder_pan_joint, shoulder_lift_joint, elbow_joint, wrist_1_joint, wrist_2_joint, wrist_3_joint]
    # Position limits, +- rad per joint (UR5: +-2 pi; the elbow +-pi), and the speed limit, rad/s.
    joint_position_limits: [6.283185, 6.283185, 3.141593, 6.283185, 6.283185, 6.283185]
    joint_velocity_limit: 3.141593
    # Joint positions where the arm waits out of the camera's view, rad.
    home_joint_positions: [1.5708, -1.5708, 1.5708, -1.5708, -1.5708, 0.0]
    # The arm's model: ur3, ur5, ur10, ur3e, ur5e, ur10e or ur16e (the UR driver's ur_type). Its DH table
    # (ur_description's default kinematics) drives IK/FK, planning, calibration and the simulated arm's
    # URDF, so sim_node and executor_node always see the same arm (docs/ur_types.md). ur10/ur10e/ur16e
    # turn their base and shoulder at most 2.094 rad/s: lower joint_velocity_limit to match.
    ur_type: ur5
    # The robot's factory calibration, the YAML ur_calibration's calibration_correction writes ("" =
    # the type's nominal table; a relative path is taken from the working directory).
    ur_calibration_file: ""
    # Frames (docs/design.md "Frames and units"). robot_frame: the frame every position here is in and
    # the header frame of heightmaps, actions and transitions: the UR controller's base, which
    # ur_description calls "base" (its REP-103 "base_link" is turned pi about z: x and y change sign).
    # camera_frame: the optical frame of the colour images, camera_info and aligned depth
    # (realsense2_camera: <camera_name>_color_optical_frame); heightmap_node refuses frames stamped
    # otherwise, and publishes robot_frame -> camera_frame (camera_pose) on /tf_static.
    robot_frame: base
    camera_frame: camera_color_optical_frame

# The PyBullet cell (vpg_sim_bridge sim_node). Rates are in simulated time.
sim_node:
  ros__parameters:
    # OnRobot driver stand-in (gripper_standin.py): finger_width_topic (tonydle's), parallel_gripper_action
    # (the official driver's action, /joint_states grip_stroke and GripperState), or both; the official
    # controller's stall_timeout (s).
    gripper_interface: finger_width_topic
    gripper_stall_timeout_s: 2.0
    # UR driver stand-in (docs/ur_driver_standin.md). Protective stop when the mean contact |F| of 3
    # control cycles passes this, N (UR5 default Normal-mode force limit); 0 = never.
    protective_stop_force_n: 150.0
    # The tool_contact_controller stand-in (/tool_contact_controller/detect_tool_contact): while the
    # executor's goal runs (every grasp descent), the arm stops in the control cycle where the mean
    # contact |F| of 3 cycles passes this, N: the executor's contact_force_limit_n.
    tool_contact_force_n: 5.0
    # The External Control program plays at start (false: stopped until /dashboard_client/play).
    program_running_at_start: true
    # Its pendant and safety hooks stay node defaults, set at run time (ros2 param set, or
    # set_parameters) or with -p: speed_slider_percent (100), safety_mode (1 NORMAL; 3 PROTECTIVE_STOP,
    # 5 SAFEGUARD_STOP ...), robot_mode (7 RUNNING; 3 POWER_OFF, 5 IDLE).
    # Physics step, seconds.
    time_step_s: 0.0041666666666666666
    # Simulated seconds per wall second; 0 = as fast as the CPU allows.
    real_time_factor: 1.0
    # /clock, /joint_states + /onrobot/joint_states, camera frames and /sim/scene_state, Hz.
    clock_rate_hz: 100.0
    joint_state_rate_hz: 50.0
    camera_rate_hz: 10.0
    scene_state_rate_hz: 2.0
    # /force_torque_sensor_broadcaster/wrench (flange wrench from the contacts, frame tool0) and
    # /sim/contacts (ground truth), Hz; computed only while someone subscribes.
    wrench_rate_hz: 125.0
    # Render (about 0.15 s of CPU per frame) even when nobody subscribes to the camera.
    render_without_subscribers: false
    # "config": camera_pose above (straight down); "oblique": the original VPG's 45 degree side view
    # (perception must then be given the same pose: see vpg_sim_bridge.camera.oblique_camera_pose).
    camera_view: config
    # Not set here, so that a plain `-p NAME:=VALUE` (a "/**" value, which a value in this section
    # would beat) still chooses them: default_num_objects (10: the start-up scene and /sim/reset with
    # num_objects 0), seed (0, of the start-up drop), test_case ("", or a test-case file to start with),
    # max_objects (60: most objects of a random drop or object lines of a test-case file),
    # reset_timeout_s (30: every /sim/reset answers within it, wall seconds), test_case_roots (unset:
    # folders besides the shipped test cases whose files /sim/reset may open),
    # calibration_target (false: true draws the "/**" calibration_* checkerboard on the tool) and
    # true_camera_pose (unset: the camera renders from camera_pose; set, from there, while perception
    # keeps camera_pose: how `vpg calibrate` is tested).

# The executor (vpg_executor executor_node): UR5 motion limits, primitive geometry, recording.
executor_node:
  ros__parameters:
    # UR5 joint speed limit 180 deg/s (joint_velocity_limit above); acceleration and jerk are
    # conservative choices (rad/s^2, rad/s^3); speed_scaling (0, 1] scales all of them.
    joint_acceleration_limit: 4.0
    joint_jerk_limit: 40.0
    speed_scaling: 1.0
    # Straight-line tool motions (grasp descent, push stroke): m/s, m/s^2.
    linear_speed_m_s: 0.2
    linear_acceleration_m_s2: 1.0
    # Commanded TCP positions: inside the workspace x/y + margin, at most max_tcp_height_m above the
    # table, never below table + min_tcp_height_m; IK keeps the elbow and wrist min_link_height_m up.
    workspace_margin_m: 0.02
    max_tcp_height_m: 0.4
    min_tcp_height_m: 0.005
    min_link_height_m: 0.06
    # Primitives (metres): approach/lift height, grasp grasp_depth_m ("/**") below the local top but
    # >= table + 2 cm, push 1 cm above the local top (>= table + 1 cm) for 10 cm.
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
    # no wrench has arrived. The simulated wrench is noise-free, so a few newtons suffice here.
    contact_force_limit_n: 5.0
    push_force_limit_n: 60.0
    force_filter_samples: 3
    guarded_speed_m_s: 0.05
    guard_start_m: 0.01
    min_hold_depth_m: 0.015
    # After a guard trips, the arm is back at its last contact-free joints this soon (s).
    contact_stop_s: 0.008
    require_wrench: true
    # Arm sim_node's tool_contact_controller stand-in for every grasp descent: the arm stops in the
    # control cycle of a contact, however late this PC reads the wrench (a descent is refused when
    # /tool_contact_controller/detect_tool_contact cannot be armed).
    tool_contact: true
    # Move only while the UR driver's status topics (sim_node stands in for them) report the program
    # running, robot mode RUNNING and safety mode NORMAL; after any stop nothing moves until
    # /vpg/rearm is called.
    require_robot_ready: true
    # RG2 widths (m): closed, and the width above which a closed grasp holds something (the opening
    # is gripper_open_width_m in "/**").
    gripper_closed_width_m: 0.0
    grasp_success_min_width_m: 0.008
    gripper_timeout_s: 2.0
    # The gripper driver (docs/real_cell.md "Gripper drivers"): finger_width_topic (tonydle drivers;
    # sim_node's default) or parallel_gripper_action (the official OnRobot driver); the width is joint
    # gripper_joint of gripper_state_topic (m); grip_detected_topic "" = none.
    gripper_interface: finger_width_topic
    gripper_command_topic: /onrobot/finger_width_controller/commands
    gripper_state_topic: /onrobot/joint_states
    gripper_joint: finger_width
    gripper_action: /gripper_controller/gripper_cmd
    grip_detected_topic: ""
    # Execution watch on /joint_states: final joint tolerance (rad) and time past the end (s).
    goal_tolerance_rad: 0.02
    goal_time_tolerance_s: 2.0
    # FollowJointTrajectory: the controller aborts when a joint is this far off its path (rad).
    path_tolerance_rad: 0.1
    # Run-time switches stay node defaults, not listed here, because a node section in a params file
    # outranks `-p name:=value` on the command line: autonomous (false), explore (true),
    # max_actions (0 = no limit), record (false), record_name (run_<date>_<time>), record_dir (bags).
    heightmap_timeout_s: 10.0
    policy_timeout_s: 60.0
    # "auto": FollowJointTrajectory when /scaled_joint_trajectory_controller/follow_joint_trajectory is
    # found within 10 s of start (sim_node serves it), else the topic; "follow_joint_trajectory"
    # forces the action, "topic" the topic.
    trajectory_interface: auto
    # Topics recorded to <record_dir>/<record_name>.mcap when record is true.
    record_topics: [/camera/camera/color/image_raw, /camera/camera/aligned_depth_to_color/image_raw,
                    /camera/camera/color/camera_info, /vpg/heightmap, /joint_states, /onrobot/joint_states,
                    /scaled_joint_trajectory_controller/joint_trajectory, /vpg/executor_trajectory,
                    /onrobot/finger_width_controller/commands, /vpg/transitions, /vpg/executed_action,
                    /force_torque_sensor_broadcaster/wrench, /vpg/executor_phase, /sim/contacts]

# heightmap_node (vpg_perception): RGB-D -> /vpg/heightmap. Camera pose, workspace and resolution
# come from the "/**" section above.
heightmap_node:
  ros__parameters:
    # Largest colour/depth stamp gap that still pairs, s (the sim stamps both alike; RealSense
    # aligned depth carries the colour frame's stamp). 0 = exact stamps only.
    pairing_tolerance_s: 0.01
    # The camera subscriptions keep this many messages per topic (and as many unpaired frames).
    sensor_queue_depth: 10
    # A depth frame with returns (finite, > 0) on fewer pixels than this share is refused as blind.
    min_valid_depth_fraction: 0.05
    # At most one warning per this many seconds for rejected input; /diagnostics every period, s.
    warn_throttle_s: 5.0
    diagnostics_period_s: 1.0
    # Reliability of the camera subscriptions: reliable matches this sim_node and realsense2_camera's
    # default (SYSTEM_DEFAULT) and loses nothing; best_effort also matches a camera set to SENSOR_DATA
    # but drops what the transport drops. A mismatch is logged and counted (incompatible_qos).
    camera_qos: reliable

# `vpg calibrate` (vpg_bringup.calibration.cli): the tool grid and the target on the tool. Command-line
# options override these; only the "/**" camera_pose and depth_scale above are ever written.
vpg_calibrate:
  ros__parameters:
    # TCP positions of the grid (base, metres: min max) and points per axis; the tool points
    # down, turned by tool_yaw_rad so the board (on the tool0 -y side) lies away from the arm.
    grid_x_m: [-0.44, -0.30]
    grid_y_m: [-0.12, 0.12]
    grid_z_m: [0.05, 0.2]
    grid_counts: [3, 3, 3]
    tool_yaw_rad: 1.5708
    # The checkerboard itself is cell geometry: calibration_* in the "/**" section.
    # Refuse (and write nothing) with fewer detections than this, or an RMS residual above max_rms_m.
    min_detections: 12
    max_rms_m: 0.002
    # Wait this long (s, robot clock) after each move before taking the frame.
    settle_s: 0.3
    fit_depth_scale: true
