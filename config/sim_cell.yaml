# Parameters of the simulated cell (PyBullet stand-in for the UR5 + RG2 + RealSense).
# The "/**" section is the one cell geometry shared by every node and by the pure libraries
# (vpg_perception.cell_config.load_cell_config reads it); node sections follow.
/**:
  ros__parameters:
    use_sim_time: true
    # Workspace in base_link, metres: x_min x_max y_min y_max z_min z_max (the original VPG
    # simulation workspace; the upstream test cases are written in this frame; table top z = 0).
    workspace: [-0.724, -0.276, -0.224, 0.224, -0.0001, 0.4]
    # Heightmap cell size, metres (0.448 m / 0.002 m = 224 x 224).
    heightmap_resolution: 0.002
    # Camera pose in base_link from calibration: x y z qx qy qz qw (optical frame, z forward).
    # Default: 0.7 m straight above the workspace centre, image x along base +x.
    camera_pose: [-0.5, 0.0, 0.7, 1.0, 0.0, 0.0, 0.0]
    # RealSense colour intrinsics of the original VPG simulation: fx fy cx cy, 640 x 480.
    camera_intrinsics: [618.62, 618.62, 320.0, 240.0]
    camera_width: 640
    camera_height: 480
    # Table top height in base_link, metres.
    table_height: 0.0
    # Where grasped objects are released, outside the workspace (base_link, metres).
    drop_position: [-0.5, -0.45, 0.25]
    # Distance from tool0 along its z axis to the fingertip centre (RG2 tool centre point), metres.
    tool_length: 0.215
    # UR5 joint order of /joint_states and trajectories.
    joint_names: [shoulder_pan_joint, shoulder_lift_joint, elbow_joint, wrist_1_joint, wrist_2_joint, wrist_3_joint]
    # Position limits, +- rad per joint (UR5: +-2 pi; the elbow +-pi), and the speed limit, rad/s.
    joint_position_limits: [6.283185, 6.283185, 3.141593, 6.283185, 6.283185, 6.283185]
    joint_velocity_limit: 3.141593
    # Joint positions where the arm waits out of the camera's view, rad.
    home_joint_positions: [1.5708, -1.5708, 1.5708, -1.5708, -1.5708, 0.0]

# The PyBullet cell (vpg_sim_bridge sim_node). Rates are in simulated time.
sim_node:
  ros__parameters:
    # Physics step, seconds.
    time_step_s: 0.0041666666666666666
    # Simulated seconds per wall second; 0 = as fast as the CPU allows.
    real_time_factor: 1.0
    # /clock, /joint_states + /onrobot/joint_states, camera frames and /sim/scene_state, Hz.
    clock_rate_hz: 100.0
    joint_state_rate_hz: 50.0
    camera_rate_hz: 10.0
    scene_state_rate_hz: 2.0
    # Render (about 0.15 s of CPU per frame) even when nobody subscribes to the camera.
    render_without_subscribers: false
    # "config": camera_pose above (straight down); "oblique": the original VPG's 45 degree side view
    # (perception must then be given the same pose: see vpg_sim_bridge.camera.oblique_camera_pose).
    camera_view: config
    # Scene at start-up and for /sim/reset with num_objects 0.
    default_num_objects: 10
    initial_seed: 0
    initial_test_case: ""

# heightmap_node (vpg_perception): RGB-D -> /vpg/heightmap. Camera pose, workspace and resolution
# come from the "/**" section above.
heightmap_node:
  ros__parameters:
    # Largest colour/depth stamp gap that still pairs, s (the sim stamps both alike; RealSense
    # aligned depth carries the colour frame's stamp). 0 = exact stamps only.
    pairing_tolerance_s: 0.01
    # Reliable sensor subscriptions keep this many messages per topic (and as many unpaired frames).
    sensor_queue_depth: 10
    # A depth frame with returns (finite, > 0) on fewer pixels than this share is refused as blind.
    min_valid_depth_fraction: 0.05
    # At most one warning per this many seconds for rejected input; /diagnostics every period, s.
    warn_throttle_s: 5.0
    diagnostics_period_s: 1.0
    base_frame: base_link
