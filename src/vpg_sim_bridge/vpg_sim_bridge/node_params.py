"""Parameter defaults of sim_node: the sim cell's values, so the node runs with no arguments."""
from __future__ import annotations

import logging

from vpg_perception.cell_config import find_config_dir, read_node_parameters

LOG = logging.getLogger(__name__)

# The "/**" section of config/sim_cell.yaml, used when that file cannot be found (installed elsewhere).
SIM_CELL_DEFAULTS = {
    "workspace": [-0.724, -0.276, -0.224, 0.224, -0.0001, 0.4],
    "heightmap_resolution": 0.002,
    "camera_pose": [-0.5, 0.0, 0.7, 1.0, 0.0, 0.0, 0.0],
    "camera_intrinsics": [618.62, 618.62, 320.0, 240.0],
    "camera_width": 640,
    "camera_height": 480,
    "table_height": 0.0,
    "drop_position": [-0.5, -0.45, 0.25],
    "tool_length": 0.215,
    "joint_names": ["shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint", "wrist_2_joint",
                    "wrist_3_joint"],
    "joint_position_limits": [6.283185, 6.283185, 3.141593, 6.283185, 6.283185, 6.283185],
    "joint_velocity_limit": 3.141593,
    "home_joint_positions": [1.5708, -1.5708, 1.5708, -1.5708, -1.5708, 0.0],
    "calibration_squares": [5, 4],
    "calibration_square_m": 0.02,
    "calibration_target_offset": [0.0, -0.085, 0.17],
}

# sim_node's own parameters (mirrored in the sim_node section of config/sim_cell.yaml).
NODE_DEFAULTS = {
    "time_step_s": 1.0 / 240.0,
    "real_time_factor": 1.0,
    "clock_rate_hz": 100.0,
    "joint_state_rate_hz": 50.0,
    "camera_rate_hz": 10.0,
    "scene_state_rate_hz": 2.0,
    "render_without_subscribers": False,
    "camera_view": "config",
    "default_num_objects": 10,
    "seed": 0,
    "test_case": "",
    # Draw the "/**" calibration_* checkerboard on the tool (for `vpg calibrate`).
    "calibration_target": False,
}
# Where the simulated camera really is (x y z qx qy qz qw, base_link), when it should differ from the
# "/**" camera_pose that perception uses (to test a calibration); unset = camera_pose. A double
# array with no default: declared by type, so the node runs without it.
TRUE_CAMERA_POSE = "true_camera_pose"


def shared_defaults() -> dict:
    """The shared cell parameters from config/sim_cell.yaml, else the built-in copy."""
    try:
        params = read_node_parameters(find_config_dir() / "sim_cell.yaml")
    except (FileNotFoundError, ValueError) as error:
        LOG.warning("using built-in sim cell defaults: %s", error)
        return dict(SIM_CELL_DEFAULTS)
    return {name: params.get(name, default) for name, default in SIM_CELL_DEFAULTS.items()}
